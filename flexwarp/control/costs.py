"""Stage cost of the two-link arm tasks, on the device (rollouts) and in NumPy with its gradient (adjoint MPC).

Per step of length h, with the tip p (node pose times offset), its rigid position r(q) = (l1 c1 + l2 c12,
l1 s1 + l2 s12) from the joint angles, the in-plane deflection d = p_xy - r(q), the target g and the joint forces f:

    c = h [ w_track |p_xy - g_xy|^2 + w_defl |d|^2 + w_bound max(0, |d| - bound)^2 + w_vel |u_tip|^2
            + w_effort |f|^2 ]

u_tip is the tip node's body-frame linear velocity (its speed; the tip offset of a flexible link is zero). A
rollout that failed (status != 0) adds FAIL_COST per step. The last step of a horizon is weighted by h + terminal
instead of h (terminal [s]). Gravity sags the tip along -z: only x, y are scored.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from flexwarp.errors import InputError

FAIL_COST = 1.0e6


@dataclass
class CostWeights:
    """Weights of the stage cost (module docstring); bound [m] on the in-plane tip deflection."""

    track: float = 100.0
    defl: float = 10.0
    bound_weight: float = 2.0e5
    bound: float = 0.05
    vel: float = 1.0
    effort: float = 1.0e-3
    terminal: float = 0.5  # [s]: the last step of a horizon counts as if held this long (h + terminal)

    def check(self):
        for k, v in self.__dict__.items():
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"cost weight {k} must be a finite number >= 0, got {v!r}")


@wp.kernel
def arm_stage_cost(
    # Model:
    tip_node: int,
    tip_offset: wp.vec3d,
    l1: wp.float64,
    l2: wp.float64,
    h: wp.float64,  # step weight [s] (h, or h + terminal at the horizon's end)
    w: wp.array(dtype=wp.float64),  # track, defl, bound_weight, bound, vel, effort
    k_rep: int,
    # Data in:
    pose_in: wp.array2d(dtype=wp.mat44d),
    q_in: wp.array2d(dtype=wp.float64),
    v_in: wp.array2d(dtype=wp.float64),
    force_in: wp.array2d(dtype=wp.float64),
    status_in: wp.array(dtype=wp.int32),
    target_in: wp.array(dtype=wp.vec3d),
    # Data out:
    cost_out: wp.array(dtype=wp.float64),
):
    r = wp.tid()
    hm = pose_in[r, tip_node]
    px = hm[0, 3] + hm[0, 0] * tip_offset[0] + hm[0, 1] * tip_offset[1] + hm[0, 2] * tip_offset[2]
    py = hm[1, 3] + hm[1, 0] * tip_offset[0] + hm[1, 1] * tip_offset[1] + hm[1, 2] * tip_offset[2]
    q1 = q_in[r, 0]
    q12 = q1 + q_in[r, 1]
    dx = px - (l1 * wp.cos(q1) + l2 * wp.cos(q12))
    dy = py - (l1 * wp.sin(q1) + l2 * wp.sin(q12))
    g = target_in[r // k_rep]
    ex = px - g[0]
    ey = py - g[1]
    dn = wp.sqrt(dx * dx + dy * dy)
    over = wp.max(dn - w[3], wp.float64(0.0))
    b = 6 * tip_node
    speed2 = v_in[r, b] * v_in[r, b] + v_in[r, b + 1] * v_in[r, b + 1] + v_in[r, b + 2] * v_in[r, b + 2]
    f2 = force_in[r, 0] * force_in[r, 0] + force_in[r, 1] * force_in[r, 1]
    c = w[0] * (ex * ex + ey * ey) + w[1] * dn * dn + w[2] * over * over + w[4] * speed2 + w[5] * f2
    if status_in[r] != 0:
        c = c + wp.float64(FAIL_COST)
    cost_out[r] = cost_out[r] + h * c


def weights_array(cw: CostWeights, device) -> wp.array:
    cw.check()
    return wp.array([cw.track, cw.defl, cw.bound_weight, cw.bound, cw.vel, cw.effort], dtype=wp.float64,
                    device=device)


def stage_cost_np(y, targets, l1, l2, h, cw: CostWeights):
    """Cost of y (B, N, 8) = (tip xyz, q1, q2, tip body linear velocity) against targets (B, N, 3) without the
    effort term: (J (B,), dJ/dy (B, N, 8))."""
    q1, q12 = y[..., 3], y[..., 3] + y[..., 4]
    c1, s1, c12, s12 = np.cos(q1), np.sin(q1), np.cos(q12), np.sin(q12)
    d = np.stack([y[..., 0] - l1 * c1 - l2 * c12, y[..., 1] - l1 * s1 - l2 * s12], axis=-1)
    e = y[..., :2] - targets[..., :2]
    dn = np.linalg.norm(d, axis=-1)
    over = np.maximum(dn - cw.bound, 0.0)
    vel = y[..., 5:8]
    c = cw.track * (e**2).sum(-1) + cw.defl * dn**2 + cw.bound_weight * over**2 + cw.vel * (vel**2).sum(-1)
    gd = 2 * cw.defl * d + 2 * cw.bound_weight * (over / np.maximum(dn, 1e-300))[..., None] * d  # dc/dd
    gy = np.zeros_like(y)
    gy[..., :2] = 2 * cw.track * e + gd
    # d = p - r(q): dd/dq1 = (l1 s1 + l2 s12, -l1 c1 - l2 c12), dd/dq2 = (l2 s12, -l2 c12)
    gy[..., 3] = gd[..., 0] * (l1 * s1 + l2 * s12) - gd[..., 1] * (l1 * c1 + l2 * c12)
    gy[..., 4] = gd[..., 0] * l2 * s12 - gd[..., 1] * l2 * c12
    gy[..., 5:8] = 2 * cw.vel * vel
    wt = np.full(y.shape[1], h)
    wt[-1] += cw.terminal
    return (c * wt).sum(-1), gy * wt[:, None]
