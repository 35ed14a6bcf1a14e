"""Independent reference for tendon-driven rods: the Cosserat-rod model with general tendon routing of Rucker and
Webster (2011), IEEE T-RO 27(6), "Statics and dynamics of continuum robots with general tendon routing and external
loading", solved as a boundary-value problem with scipy.integrate.solve_bvp (needs scipy).

State (18): p, R (row-major), v, u along the arc length s of a rod clamped at s = 0 (p = 0, R = I, straight
reference v* = e1, u* = 0), no external loads. Each tendon (tension tau, route r(s) = (0, y(s), z(s)) in the section
frame) loads the rod with f = tau dt/ds along its path p + R r (t its unit tangent) and terminates at s = L. In the
body frame, with pb = u x r + r' + v (R&W Eq. 9-17):

    A = -tau pb~^2 / |pb|^3,  B = r~ A,  G = -A r~,  H = -B r~,  a = A (u~ pb + u~ r' + r''),  b = r~ a
    [[K_se + A, G], [B, K_bt + H]] [v'; u'] = [-u~ K_se (v - e1) - a;  -u~ K_bt u - v~ K_se (v - e1) - b]

summed over tendons; p' = R v, R' = R u~. At the tip, K_se (v - e1) = -tau t and K_bt u = r x (-tau t) (the
termination's point load, t = pb / |pb|), plus an optional dead tip load F: K_se (v - e1) += R^T F. Nothing
here uses flexwarp's beam, tendon kernel or SE(3) algebra.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _skew(a):
    """Cross-product matrices of a (..., 3) array, (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    z = np.zeros(a.shape[:-1])
    return np.stack([np.stack([z, -a[..., 2], a[..., 1]], -1), np.stack([a[..., 2], z, -a[..., 0]], -1),
                     np.stack([-a[..., 1], a[..., 0], z], -1)], -2)


def _mv(m, x):
    return np.einsum("...ij,...j->...i", m, x)


@dataclass(frozen=True)
class HelicalRoute:
    """r(s) = rho(s) (0, cos phi, sin phi), phi = phase + 2 pi turns s / length, rho(s) = radius + (radius_end -
    radius) s / length (radius_end None: constant): straight when turns = 0, tapered when radius_end differs."""

    radius: float
    turns: float
    phase: float
    length: float
    radius_end: float | None = None

    def __call__(self, s):
        """r, r', r'' at the points s (m,) (body frame), each (m, 3) [m, -, 1/m]."""
        w = 2 * math.pi * self.turns / self.length
        s = np.atleast_1d(np.asarray(s, dtype=float))
        phi = self.phase + w * s
        c, sn, z = np.cos(phi), np.sin(phi), np.zeros(phi.shape)
        drho = 0.0 if self.radius_end is None else (self.radius_end - self.radius) / self.length
        rho = self.radius + drho * s
        e, de = np.column_stack([z, c, sn]), np.column_stack([z, -sn, c])  # de/dphi; d2e/dphi2 = -e
        return (rho[:, None] * e, drho * e + (rho * w)[:, None] * de,
                2 * drho * w * de - (rho * w * w)[:, None] * e)


def _rates(s, y, kse, kbt, tendons):
    """y' at the points s (m,), y (18, m) (R&W Eq. 17)."""
    m = s.size
    rot = y[3:12].T.reshape(m, 3, 3)
    v, u = y[12:15].T, y[15:18].T
    uh, vh = _skew(u), _skew(v)
    ve = v - np.array([1.0, 0.0, 0.0])
    a_sum, b_sum = np.zeros((m, 3)), np.zeros((m, 3))
    a_m, b_m, g_m, h_m = (np.zeros((m, 3, 3)) for _ in range(4))
    for tau, route in tendons:
        r, rd, rdd = route(s)
        pb = _mv(uh, r) + rd + v
        npb = np.linalg.norm(pb, axis=1)[:, None, None]
        ph = _skew(pb)
        ai = -tau * ph @ ph / npb**3
        rh = _skew(r)
        bi = rh @ ai
        a_m, b_m = a_m + ai, b_m + bi
        g_m, h_m = g_m - ai @ rh, h_m - bi @ rh
        av = _mv(ai, _mv(uh, pb) + _mv(uh, rd) + rdd)
        a_sum, b_sum = a_sum + av, b_sum + _mv(rh, av)
    c = -_mv(uh, u @ kbt.T) - _mv(vh, ve @ kse.T) - b_sum
    d = -_mv(uh, ve @ kse.T) - a_sum
    lhs = np.concatenate([np.concatenate([kse + a_m, g_m], 2), np.concatenate([b_m, kbt + h_m], 2)], 1)
    dvu = np.linalg.solve(lhs, np.concatenate([d, c], 1)[..., None])[..., 0]
    return np.concatenate([_mv(rot, v).T, (rot @ uh).reshape(m, 9).T, dvu.T])


def _tip_residual(yl, length, kse, kbt, tendons, tip_force=None):
    v, u = yl[12:15], yl[15:18]
    force, moment = np.zeros(3), np.zeros(3)
    if tip_force is not None:  # a dead load at the tip's centreline (world frame): n(L) += R^T F
        force += yl[3:12].reshape(3, 3).T @ tip_force
    for tau, route in tendons:
        r, rd, _ = (x[0] for x in route(np.array([length])))
        pb = np.cross(u, r) + rd + v
        t = pb / np.linalg.norm(pb)
        force -= tau * t
        moment += np.cross(r, -tau * t)
    return np.concatenate([kse @ (v - np.array([1.0, 0, 0])) - force, kbt @ u - moment])


def solve_tendon_rod(length, stiffness, tendons, n_mesh=101, tol=1e-5, steps=1, tip_force=None):
    """Shape of a clamped rod driven by tendons [(tension [N], route)], route(s) -> (r, r', r'') in the section
    frame, terminating at the tip; stiffness: the 6x6 sectional K = diag(EA, GA2, GA3, GJ, EI2, EI3) (flexwarp
    order); tip_force: an optional dead load [N] (world frame) at the tip. Solved by solve_bvp with the tensions
    (and the tip force) ramped in `steps` (each solve starts from the last).
    Returns (s (m,), p (m, 3), R (m, 3, 3)) on the final mesh."""
    from scipy.integrate import solve_bvp

    k = np.asarray(stiffness, dtype=float)
    kse, kbt = k[:3, :3], k[3:, 3:]
    s = np.linspace(0.0, length, n_mesh)
    y = np.zeros((18, n_mesh))
    y[0] = s
    y[3:12] = np.eye(3).reshape(-1, 1)
    y[12] = 1.0
    for j in range(1, steps + 1):
        tens = [(tau * j / steps, route) for tau, route in tendons]
        tip = None if tip_force is None else np.asarray(tip_force, dtype=float) * j / steps

        def fun(ss, yy, tens=tens):
            return _rates(ss, yy, kse, kbt, tens)

        def bc(y0, yl, tens=tens, tip=tip):
            return np.concatenate([y0[:3], y0[3:12] - np.eye(3).reshape(-1), _tip_residual(yl, length, kse, kbt,
                                                                                               tens, tip)])

        sol = solve_bvp(fun, bc, s, y, tol=tol, max_nodes=20000)
        if not sol.success:
            raise RuntimeError(f"solve_bvp: {sol.message}")
        s, y = sol.x, sol.y
    return s, y[:3].T.copy(), y[3:12].T.reshape(-1, 3, 3).copy()
