"""Rest-to-rest joint moves parametrised on a smooth base, with velocity/acceleration limits as penalties, and an
L-BFGS-B driver around a gradient callback (the adjoint of flexwarp.derivatives; docs/vibration_free_move.md).

The move of amplitude A in time T is

    q(t) = A (t/T - sin(2 pi t/T)/(2 pi)) + sum_k c_k phi_k(t),   phi_k(t) = sin^2(pi t/T) sin(k pi t/T),

held at A after T. Each phi_k vanishes with its first and second derivatives at t = 0 and t = T (sin^2 is of
order 2 there and sin(k pi t/T) of order 1), so every c keeps the rest-to-rest boundary conditions and a continuous
acceleration, and c = 0 is the seed's q1 = t - sin t (for A = T = 2 pi).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from flexwarp.errors import InputError


@dataclass
class MoveBasis:
    """The parametrised move of the module docstring: amplitude [rad], duration T [s], n_terms basis functions."""

    amplitude: float
    duration: float
    n_terms: int

    def __post_init__(self):
        if not (isinstance(self.n_terms, int) and self.n_terms >= 0):
            raise InputError(f"move basis: n_terms must be an integer >= 0, got {self.n_terms!r}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise InputError(f"move basis: duration must be > 0 [s], got {self.duration!r}")

    def base(self, t):
        """(q, qdot, qddot) of the rest-to-rest base at times t, (3, len(t))."""
        t = np.asarray(t, dtype=np.float64)
        a, tt = self.amplitude, self.duration
        w = 2 * np.pi / tt
        tc = np.clip(t, 0.0, tt)
        moving = (t > 0) & (t < tt)
        q = a * (tc / tt - np.sin(w * tc) / (2 * np.pi))
        qd = np.where(moving, a / tt * (1 - np.cos(w * tc)), 0.0)
        qdd = np.where(moving, a / tt * w * np.sin(w * tc), 0.0)
        return np.stack([q, qd, qdd])

    def functions(self, t):
        """(phi, phi', phi'') of the basis at times t, (3, len(t), n_terms); zero outside [0, T]."""
        t = np.asarray(t, dtype=np.float64)
        tt = self.duration
        p = np.pi / tt
        tc = np.clip(t, 0.0, tt)[:, None]
        k = np.arange(1, self.n_terms + 1)[None, :]
        s, s1, s2 = np.sin(p * tc) ** 2, p * np.sin(2 * p * tc), 2 * p * p * np.cos(2 * p * tc)
        g, g1, g2 = np.sin(k * p * tc), k * p * np.cos(k * p * tc), -((k * p) ** 2) * np.sin(k * p * tc)
        inside = ((t > 0) & (t < tt))[:, None]
        return np.stack([s * g, np.where(inside, s1 * g + s * g1, 0.0),
                         np.where(inside, s2 * g + 2 * s1 * g1 + s * g2, 0.0)])

    def evaluate(self, c, t):
        """(q, qdot, qddot) at times t for coefficients c (n_terms,), (3, len(t))."""
        return self.base(t) + self.functions(t) @ np.asarray(c, dtype=np.float64)


@dataclass
class MoveLimits:
    """Joint rate and acceleration bounds [rad/s, rad/s^2] (the acceleration bound stands for the torque limit,
    tau ~ J_eff qddot), enforced by the quadratic penalty weight * mean(relu(|x| / bound - 1)^2) on a grid."""

    max_rate: float
    max_accel: float
    weight: float = 10.0
    grid: int = 2001

    def penalty(self, basis: MoveBasis, c):
        """(P, dP/dc) of the limit penalty for coefficients c."""
        t = np.linspace(0.0, basis.duration, self.grid)
        x = basis.evaluate(c, t)
        f = basis.functions(t)
        p, grad = 0.0, np.zeros(basis.n_terms)
        for row, bound in ((1, self.max_rate), (2, self.max_accel)):
            over = np.maximum(np.abs(x[row]) / bound - 1.0, 0.0)
            p += self.weight * np.mean(over**2)
            grad += self.weight * 2.0 / t.size * (over * np.sign(x[row]) / bound) @ f[row]
        return p, grad

    def violation(self, basis: MoveBasis, c):
        """(max |qdot| / max_rate, max |qddot| / max_accel) on the grid: <= 1 where the limits hold."""
        t = np.linspace(0.0, basis.duration, self.grid)
        x = basis.evaluate(c, t)
        return float(np.abs(x[1]).max() / self.max_rate), float(np.abs(x[2]).max() / self.max_accel)


@dataclass
class OptimizationResult:
    coefficients: np.ndarray
    cost_initial: float
    cost_final: float
    history: list
    iterations: int
    evaluations: int
    message: str


def optimize_move(objective, basis: MoveBasis, limits: MoveLimits | None, c0=None, maxiter: int = 30,
                  scale: float | None = None, step: float = 0.05, bound: float | None = None,
                  failed_cost: float = 100.0) -> OptimizationResult:
    """Minimises objective(c) / scale + limits.penalty(c) over the coefficients with scipy's L-BFGS-B.

    objective(c) -> (J, dJ/dc) (the simulation cost and its adjoint gradient); scale divides J (default: J at c0,
    so the optimiser works on O(1) numbers). The optimiser's variables are c / step (its first trial moves c by
    about `step` [rad]); bound: optional box |c_k| <= bound [rad]. A trial whose simulation fails (RuntimeError:
    a step did not converge) costs failed_cost with a zero gradient, so the line search backs off.
    history: the total cost of each evaluation (scaled)."""
    c0 = np.zeros(basis.n_terms) if c0 is None else np.asarray(c0, dtype=np.float64)
    history = []

    def total(x):
        nonlocal scale
        c = x * step
        try:
            j, g = objective(c)
        except RuntimeError:
            history.append(failed_cost)
            return failed_cost, np.zeros_like(x)
        if scale is None:
            scale = max(float(j), 1e-300)
        j, g = j / scale, np.asarray(g, dtype=np.float64) / scale
        if limits is not None:
            p, gp = limits.penalty(basis, c)
            j, g = j + p, g + gp
        history.append(float(j))
        return j, g * step

    bounds = None if bound is None else [(-bound / step, bound / step)] * basis.n_terms
    res = scipy.optimize.minimize(total, c0 / step, jac=True, method="L-BFGS-B", bounds=bounds,
                                  options={"maxiter": maxiter, "ftol": 0.0, "gtol": 0.0})
    return OptimizationResult(coefficients=np.asarray(res.x) * step, cost_initial=history[0],
                              cost_final=float(res.fun), history=history, iterations=int(res.nit),
                              evaluations=int(res.nfev), message=str(res.message))
