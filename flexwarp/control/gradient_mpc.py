"""Gradient-based MPC through the discrete adjoint (flexwarp.derivatives, docs/derivatives_adjoint.md).

The horizon's joint forces U (P, Hc, 2), each held for `hold` controller steps, are improved by a few steps of
normalised gradient descent per control step, warm-started from the previous step's sequence shifted by one
interval. J(U) is the stage cost of flexwarp.control.costs (NumPy, with dJ/dy) plus the effort term; dJ/dU sums
the adjoint's dJ/du over each interval. Step rule per plant: U <- clip(U - alpha u_limit g / max|g|); a step that
raised J is undone and alpha halved, one that lowered it grows alpha by 1.5 up to its initial value (no extra
forward runs: the next
gradient evaluation scores the step). The open-loop optimised trajectory (`optimise_open_loop`) minimises the
same cost over the whole task from the start with Adam (per-element steps of at most lr u_limit).
"""
from __future__ import annotations

import numpy as np

from flexwarp.control.arm import Arm, ArmConfig, node_map
from flexwarp.control.costs import CostWeights, stage_cost_np
from flexwarp.control.replicate import NodeMap, Replicator
from flexwarp.derivatives import JointCoord, NodePoint, Rollout, Velocity, gradient
from flexwarp.errors import InputError
from flexwarp.solver import SolverOptions


class AdjointOptimiser:
    """J and dJ/dU of force sequences on a P-batch controller model, and the descent steps."""

    def __init__(self, arm: Arm, weights: CostWeights, hold: int, u_limit, alpha: float = 0.1):
        self.arm, self.w, self.hold = arm, weights, int(hold)
        self.u_limit = np.asarray(u_limit, dtype=np.float64).reshape(2)
        tip = arm.tip_node
        opts = SolverOptions(dt=arm.cfg.h, rho_inf=arm.options.rho_inf, atol=1e-10, rtol=1e-10)
        self.ro = Rollout(arm.model, opts, outputs=[NodePoint(tip, tuple(map(float, arm.tip_offset))),
                                                    JointCoord((0, 1)), Velocity((6 * tip, 6 * tip + 1, 6 * tip + 2))],
                          forces="all", targets=None, tendons=None, strains=None)
        self.alpha = np.full(arm.batch, float(alpha))
        self.alpha_max = float(alpha)
        self.evaluations = 0

    def value_grad(self, state, u, targets):
        """J (P,), dJ/dU (P, Hc, 2) for U (P, Hc, 2) against targets (P, Hc hold, 3) from `state`."""
        us = np.repeat(u, self.hold, axis=1)
        h = self.arm.cfg.h
        cost = lambda y: stage_cost_np(y, targets, self.arm.l1, self.arm.l2, h, self.w)
        try:
            j, gu, _, _ = gradient(self.ro, state, cost, us)
        except RuntimeError:  # a rollout step failed: treat as an infinitely bad sequence
            return np.full(u.shape[0], np.inf), np.zeros_like(u)
        self.evaluations += 1
        wt = np.full(us.shape[1], h)
        wt[-1] += self.w.terminal  # as the stage cost: the horizon's last step weighs h + terminal
        j = j + self.w.effort * (wt[None, :, None] * us**2).sum(axis=(1, 2))
        gu = gu + 2 * self.w.effort * wt[None, :, None] * us
        return j, gu.reshape(u.shape[0], u.shape[1], self.hold, 2).sum(axis=2)

    def descend(self, state, u, targets, iters: int):
        """`iters` gradient evaluations from U (P, Hc, 2). Returns (U_next, U_best, J_best): U_next is the best
        evaluated sequence moved one step along its gradient (not yet evaluated), U_best and J_best (P,) the
        best evaluated."""
        best_u, best_j, best_g = u.copy(), np.full(u.shape[0], np.inf), np.zeros_like(u)
        cur = u.copy()
        for it in range(iters):
            j, g = self.value_grad(state, cur, targets)
            better = j < best_j
            if it > 0:
                self.alpha = np.clip(np.where(better, self.alpha * 1.5, self.alpha * 0.5), 1e-4, self.alpha_max)
            best_u[better], best_j[better], best_g[better] = cur[better], j[better], g[better]
            gmax = np.abs(best_g).max(axis=(1, 2), keepdims=True)
            step = self.alpha[:, None, None] * self.u_limit * best_g / np.where(gmax > 0, gmax, 1.0)
            cur = np.clip(best_u - step, -self.u_limit, self.u_limit)
        return cur, best_u, best_j


    def adam(self, state, u, targets, iters: int, lr: float = 0.05, b1: float = 0.9, b2: float = 0.999):
        """`iters` Adam steps (step lr u_limit per element at most) from U; returns (U_best, J_best) (P,)."""
        best_u, best_j = u.copy(), np.full(u.shape[0], np.inf)
        m, v, cur = np.zeros_like(u), np.zeros_like(u), u.copy()
        for it in range(1, iters + 1):
            j, g = self.value_grad(state, cur, targets)
            better = j < best_j
            best_u[better], best_j[better] = cur[better], j[better]
            m = b1 * m + (1 - b1) * g
            v = b2 * v + (1 - b2) * g**2
            step = lr * self.u_limit * (m / (1 - b1**it)) / (np.sqrt(v / (1 - b2**it)) + 1e-300)
            cur = np.clip(cur - step, -self.u_limit, self.u_limit)
        return best_u, best_j


