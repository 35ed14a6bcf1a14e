"""Stability experiment 3: a tumbling free body integrated through a global rotation vector (RK4, with and without
a reset past pi) against the Lie-group update H <- H exp(h Dq), and the heavy top on flexwarp's spherical joint."""
from __future__ import annotations

import math

import numpy as np

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.kernels.codes import status_text
from flexwarp.solver import GeneralizedAlpha, SolverOptions

TOP_INERTIA = np.array([0.234375, 0.46875, 0.234375])  # the heavy-top disk of Bruls et al. 2012 [kg m^2]


TOP_MASS = 15.0


def free_body_reference(ts, w0, inertia=TOP_INERTIA):
    """Torque-free rigid body: quaternion kinematics + Euler's equations, DOP853 at rtol 1e-12 (no singularity)."""
    from scipy.integrate import solve_ivp
    from scipy.spatial.transform import Rotation

    j = np.asarray(inertia, float)

    def f(t, y):
        x, yy, z, s = y[:4]
        wx, wy, wz = y[4:]
        qd = 0.5 * np.array([s * wx + yy * wz - z * wy, s * wy + z * wx - x * wz, s * wz + x * wy - yy * wx,
                             -x * wx - yy * wy - z * wz])
        return np.r_[qd, -np.cross(y[4:], j * y[4:]) / j]

    sol = solve_ivp(f, (0, ts[-1]), np.r_[0, 0, 0, 1.0, w0], t_eval=ts, method="DOP853", rtol=1e-12, atol=1e-12)
    quat = sol.y[:4].T
    return Rotation.from_quat(quat / np.linalg.norm(quat, axis=1, keepdims=True)).as_matrix()


def so3_tan_inv(psi):
    """T_SO3^{-1}(psi) = I + psi~/2 + c psi~^2 (formulation Sec. 1.4); c blows up at |psi| = 2 pi."""
    phi = float(np.linalg.norm(psi))
    k = se3np.skew(psi)
    if phi < 0.25:
        c = 1 / 12 + phi**2 / 720 + phi**4 / 30240
    else:
        al, be = math.sin(phi) / phi, 2 * (1 - math.cos(phi)) / phi**2
        c = (1 - al / be) / phi**2
    return np.eye(3) + 0.5 * k + c * k @ k


def rotation_vector_rk4(h, t_end, w0, reset=False, inertia=TOP_INERTIA):
    """Classical RK4 on (psi, w): psi' = T^-1(psi) w, J w' = -w x J w. reset: psi <- psi (1 - 2 pi / |psi|) once
    |psi| > pi (the same rotation, the other side of the sphere). Returns rotation errors against the reference."""
    j = np.asarray(inertia, float)
    n = int(round(t_end / h))
    ts = np.arange(n + 1) * h
    ref = free_body_reference(ts, w0, j)
    psi, w = np.zeros(3), np.array(w0, float)

    def f(p, ww):
        return so3_tan_inv(p) @ ww, -np.cross(ww, j * ww) / j

    err, norms, resets = np.zeros(n + 1), np.zeros(n + 1), 0
    for k in range(n):
        k1 = f(psi, w)
        k2 = f(psi + h / 2 * k1[0], w + h / 2 * k1[1])
        k3 = f(psi + h / 2 * k2[0], w + h / 2 * k2[1])
        k4 = f(psi + h * k3[0], w + h * k3[1])
        psi = psi + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        w = w + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if reset and np.linalg.norm(psi) > math.pi:
            psi = psi * (1 - 2 * math.pi / np.linalg.norm(psi))
            resets += 1
        if not np.all(np.isfinite(psi)):
            err[k + 1 :], norms[k + 1 :] = np.nan, np.nan
            break
        norms[k + 1] = np.linalg.norm(psi)
        err[k + 1] = np.linalg.norm(se3np.so3_log(ref[k + 1].T @ se3np.so3_exp(psi)))
    return dict(t=ts, error=err, psi_norm=norms, resets=resets)


def lie_group_free_body(h, t_end, w0, rho_inf=0.9, inertia=TOP_INERTIA, device="cpu"):
    """The same body as one flexwarp node (Lie-group generalized-alpha, H <- H exp(h Dq)), with no joint."""
    b = SceneBuilder(gravity=(0, 0, 0))
    n = b.add_body(TOP_MASS, inertia)
    b.set_velocity(n, np.r_[0.0, 0.0, 0.0, w0])
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    steps = int(round(t_end / h))
    ts = np.arange(steps + 1) * h
    ref = free_body_reference(ts, w0, inertia)
    err = np.zeros(steps + 1)
    for k in range(steps):
        sim.step(state)
        if state.status.numpy()[0]:
            err[k + 1 :] = np.nan
            break
        err[k + 1] = np.linalg.norm(se3np.so3_log(ref[k + 1].T @ state.pose.numpy()[0, n, :3, :3]))
    return dict(t=ts, error=err, status=int(state.status.numpy()[0]))


def heavy_top_spherical(h=1e-3, t_end=0.2, w0=(0.0, 150.0, -4.61538), rho_inf=0.9, return_state=False,
                        device="cpu"):
    """Heavy top of Bruls et al. 2012 with flexwarp's spherical joint (its 3 coordinates are exponential
    coordinates of the relative rotation, re-charted past pi by the solver). Reports the largest |q_J|."""
    w0 = np.asarray(w0, float)
    b = SceneBuilder(gravity=(0, 0, -9.81))
    n = b.add_body(TOP_MASS, TOP_INERTIA, position=(0, 1.0, 0))
    b.set_velocity(n, np.r_[np.cross(w0, [0.0, 1.0, 0.0]), w0])
    b.add_joint("spherical", None, n, position=(0, 0, 0))
    model, state = b.finalize(device=device)
    v = state.v.numpy()
    v[0, 6 * model.n_node : 6 * model.n_node + 3] = w0  # joint rates consistent with the body's (q_J = 0)
    state.v.assign(v)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    qn = [0.0]
    for _ in range(int(round(t_end / h))):
        sim.step(state)
        if state.status.numpy()[0]:
            break
        qn.append(float(np.linalg.norm(state.q.numpy()[0])))
    st = int(state.status.numpy()[0])
    out = dict(status=st, t_fail=float(state.fail_time.numpy()[0]) if st else None, max_q_norm=max(qn),
               status_name=status_text(st))
    if return_state:
        out["com"] = state.positions[0, 0]
    return out
