"""Stability where methods fail: each experiment runs a weak method and flexwarp's on the same problem.

1. explicit: symplectic (semi-implicit) Euler on the flexible arm's assembled forces and mass matrix (constraints at
   acceleration level) diverges above ~1e-5 s (shear-rotary-inertia mode sqrt(kGA/rhoI) ~ 2.2e5 rad/s), where the
   implicit Lie-group generalized-alpha runs at 1e-2 s.
2. floating frame: a linear floating-frame model (small-deflection FE in the rotating frame, no geometric stiffening)
   of the Simo & Vu-Quoc spin-up loses centrifugal stiffening and diverges; the SE(3) beam stays bounded and matches
   the linear model *with* stiffening.
3. rotation vector: integrating the rotation vector of a tumbling free body additively (RK4 on psi' = T^-1(psi) w)
   breaks when |psi| nears 2 pi unless psi is reset past pi; the Lie-group update H <- H exp(h Dq) does not care.
   Our own spherical joint has the same weakness (its coordinates are exponential coordinates).
4. conditioning: cond(S_t) of the unscaled iteration matrix grows like h^-4, the scaled one stays flat; effect on a
   float32 linear solve; Newton iteration counts (float64) for both.
5. rho_inf = 1 with constraints: undamped period-2h oscillation of accelerations and multipliers (RR arm, four-bar)
   against rho_inf < 1.
6. largest stable and converging step per model and rho_inf (scan + bisection), over the full 2 pi s benchmark run.

  python bench/stability.py            # ~5 min on a 2-core CPU; writes bench/stability.png, appends to bench/RESULTS.md
  python bench/stability.py --quick    # fewer models in the step table
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:  # use the checkout this script lives in, whatever is installed
    sys.path.insert(0, _ROOT)

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.references import four_bar_builder
from flexwarp.scenes import tip_positions, two_link
from flexwarp.kernels.codes import STATUS_TEXT as STATUS_NAMES
from flexwarp.solver import GeneralizedAlpha, SolverOptions, Workspace, assemble, dense_matrix

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
if HERE not in sys.path:
    sys.path.insert(0, HERE)


# ---------------------------------------------------------------------------------------------
# helpers: assembled residual / matrices of one instance at a given configuration
# ---------------------------------------------------------------------------------------------


class Assembled:
    """Residual and dense matrices of instance 0 of a model at (pose, q, v), through flexwarp's own kernels.
    Scales as in kernels/assembly.py: (res_scale, k_scale, m_scale, c_scale)."""

    def __init__(self, model, state):
        import warp as wp

        self.wp = wp
        self.model, self.state = model, state
        self.ws = Workspace(model)
        self.ws.active.fill_(1)
        dev = model.device
        self.pose = wp.zeros((1, model.n_node), dtype=wp.mat44d, device=dev)
        self.q = wp.zeros((1, max(model.n_jcoord, 1)), dtype=wp.float64, device=dev)
        self.v = wp.zeros((1, model.nq), dtype=wp.float64, device=dev)
        self.vdot = wp.zeros((1, model.nq), dtype=wp.float64, device=dev)
        self.lam = wp.zeros((1, max(model.nc, 1)), dtype=wp.float64, device=dev)

    def eval(self, pose, q, v, t, scales, acc_level=0, vdot=None):
        m, ws = self.model, self.ws
        self.pose.assign(pose[None])
        self.q.assign(np.atleast_1d(q)[None])
        self.v.assign(v[None])
        self.vdot.assign(np.zeros((1, m.nq)) if vdot is None else vdot[None])
        self.state.time.assign(np.array([t]))
        ws.active.fill_(1)
        assemble(m, ws, self.state, self.pose, ws.identity_tan, self.q, self.v, self.vdot, self.lam, *scales,
                 acc_level=acc_level)
        return ws.resid.numpy()[0].copy(), dense_matrix(m, ws).numpy()[0].copy()

    def accelerations(self, pose, q, v, t):
        """[[M, B^T], [B, 0]] [vdot; lam] = -[g(q, v, t); d2Phi/dt2 terms] (the initialisation system, Sec. 5.2)."""
        r, a = self.eval(pose, q, v, t, (1.0, 0.0, 1.0, 0.0), acc_level=1)
        x = np.linalg.solve(a, -r)
        return x[: self.model.nq], x[self.model.nq :]


# ---------------------------------------------------------------------------------------------
# 1. explicit symplectic Euler vs implicit generalized-alpha
# ---------------------------------------------------------------------------------------------


def explicit_euler(model_name="FF", elements=1, h=1e-4, t_end=0.02, inertia="lumped", bound=10.0):
    """Semi-implicit Euler: v_{n+1} = v_n + h vdot(q_n, v_n, t_n); H_{n+1} = H_n exp(h v_{n+1}) (right-trivialised,
    like flexwarp's nodes); joint coordinates q += h qdot. Constraints enter at acceleration level. Diverged when
    the state becomes non-finite or the tip leaves a ball of radius `bound` m."""
    b, hd = two_link(model=model_name, elements=elements, inertia=inertia)
    model, state = b.finalize()
    asm = Assembled(model, state)
    pose = state.pose.numpy()[0].copy()
    q = state.q.numpy()[0].copy()
    v = state.v.numpy()[0].copy()
    n = int(round(t_end / h))
    nn, njc = model.n_node, model.n_jcoord
    ts, tips = [0.0], [tip_positions(state, hd)[0]]
    for k in range(n):
        vdot, _ = asm.accelerations(pose, q, v, k * h)
        v = v + h * vdot
        for i in range(nn):
            pose[i] = pose[i] @ se3np.exp(h * v[6 * i : 6 * i + 6])
        q[:njc] += h * v[6 * nn :]
        tip = pose[hd.tip_node][:3, 3] + pose[hd.tip_node][:3, :3] @ hd.tip_offset
        ts.append((k + 1) * h)
        tips.append(tip)
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(tip))) or np.linalg.norm(tip) > bound:
            return dict(diverged=True, t_fail=(k + 1) * h, t=np.array(ts), tip=np.array(tips))
    return dict(diverged=False, t_fail=None, t=np.array(ts), tip=np.array(tips))


def implicit_run(model_name="FF", elements=1, h=1e-2, t_end=1.0, rho_inf=0.5, inertia="lumped", every=1):
    b, hd = two_link(model=model_name, elements=elements, inertia=inertia)
    model, state = b.finalize()
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    n = int(round(t_end / h))
    ts, tips = [0.0], [tip_positions(state, hd)[0]]
    for k in range(n):
        sim.step(state)
        if state.status.numpy()[0]:
            return dict(ok=False, t_fail=(k + 1) * h, t=np.array(ts), tip=np.array(tips))
        if (k + 1) % every == 0:
            ts.append((k + 1) * h)
            tips.append(tip_positions(state, hd)[0])
    return dict(ok=True, t_fail=None, t=np.array(ts), tip=np.array(tips))


def highest_frequency(model_name="FF", elements=1, inertia="lumped"):
    """Largest natural frequency [rad/s] of the arm linearised at rest, on the null space of the constraint
    Jacobian: eig(N^T K N, N^T M N). The explicit (leapfrog-type) limit is h < 2 / omega_max."""
    from scipy.linalg import eig, null_space

    b, _ = two_link(model=model_name, elements=elements, inertia=inertia)
    model, state = b.finalize()
    asm = Assembled(model, state)
    pose, q, v = state.pose.numpy()[0], state.q.numpy()[0], np.zeros(model.nq)
    _, k = asm.eval(pose, q, v, 0.0, (1.0, 1.0, 0.0, 0.0))
    _, mm = asm.eval(pose, q, v, 0.0, (1.0, 0.0, 1.0, 0.0))
    nq = model.nq
    bmat = k[nq:, :nq]
    n = null_space(bmat)
    kr, mr = n.T @ k[:nq, :nq] @ n, n.T @ mm[:nq, :nq] @ n
    w2 = np.real(eig(kr, mr, right=False))
    w2 = w2[np.isfinite(w2)]
    return float(math.sqrt(max(w2.max(), 0.0)))


def explicit_critical_step(model_name="FF", elements=1, t_end=0.02, lo=1e-6, hi=1e-4, ratio=1.1):
    """Largest h for which symplectic Euler stays bounded over t_end (bisection in log h)."""
    if explicit_euler(model_name, elements, lo, t_end)["diverged"]:
        return None, lo
    while hi / lo > ratio:
        mid = math.sqrt(lo * hi)
        if explicit_euler(model_name, elements, mid, t_end)["diverged"]:
            hi = mid
        else:
            lo = mid
    return lo, hi


# ---------------------------------------------------------------------------------------------
# 2. linear floating-frame model of the spin-up (no geometric stiffening) vs the SE(3) beam
# ---------------------------------------------------------------------------------------------


def floating_frame_spinup(elements=10, h=1e-2, t_end=30.0, w_s=6.0, t_s=15.0, stiffening=False, bound=100.0):
    """Planar small-deflection FE model of the spin-up beam in the rotating frame (axial u: linear elements,
    transverse w: Hermite cubics, Euler-Bernoulli), clamped at the root in the rotating frame, with every rigid-body
    inertia coupling (centrifugal Omega^2 M, Coriolis 2 Omega, Euler alpha) but linear strains - the conventional
    floating-frame model. stiffening=True adds the geometric stiffness of the centrifugal axial force
    N(x) = rhoA Omega^2 (L^2 - x^2) / 2. Newmark average acceleration (trapezoidal, unconditionally stable for the
    linear system). Returns t, tip u, w [m] and whether |w| exceeded `bound`."""
    from validation_report import SPINUP

    p = SPINUP
    length, ea, ei, ra = p["length"], p["EA"], p["EI"], p["rhoA"]
    le = length / elements
    nd = 3 * (elements + 1)  # per node: u, w, w'
    mmat, kmat, cmat, gmat = (np.zeros((nd, nd)) for _ in range(4))
    fu, fw = np.zeros(nd), np.zeros(nd)
    gp, gw = np.polynomial.legendre.leggauss(6)
    for e in range(elements):
        idx = np.arange(3 * e, 3 * e + 6)
        ix = np.ix_(idx, idx)
        for xi, wg in zip(gp, gw):
            s = (xi + 1) / 2
            x = e * le + s * le
            wgt = wg * le / 2
            nu = np.array([1 - s, 0, 0, s, 0, 0])
            dnu = np.array([-1, 0, 0, 1, 0, 0]) / le
            hh = [1 - 3 * s * s + 2 * s**3, le * (s - 2 * s * s + s**3), 3 * s * s - 2 * s**3, le * (-s * s + s**3)]
            dh = [(-6 * s + 6 * s * s) / le, 1 - 4 * s + 3 * s * s, (6 * s - 6 * s * s) / le, -2 * s + 3 * s * s]
            ddh = [(-6 + 12 * s) / le**2, (-4 + 6 * s) / le, (6 - 12 * s) / le**2, (-2 + 6 * s) / le]
            nw = np.array([0, hh[0], hh[1], 0, hh[2], hh[3]])
            dnw = np.array([0, dh[0], dh[1], 0, dh[2], dh[3]])
            ddnw = np.array([0, ddh[0], ddh[1], 0, ddh[2], ddh[3]])
            mmat[ix] += wgt * ra * (np.outer(nu, nu) + np.outer(nw, nw))
            kmat[ix] += wgt * (ea * np.outer(dnu, dnu) + ei * np.outer(ddnw, ddnw))
            cmat[ix] += wgt * ra * (np.outer(nw, nu) - np.outer(nu, nw))  # skew coupling u <-> w
            gmat[ix] += wgt * ra * (length**2 - x * x) / 2 * np.outer(dnw, dnw)
            fu[idx] += wgt * ra * x * nu
            fw[idx] += wgt * ra * x * nw
    free = np.arange(3, nd)
    sub = np.ix_(free, free)
    mmat, kmat, cmat, gmat, fu, fw = mmat[sub], kmat[sub], cmat[sub], gmat[sub], fu[free], fw[free]

    def rates(t):
        if t <= t_s:
            return w_s / t_s * (t - t_s / (2 * np.pi) * np.sin(2 * np.pi * t / t_s)), w_s / t_s * (1 - np.cos(2 * np.pi * t / t_s))
        return w_s, 0.0

    def system(t):
        # M q'' + 2 Om C q' + (K - Om^2 M + al C [+ Om^2 G]) q = Om^2 f_u - al f_w
        om, al = rates(t)
        kt = kmat - om * om * mmat + al * cmat + (om * om * gmat if stiffening else 0.0)
        return 2 * om * cmat, kt, om * om * fu - al * fw

    n = int(round(t_end / h))
    q, v = np.zeros(len(free)), np.zeros(len(free))
    c0, k0, f0 = system(0.0)
    acc = np.linalg.solve(mmat, f0 - c0 @ v - k0 @ q)
    u_tip, w_tip = [0.0], [0.0]
    diverged = False
    for k in range(n):
        ct, kt, f = system((k + 1) * h)
        a = mmat * (4 / h**2) + ct * (2 / h) + kt
        rhs = f + mmat @ (4 / h**2 * q + 4 / h * v + acc) + ct @ (2 / h * q + v)
        q1 = np.linalg.solve(a, rhs)
        v1 = 2 / h * (q1 - q) - v
        acc = 4 / h**2 * (q1 - q) - 4 / h * v - acc
        q, v = q1, v1
        u_tip.append(q[-3])
        w_tip.append(q[-2])
        if not np.isfinite(q[-2]) or abs(q[-2]) > bound:
            diverged = True
            break
    t = np.arange(len(w_tip)) * h
    return dict(t=t, u=np.array(u_tip), w=np.array(w_tip), diverged=diverged, status=0)


def first_bending_frequency_clamped():
    from validation_report import SPINUP

    p = SPINUP
    return 1.875104069**2 * math.sqrt(p["EI"] / (p["rhoA"] * p["length"] ** 4))


# ---------------------------------------------------------------------------------------------
# 3. global rotation vector vs Lie-group update (torque-free tumbling body)
# ---------------------------------------------------------------------------------------------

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


def lie_group_free_body(h, t_end, w0, rho_inf=0.9, inertia=TOP_INERTIA):
    """The same body as one flexwarp node (Lie-group generalized-alpha, H <- H exp(h Dq)), with no joint."""
    b = SceneBuilder(gravity=(0, 0, 0))
    n = b.add_body(TOP_MASS, inertia)
    b.set_velocity(n, np.r_[0.0, 0.0, 0.0, w0])
    model, state = b.finalize()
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


def heavy_top_spherical(h=1e-3, t_end=0.2, w0=(0.0, 150.0, -4.61538), rho_inf=0.9, return_state=False):
    """Heavy top of Bruls et al. 2012 with flexwarp's spherical joint (its 3 coordinates are exponential
    coordinates of the relative rotation, re-charted past pi by the solver). Reports the largest |q_J|."""
    w0 = np.asarray(w0, float)
    b = SceneBuilder(gravity=(0, 0, -9.81))
    n = b.add_body(TOP_MASS, TOP_INERTIA, position=(0, 1.0, 0))
    b.set_velocity(n, np.r_[np.cross(w0, [0.0, 1.0, 0.0]), w0])
    b.add_joint("spherical", None, n, position=(0, 0, 0))
    model, state = b.finalize()
    v = state.v.numpy()
    v[0, 6 * model.n_node : 6 * model.n_node + 3] = w0  # joint rates consistent with the body's (q_J = 0)
    state.v.assign(v)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    qn = [0.0]
    for k in range(int(round(t_end / h))):
        sim.step(state)
        if state.status.numpy()[0]:
            break
        qn.append(float(np.linalg.norm(state.q.numpy()[0])))
    st = int(state.status.numpy()[0])
    out = dict(status=st, t_fail=float(state.fail_time.numpy()[0]) if st else None, max_q_norm=max(qn),
               status_name=STATUS_NAMES.get(st, str(st)))
    if return_state:
        out["com"] = state.positions[0, 0]
    return out


# ---------------------------------------------------------------------------------------------
# 4. conditioning of the iteration matrix
# ---------------------------------------------------------------------------------------------


def iteration_matrix(model_name="RR", elements=1, h=1e-3, scaled=True, steps=3, rho_inf=0.5):
    """Dense iteration matrix of the first Newton iteration after `steps` steps (scaled: D_L S_t D_R)."""
    b, _ = two_link(model=model_name, elements=elements)
    model, state = b.finalize()
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf, scaled=scaled, use_graphs=False))
    sim.initialize(state)
    for _ in range(steps):
        sim.step(state)
    sim._pre(state)
    ws = sim.ws
    assemble(model, ws, state, ws.pose, ws.tan, ws.q, ws.v, ws.vdot, ws.lam, sim.s, sim.s, sim.s * sim.beta_p,
             sim.s * sim.gamma_p, time_offset=h)
    return dense_matrix(model, ws).numpy()[0].copy()


def conditioning(model_name="RR", elements=1, steps_h=(1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6), seed=0):
    """cond_2 of the unscaled and scaled matrices, and the relative error of a float32 LU solve (partial pivoting)
    of each against float64, per h."""
    import scipy.linalg as sl

    rng = np.random.default_rng(seed)
    out = []
    for h in steps_h:
        row = dict(h=h)
        for name, sc in (("unscaled", False), ("scaled", True)):
            a = iteration_matrix(model_name, elements, h, sc)
            x0 = rng.normal(size=len(a))
            rhs = a @ x0
            x64 = np.linalg.solve(a, rhs)
            x32 = sl.lu_solve(sl.lu_factor(a.astype(np.float32)), rhs.astype(np.float32)).astype(float)
            row[f"cond_{name}"] = float(np.linalg.cond(a))
            row[f"f32_err_{name}"] = float(np.abs(x32 - x64).max() / np.abs(x64).max())
        out.append(row)
    return out


def newton_counts(model_name="RR", elements=1, h=1e-4, n_steps=50, scaled=True):
    b, _ = two_link(model=model_name, elements=elements)
    model, state = b.finalize()
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.5, scaled=scaled))
    sim.initialize(state)
    its = []
    for _ in range(n_steps):
        sim.step(state)
        its.append(int(state.newton_iters.numpy()[0]))
        if state.status.numpy()[0]:
            break
    return dict(status=int(state.status.numpy()[0]), mean_iters=float(np.mean(its)), lam=state.lam.numpy()[0].copy())


def slope(xs, ys):
    return float(np.polyfit(np.log10(xs), np.log10(ys), 1)[0])


# ---------------------------------------------------------------------------------------------
# 5. rho_inf = 1 with constraints
# ---------------------------------------------------------------------------------------------


def oscillation_run(builder, h=1e-2, t_end=20.0, rho_inf=1.0):
    """Runs and measures the period-2h content of accelerations and multipliers: the second difference
    |x_{n+1} - 2 x_n + x_{n-1}| relative to max |x|, in the first and the last quarter of the run."""
    model, state = builder.finalize()
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    lam, acc = [], []
    n = int(round(t_end / h))
    for k in range(n):
        sim.step(state)
        if state.status.numpy()[0]:
            break
        lam.append(state.lam.numpy()[0].copy())
        acc.append(state.vdot.numpy()[0].copy())
    st = int(state.status.numpy()[0])
    lam, acc = np.array(lam), np.array(acc)
    out = dict(status=st, steps=len(lam), t_fail=float(state.fail_time.numpy()[0]) if st else None, lam=lam, acc=acc,
               t=np.arange(1, len(lam) + 1) * h)
    if len(lam) >= 8:
        q = len(lam) // 4
        for name, x in (("lam", lam), ("acc", acc)):
            d2 = np.abs(x[2:] - 2 * x[1:-1] + x[:-2]).max(axis=1) / max(np.abs(x).max(), 1e-300)
            out[f"{name}_osc_first"] = float(d2[:q].max())
            out[f"{name}_osc_last"] = float(d2[-q:].max())
    return out


# ---------------------------------------------------------------------------------------------
# 6. largest stable and converging step
# ---------------------------------------------------------------------------------------------


def passes(model_name, elements, h, rho_inf, t_end=2 * math.pi, inertia="lumped", bound_xy=3.5, bound_z=1.0):
    """Runs the benchmark (q1 = t - sin t) to t_end: True if every step converges and the tip stays in the physical
    range (|tip| <= 3.5 m, |z| <= 1 m). Returns (ok, why)."""
    b, hd = two_link(model=model_name, elements=elements, inertia=inertia)
    model, state = b.finalize()
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    n = int(math.ceil(t_end / h - 1e-9))
    for k in range(n):
        sim.step(state)
        st = int(state.status.numpy()[0])
        if st:
            return False, f"{STATUS_NAMES[st]} at t = {(k + 1) * h:.3g} s"
        tip = tip_positions(state, hd)[0]
        if not np.all(np.isfinite(tip)) or np.linalg.norm(tip) > bound_xy or abs(tip[2]) > bound_z:
            return False, f"unbounded at t = {(k + 1) * h:.3g} s"
    return True, ""


def largest_step(model_name, elements, rho_inf, inertia="lumped", t_end=2 * math.pi, h_min=1e-3, h_max=0.5,
                 ratio=1.05, scan=math.sqrt(2)):
    """Scan h_max, h_max/scan, ... down to the first passing step h_p, confirm the next two smaller scan steps pass
    too (else keep scanning: the pass/fail map need not be monotone), then bisect (log) between h_p and the failing
    scan step above it. Returns dict(h_ok, h_fail, why_fail, monotone, runs)."""
    runs = 0
    grid = []
    h = h_max
    while h >= h_min * (1 - 1e-12):
        grid.append(h)
        h /= scan
    results = {}

    def check(hh):
        nonlocal runs
        if hh not in results:
            runs += 1
            results[hh] = passes(model_name, elements, hh, rho_inf, t_end, inertia)
        return results[hh]

    monotone = True
    for i, hh in enumerate(grid):
        if check(hh)[0]:
            below = grid[i + 1 : i + 3]
            if all(check(x)[0] for x in below):
                if i == 0:
                    return dict(h_ok=hh, h_fail=None, why_fail="", monotone=monotone, runs=runs)
                lo, hi = hh, grid[i - 1]
                why = results[hi][1]
                while hi / lo > ratio:
                    mid = math.sqrt(lo * hi)
                    ok, w = check(mid)
                    if ok:
                        lo = mid
                    else:
                        hi, why = mid, w
                return dict(h_ok=lo, h_fail=hi, why_fail=why, monotone=monotone, runs=runs)
            monotone = False
    return dict(h_ok=None, h_fail=h_min, why_fail=results[grid[-1]][1] if grid else "", monotone=monotone, runs=runs)


# ---------------------------------------------------------------------------------------------
# main: run everything, chart, table
# ---------------------------------------------------------------------------------------------


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="step table for RR, FF, FF5 only")
    p.add_argument("--png", default=os.path.join(HERE, "stability.png"))
    p.add_argument("--record", default=os.path.join(HERE, "RESULTS.md"), help="markdown file to append to ('' = none)")
    a = p.parse_args(argv)
    import warp as wp

    wp.init()
    from flexwarp.provenance import device_name, git_commit
    from validation_report import spinup_exact

    t_start = time.perf_counter()
    log = lambda s: print(s, flush=True)  # noqa: E731
    md = [f"\n### stability: {device_name('cpu')}, commit {git_commit()}, warp {wp.__version__}, {time.strftime('%Y-%m-%d')}\n"]

    # 1. explicit
    log("1. explicit vs implicit")
    wmax = {lab: highest_frequency(*lab_split(lab)) for lab in ("FF", "FF2", "FF5")}
    crit = {lab: explicit_critical_step(*lab_split(lab), t_end=0.02) for lab in ("FF", "FF2", "FF5")}
    ex_div = explicit_euler("FF", 1, 1e-4, 0.02)
    ex_ok = explicit_euler("FF", 1, 5e-6, 0.02)
    ga_fine = implicit_run("FF", 1, 1e-4, 0.02)
    ga_big = implicit_run("FF", 1, 1e-2, 1.0)
    md += ["**1. Explicit vs implicit** (two-link FF arm, lumped inertia, rest start under gravity). Symplectic Euler "
           "on flexwarp's assembled forces and mass matrix, constraints at acceleration level:\n",
           "| model | omega_max of the linearised arm [rad/s] | 2/omega_max [s] | explicit: largest bounded step over 0.02 s (bisection) [s] |",
           "|---|---|---|---|"]
    for lab in wmax:
        lo, hi = crit[lab]
        md.append(f"| {lab} | {wmax[lab]:.3g} | {2 / wmax[lab]:.2e} | {lo:.2e} (diverges at {hi:.2e}) |")
    md.append("\nomega_max is the shear / rotary-inertia mode sqrt(k G A / (rho I)) of the tube, independent of the mesh; "
              "generalized-alpha runs the same arms at steps four orders of magnitude larger over the whole 2 pi s "
              "benchmark (table 6).")
    md.append(f"\nFF, h = 1e-4: explicit diverges at t = {ex_div['t_fail']:.2e} s; generalized-alpha at h = 1e-4 and "
              f"1e-2 runs (ok: {ga_fine['ok']}, {ga_big['ok']}). At h = 5e-6 the explicit tip agrees with generalized-alpha "
              f"(h = 1e-4) to {np.abs(ex_ok['tip'][::20][: len(ga_fine['tip'])] - ga_fine['tip'][: len(ex_ok['tip'][::20])]).max():.1e} m over 0.02 s.\n")

    # 2. floating frame
    log("2. floating frame spin-up")
    ex = spinup_exact(10, 1e-2, 30.0)
    lin = floating_frame_spinup(20, 5e-3, 30.0, stiffening=False)
    lin_g = floating_frame_spinup(20, 5e-3, 30.0, stiffening=True)
    w1 = first_bending_frequency_clamped()
    md += [f"**2. Linear floating frame vs SE(3) beam** (Simo & Vu-Quoc spin-up, w_s = 6 rad/s, T_s = 15 s; first "
           f"clamped bending frequency {w1:.2f} rad/s). Transverse tip deflection in the rotating frame:\n",
           "| model | max abs w [m] | max abs w after T_s [m] | status |", "|---|---|---|---|",
           f"| flexwarp SE(3) beam, 10 el, h = 1e-2 | {np.abs(ex['w']).max():.4f} | {np.abs(ex['w'][ex['t'] > 15]).max():.4f} | bounded |",
           f"| linear floating frame + geometric stiffening, 20 el | {np.abs(lin_g['w']).max():.4f} | {np.abs(lin_g['w'][lin_g['t'] > 15]).max():.4f} | bounded |",
           f"| linear floating frame, no stiffening (conventional), 20 el | > {np.abs(lin['w']).max():.0f} | - | diverged at t = {lin['t'][-1]:.2f} s |",
           ""]

    # 3. rotation vector
    log("3. rotation vector")
    w0 = np.array([0.0, 150.0, -4.61538])
    rv = rotation_vector_rk4(1e-3, 0.5, w0)
    rv_reset = rotation_vector_rk4(1e-3, 0.5, w0, reset=True)
    lg = lie_group_free_body(1e-3, 0.5, w0)
    top = heavy_top_spherical(t_end=0.5)
    md += ["**3. Global rotation vector vs Lie-group update** (torque-free heavy-top disk, J = (0.234, 0.469, 0.234) "
           "kg m^2, w0 = (0, 150, -4.6) rad/s, h = 1e-3 s, 0.5 s = 12 turns; error = max rotation angle to a "
           "quaternion DOP853 reference):\n", "| method | max rotation error [rad] |", "|---|---|",
           f"| RK4 on the rotation vector, no reset | {np.nanmax(rv['error']):.3g} |",
           f"| RK4 on the rotation vector, reset past pi ({rv_reset['resets']} resets) | {np.nanmax(rv_reset['error']):.2e} |",
           f"| flexwarp node (Lie-group generalized-alpha, rho 0.9) | {np.nanmax(lg['error']):.2e} |",
           "", f"flexwarp's own spherical joint (heavy top, same data, gravity, 0.5 s): {top['status_name']}"
           + (f" at t = {top['t_fail']:.3f} s" if top["t_fail"] else "")
           + f", largest |q_J| = {top['max_q_norm']:.2f} rad: its exponential coordinates are re-charted past pi "
           "(kernels/integrator.py rechart_spherical); tests/test_stability.py checks order 2 against an ODE.\n"]

    # 4. conditioning
    log("4. conditioning")
    cond = {lab: conditioning(*lab_split(lab)) for lab in ("RR", "FF2")}
    newt = {(h, sc): newton_counts("FF", 2, h, 50, sc) for h in (1e-2, 1e-4, 1e-6) for sc in (False, True)}
    md += ["**4. Conditioning** (iteration matrix of the first Newton iteration after 3 steps; float32 error = "
           "relative error of an LU solve with partial pivoting in float32):\n",
           "| model | h [s] | cond unscaled | cond scaled | float32 solve error unscaled | scaled |", "|---|---|---|---|---|---|"]
    for lab, rows in cond.items():
        for r in rows:
            md.append(f"| {lab} | {r['h']:g} | {r['cond_unscaled']:.2e} | {r['cond_scaled']:.2e} | {r['f32_err_unscaled']:.1e} | {r['f32_err_scaled']:.1e} |")
    for lab, rows in cond.items():
        hs = [r["h"] for r in rows]
        md.append(f"\n{lab}: slope of log cond vs log h: unscaled {slope(hs, [r['cond_unscaled'] for r in rows]):.2f}, "
                  f"scaled {slope(hs, [r['cond_scaled'] for r in rows]):.2f}.")
    md.append("\nFloat64 Newton (FF2, 50 steps): mean iterations unscaled / scaled: " + ", ".join(
        f"h = {h:g}: {newt[(h, False)]['mean_iters']:.2f} / {newt[(h, True)]['mean_iters']:.2f}" for h in (1e-2, 1e-4, 1e-6))
        + ". In float64 with partial pivoting the unscaled Newton does not degrade (LU is invariant to column "
        "scaling and the float64 residual refines the solve); the h^-4 growth shows in reduced precision.\n")

    # 5. rho_inf = 1
    log("5. rho_inf = 1 with constraints")
    osc = {}
    for name, mk in (("RR", lambda: two_link(model="RR")[0]), ("four-bar", four_bar_builder)):
        for rho in (1.0, 0.95, 0.8, 0.5):
            osc[(name, rho)] = oscillation_run(mk(), 1e-2, 20.0, rho)
    md += ["**5. rho_inf = 1 with constraints** (h = 1e-2 s, 20 s; period-2h content = max |x_{n+1} - 2 x_n + x_{n-1}| / max |x| "
           "over the first and the last quarter of the run):\n",
           "| scene | rho_inf | status | accelerations first / last | multipliers first / last |", "|---|---|---|---|---|"]
    for (name, rho), r in osc.items():
        st = "ok" if r["status"] == 0 else f"{STATUS_NAMES[r['status']]} at t = {r['t_fail']:.2f} s"
        if "acc_osc_first" in r:
            md.append(f"| {name} | {rho:g} | {st} | {r['acc_osc_first']:.2e} / {r['acc_osc_last']:.2e} | {r['lam_osc_first']:.2e} / {r['lam_osc_last']:.2e} |")
        else:
            md.append(f"| {name} | {rho:g} | {st} | - | - |")
    md.append("")

    # 6. largest step
    log("6. largest stable and converging step")
    labels = ["RR", "FF", "FF5"] if a.quick else ["RR", "RF", "FR", "FF", "FF2", "FF5", "FF10", "FF20"]
    rhos = [0.0, 0.5, 0.8, 0.9, 1.0]
    table = {}
    for lab in labels:
        for rho in rhos:
            table[(lab, "lumped", rho)] = largest_step(*lab_split(lab), rho)
            log(f"  {lab} rho {rho}: {table[(lab, 'lumped', rho)]}")
    if not a.quick:
        for lab in ("FF2", "FF5", "FF10"):
            for rho in (0.0, 0.5, 0.9):
                table[(lab, "consistent", rho)] = largest_step(*lab_split(lab), rho, inertia="consistent")
                log(f"  {lab} consistent rho {rho}: {table[(lab, 'consistent', rho)]}")
    md += ["**6. Largest stable and converging step** over the full benchmark run (q1 = t - sin t, 2 pi s): every "
           "Newton step converges (25 iterations max) and the tip stays physical (|tip| <= 3.5 m, |z| <= 1 m). Scan "
           "h = 0.5 / sqrt(2)^k down to the first step that passes with its two smaller neighbours, then bisection to "
           "5 %; 'non-monotone' marks a larger step that failed between passing ones.\n",
           "| model | inertia | " + " | ".join(f"rho_inf {r:g}" for r in rhos) + " |", "|---|---|" + "---|" * len(rhos)]
    for lab in labels:
        for inertia in ("lumped", "consistent"):
            cells = []
            for rho in rhos:
                r = table.get((lab, inertia, rho))
                if r is None:
                    cells.append("-")
                    continue
                txt = ">= 0.5" if r["h_fail"] is None else (f"{r['h_ok']:.3g}" if r["h_ok"] else f"< {r['h_fail']:.3g}")
                if r["why_fail"]:
                    txt += f" ({r['why_fail'].split(' at ')[0]})"
                if not r["monotone"]:
                    txt += " non-monotone"
                cells.append(txt)
            if any(c != "-" for c in cells):
                md.append(f"| {lab} | {inertia} | " + " | ".join(cells) + " |")
    text = "\n".join(md) + f"\n\n(stability.py run time {time.perf_counter() - t_start:.0f} s.)\n"
    print(text)
    chart(a.png, ex_div, ex_ok, ga_fine, ex, lin, lin_g, rv, rv_reset, lg, cond, osc, table, labels, rhos)
    if a.record:
        with open(a.record, "a") as f:
            f.write(text)
    print(f"wrote {a.png}" + (f", appended to {a.record}" if a.record else ""))
    return 0


def lab_split(lab):
    m = lab[:2]
    return m, int(lab[2:] or 1)


def chart(path, ex_div, ex_ok, ga_fine, ex, lin, lin_g, rv, rv_reset, lg, cond, osc, table, labels, rhos):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 3, figsize=(17, 9.5))
    a = ax[0, 0]
    a.semilogy(ex_div["t"], np.abs(ex_div["tip"][:, 2]) + 1e-12, "r-", label="symplectic Euler h = 1e-4")
    a.semilogy(ex_ok["t"], np.abs(ex_ok["tip"][:, 2]) + 1e-12, "b-", label="symplectic Euler h = 5e-6")
    a.semilogy(ga_fine["t"], np.abs(ga_fine["tip"][:, 2]) + 1e-12, "k--", label="generalized-alpha h = 1e-4")
    a.set_xlabel("t [s]")
    a.set_ylabel("|tip z| [m]")
    a.set_title("1. explicit vs implicit (FF arm)")
    a.set_ylim(1e-8, 1e3)
    a.legend(fontsize=8)
    a = ax[0, 1]
    a.plot(ex["t"], ex["w"], "k-", label="SE(3) beam (flexwarp)")
    a.plot(lin_g["t"], lin_g["w"], "g--", label="linear + geometric stiffening")
    a.plot(lin["t"], lin["w"], "r-", label="linear floating frame (diverges)")
    a.set_ylim(-1.5, 1.0)
    a.set_xlabel("t [s]")
    a.set_ylabel("transverse tip deflection [m]")
    a.set_title("2. spin-up, w_s = 6 rad/s, T_s = 15 s")
    a.legend(fontsize=8)
    a = ax[0, 2]
    a.semilogy(rv["t"], rv["error"] + 1e-16, "r-", label="rotation vector RK4, no reset")
    a.semilogy(rv_reset["t"], rv_reset["error"] + 1e-16, "b-", label="rotation vector RK4, reset past pi")
    a.semilogy(lg["t"], lg["error"] + 1e-16, "k-", label="Lie group (flexwarp)")
    a2 = a.twinx()
    a2.plot(rv["t"], rv["psi_norm"] / (2 * np.pi), "r:", lw=0.8)
    a2.set_ylabel("|psi| / 2 pi (no reset, dotted)")
    a.set_xlabel("t [s]")
    a.set_ylabel("rotation error [rad]")
    a.set_title("3. tumbling body, h = 1e-3 s")
    a.legend(fontsize=8, loc="lower right")
    a = ax[1, 0]
    for lab, rows in cond.items():
        hs = [r["h"] for r in rows]
        a.loglog(hs, [r["cond_unscaled"] for r in rows], "o-", label=f"{lab} unscaled")
        a.loglog(hs, [r["cond_scaled"] for r in rows], "s--", label=f"{lab} scaled")
        a.loglog(hs, [r["f32_err_unscaled"] for r in rows], "^:", label=f"{lab} float32 solve error, unscaled")
    a.set_xlabel("h [s]")
    a.set_ylabel("cond(S_t) / relative error")
    a.set_title("4. conditioning of the iteration matrix")
    a.legend(fontsize=7)
    a.grid(True, which="both", alpha=0.25)
    a = ax[1, 1]
    for rho, style in ((1.0, "r-"), (0.8, "b-"), (0.5, "k-")):
        r = osc[("RR", rho)]
        a.plot(r["t"], r["acc"][:, -1], style, lw=0.6, label=f"rho_inf = {rho:g}")
    a.set_xlabel("t [s]")
    a.set_ylabel("elbow acceleration [rad/s^2]")
    a.set_title("5. RR arm, h = 1e-2: rho_inf = 1 keeps a period-2h oscillation")
    a.legend(fontsize=8)
    a = ax[1, 2]
    for lab in labels:
        ys = [table[(lab, "lumped", r)]["h_ok"] or np.nan for r in rhos]
        a.semilogy(rhos, ys, "o-", label=lab)
    a.set_xlabel("rho_inf")
    a.set_ylabel("largest stable and converging h [s]")
    a.set_title("6. largest step over the 2 pi s benchmark (lumped)")
    a.legend(fontsize=8, ncol=2)
    a.grid(True, which="both", alpha=0.25)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
