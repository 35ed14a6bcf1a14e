"""Closed-loop runs of the plant (P instances) under a controller, the methods' adapters and the scores.

Every `control_dt` [s] the controller gives joint forces (P, 2), held over the plant's substeps (zero-order hold);
the PD baseline instead sets the force at every plant substep. The trace keeps every plant step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from flexwarp.control.arm import Arm, ArmConfig
from flexwarp.control.costs import CostWeights
from flexwarp.control.gradient_mpc import GradientMPC
from flexwarp.control.mppi import MPPI
from flexwarp.control.pd import PDLaw
from flexwarp.control.rollouts import Rollouts
from flexwarp.control.tasks import Task, inverse_kinematics
from flexwarp.errors import InputError


def _targets(task: Task, p: int, t0: float, n: int, h: float) -> np.ndarray:
    """Targets (p, n, 3) at the controller steps t0 + h, ..., t0 + n h."""
    return np.repeat(task.target(t0 + h * np.arange(1, n + 1))[None], p, axis=0)


def _ik_sequence(task: Task, arm: Arm, times, q_ref) -> np.ndarray:
    """Rigid inverse kinematics of the targets at `times`, branch continued from q_ref (2,): (len(times), 2)."""
    out, q = [], np.asarray(q_ref, dtype=np.float64).reshape(1, 2)
    for t in np.atleast_1d(times):
        q = inverse_kinematics(task.target([t])[:, :2], arm.l1, arm.l2, q)
        out.append(q[0])
    return np.asarray(out)


class MPPIController:
    """MPPI on the controller's model. mode "target" (default): the sampled sequences are joint-angle targets of
    the PD law (flexwarp.control.pd) that runs at every step of the rollouts and of the plant, the nominal
    initialised at the current joint angles (init "hold", the shift repeats the last interval) or with the rigid
    inverse kinematics of the targets (init "ik", the shift appends the next one); mode "force": joint forces
    (zero start)."""

    def __init__(self, plant: Arm, task: Task, ctrl_cfg: ArmConfig, k: int, horizon: int, hold: int, sigma,
                 u_limit, weights: CostWeights, temperature: float = 0.1, seed: int = 0, mode: str = "target",
                 kp=(60.0, 30.0), kd=(20.0, 8.0), init: str = "hold"):
        if mode not in ("target", "force"):
            raise InputError(f"MPPI mode must be 'target' or 'force', got {mode!r}")
        self.task, self.h, self.hold, self.horizon, self.p = task, ctrl_cfg.h, hold, horizon, plant.batch
        self.plant, self.mode = plant, mode
        pd = (kp, kd, u_limit) if mode == "target" else None
        ro = Rollouts(plant, ctrl_cfg, k, weights, pd)
        dt = hold * ctrl_cfg.h
        if mode == "target":
            if init == "ik":
                q_ik = _ik_sequence(task, plant, dt * np.arange(1, horizon + 1), plant.joints()[0])
            else:
                q_ik = np.repeat(plant.joints()[:1], horizon, axis=0)
            self.q_last, self.init = q_ik[-1], init
            init, lim = np.repeat(q_ik[None], self.p, axis=0), (4 * np.pi, 4 * np.pi)
            self.law = PDLaw(plant, kp, kd, u_limit)
        else:
            init, lim = None, u_limit
        self.mppi = MPPI(ro, horizon, hold, sigma, lim, temperature, seed, init)
        self.device = self.mppi.u_nom.device
        self.q_goal = None

    def act(self, t: float):
        tg = torch.as_tensor(_targets(self.task, self.p, t, self.horizon * self.hold, self.h), device=self.device)
        if self.mode == "force":
            return self.mppi(tg)
        if self.init == "hold":
            self.q_goal = self.mppi(tg)
            return None
        dt = self.hold * self.h
        self.q_last = _ik_sequence(self.task, self.plant, [t + dt * (self.horizon + 1)], self.q_last)[0]
        self.q_goal = self.mppi(tg, np.repeat(self.q_last[None], self.p, axis=0))
        return None

    def substep_force(self):
        return self.law.force(self.q_goal)

    @property
    def rollouts_done(self):
        return self.mppi.rollouts_done


class AdjointController:
    def __init__(self, plant: Arm, task: Task, ctrl_cfg: ArmConfig, horizon: int, hold: int, u_limit,
                 weights: CostWeights, iters: int = 2):
        self.task, self.h, self.hold, self.horizon, self.p = task, ctrl_cfg.h, hold, horizon, plant.batch
        self.mpc = GradientMPC(plant, ctrl_cfg, horizon, hold, u_limit, weights, iters)

    def act(self, t: float):
        return self.mpc(_targets(self.task, self.p, t, self.horizon * self.hold, self.h))

    @property
    def rollouts_done(self):
        return self.mpc.opt.evaluations * self.p


class OpenLoopController:
    """Replays joint forces U (P, intervals, 2), one interval per control step (the last one after the end)."""

    def __init__(self, u):
        self.u, self.i, self.rollouts_done = np.asarray(u), 0, 0

    def act(self, t: float):
        u = self.u[:, min(self.i, self.u.shape[1] - 1)]
        self.i += 1
        return u


class PDController:
    """Joint-space PD (flexwarp.control.pd) toward the rigid inverse kinematics of the current target, at every
    plant step. Changes the plant's Model.joint_damping."""

    def __init__(self, plant: Arm, task: Task, kp, kd, u_limit):
        self.plant, self.task = plant, task
        self.law = PDLaw(plant, kp, kd, u_limit)
        self.q_goal, self.rollouts_done, self.q_last = None, 0, plant.joints()[:1]

    def act(self, t: float):
        self.q_last = inverse_kinematics(self.task.target([t])[:, :2], self.plant.l1, self.plant.l2, self.q_last)
        self.q_goal = torch.as_tensor(np.repeat(self.q_last, self.plant.batch, axis=0), device=self.law.kp.device)
        return None

    def substep_force(self):
        return self.law.force(self.q_goal)