class GradientMPC:
    """mpc = GradientMPC(plant, ctrl_config, horizon, hold, u_limit, weights, iters=2); u0 = mpc(targets)

    targets (P, horizon hold, 3) NumPy; returns the joint forces of the first interval (P, 2)."""

    def __init__(self, plant: Arm, ctrl_cfg: ArmConfig, horizon: int, hold: int, u_limit,
                 weights: CostWeights | None = None, iters: int = 2, alpha: float = 0.1):
        if not (isinstance(iters, int) and iters >= 1):
            raise InputError(f"iters must be an integer >= 1, got {iters!r}")
        if not (isinstance(horizon, int) and horizon >= 1):
            raise InputError(f"horizon must be an integer >= 1, got {horizon!r}")
        self.plant, self.horizon, self.hold, self.iters = plant, horizon, int(hold), iters
        self.arm = Arm(ctrl_cfg, plant.batch, plant.device)
        same = (ctrl_cfg.model, ctrl_cfg.elements) == (plant.cfg.model, plant.cfg.elements)
        nmap = (NodeMap.identity(plant.state) if same else
                NodeMap.nodes(plant.state, self.arm.state, node_map(plant, self.arm), 2))
        self.replicate = Replicator(plant.state, self.arm.state, 1, nmap)
        self.opt = AdjointOptimiser(self.arm, weights or CostWeights(), hold, u_limit, alpha)
        self.u = np.zeros((plant.batch, horizon, 2))

    def __call__(self, targets) -> np.ndarray:
        self.replicate(self.plant.state, self.arm.state)
        self.u, _, _ = self.opt.descend(self.arm.state, self.u, np.asarray(targets), self.iters)
        u0 = self.u[:, 0].copy()
        self.u = np.concatenate([self.u[:, 1:], self.u[:, -1:]], axis=1)
        return u0


def optimise_open_loop(plant: Arm, ctrl_cfg: ArmConfig, intervals: int, hold: int, u_limit, targets,
                       weights: CostWeights | None = None, iters: int = 20, alpha: float = 0.2):
    """Joint forces (P, intervals, 2) optimised on the controller's model over the whole task from the plants'
    current state (targets (P, intervals hold, 3)); returns (U_best (P, intervals, 2), J_best (P,), the outputs
    y (P, intervals hold, 8) of U_best on the controller's model: tip, joint angles, tip velocity)."""
    mpc = GradientMPC(plant, ctrl_cfg, intervals, hold, u_limit, weights, iters=1, alpha=alpha)
    mpc.replicate(plant.state, mpc.arm.state)
    u, j = mpc.opt.adam(mpc.arm.state, mpc.u, np.asarray(targets), iters)
    y, _ = mpc.opt.ro.run(mpc.arm.state, np.repeat(u, hold, axis=1), record=False)
    return u, j, y