@dataclass
class Trace:
    t: np.ndarray  # (T,) [s]
    tip: np.ndarray  # (T, P, 3)
    q: np.ndarray  # (T, P, 2)
    force: np.ndarray  # (T, P, 2)
    target: np.ndarray  # (T, 3)
    control_s: float  # wall time in the controller
    plant_s: float  # wall time in the plant
    control_steps: int
    rollouts: int
    failed: int


def run_closed_loop(plant: Arm, controller, task: Task, control_dt: float) -> Trace:
    """Runs the plant from its current state for task.duration under controller (act(t), optional
    substep_force())."""
    sub = int(round(control_dt / plant.cfg.h))
    if sub < 1 or abs(sub * plant.cfg.h - control_dt) > 1e-9 * control_dt:
        raise InputError(f"control_dt {control_dt} must be a multiple of the plant step {plant.cfg.h}")
    n_ctrl = int(round(task.duration / control_dt))
    v = plant.views
    rec = {"t": [0.0], "tip": [plant.tip()], "q": [plant.joints()], "force": [np.zeros((plant.batch, 2))]}
    t_ctrl = t_plant = 0.0
    per_step = hasattr(controller, "substep_force")
    for i in range(n_ctrl):
        t = i * control_dt
        w0 = time.perf_counter()
        u = controller.act(t)
        w1 = time.perf_counter()
        if u is not None:
            v["joint_force"][:, :2] = torch.as_tensor(np.asarray(u.cpu() if torch.is_tensor(u) else u),
                                                      device=v["q"].device)
        for s in range(sub):
            if per_step:
                v["joint_force"][:, :2] = controller.substep_force()
            plant.sim.step(plant.state)
            rec["t"].append(t + (s + 1) * plant.cfg.h)
            rec["tip"].append(plant.tip())
            rec["q"].append(plant.joints())
            f = controller.law.applied if per_step else v["joint_force"][:, :2]
            rec["force"].append(f.cpu().numpy().copy())
        t_ctrl += w1 - w0
        t_plant += time.perf_counter() - w1
    t_arr = np.asarray(rec["t"])
    failed = int((v["status"].cpu().numpy() != 0).sum())
    return Trace(t_arr, np.asarray(rec["tip"]), np.asarray(rec["q"]), np.asarray(rec["force"]),
                 task.target(t_arr), t_ctrl, t_plant, n_ctrl, int(controller.rollouts_done), failed)


def deflection(trace: Trace, l1: float, l2: float) -> np.ndarray:
    """In-plane tip deflection from the rigid pose at the same joint angles (T, P, 2) [m]."""
    q1, q12 = trace.q[..., 0], trace.q[..., 0] + trace.q[..., 1]
    rigid = np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l1 * np.sin(q1) + l2 * np.sin(q12)], axis=-1)
    return trace.tip[..., :2] - rigid


def scores(trace: Trace, task: Task, l1: float, l2: float) -> dict:
    """Tracking error, residual vibration, deflection-bound violations, rates (means over the plants)."""
    d = deflection(trace, l1, l2)
    dn = np.linalg.norm(d, axis=-1)
    err = np.linalg.norm(trace.tip[..., :2] - trace.target[:, None, :2], axis=-1)
    last = trace.t >= trace.t[-1] - task.window - 1e-12
    p2p = np.linalg.norm(d[last].max(axis=0) - d[last].min(axis=0), axis=-1)
    dt = np.diff(trace.t, prepend=trace.t[0])
    wall = trace.control_s + trace.plant_s
    return {
        "tracking_rms_m": float(np.sqrt((err**2).mean(axis=0)).mean()),
        "final_error_m": float(err[-1].mean()),
        "error_last_window_m": float(err[last].mean()),
        "residual_vibration_m": float(p2p.mean()),
        "max_deflection_m": float(dn.max()),
        "bound_violation_max_m": float(max(dn.max() - task.bound, 0.0)),
        "bound_violation_time_s": float(((dn > task.bound) * dt[:, None]).sum(axis=0).mean()),
        "peak_torque_Nm": [float(np.abs(trace.force[..., k]).max()) for k in range(2)],
        "control_steps_per_s": trace.control_steps / max(trace.control_s, 1e-12),
        "rollouts_per_s": trace.rollouts / max(trace.control_s, 1e-12),
        "real_time_factor": float(task.duration * 1.0 / max(wall, 1e-12)),
        "failed_plants": trace.failed,
    }
