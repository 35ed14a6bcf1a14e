"""Spin-up of a flexible beam (Simo & Vu-Quoc 1986; formulation Sec. 6.4): the geometrically exact SE(3) beam and,
as an independent check, a linear floating-frame model with and without geometric stiffening."""
from __future__ import annotations

import math

import numpy as np

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.sections import Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions

SPINUP = dict(length=10.0, EA=2.8e7, GA=1e7, EI=1.4e4, rhoA=1.2, rhoI=6e-4)


def spinup_angle(t, w_s, t_s):
    t = np.asarray(t, dtype=float)
    c = t_s / (2 * math.pi)
    return np.where(t <= t_s, w_s / t_s * (t**2 / 2 + c * c * (np.cos(2 * np.pi * t / t_s) - 1)), w_s * (t - t_s / 2))


def spinup_exact(elements=10, h=1e-2, t_end=30.0, w_s=6.0, t_s=15.0, rho_inf=0.5, inertia="lumped", device="cpu"):
    """Geometrically exact beam pinned at the root, rotation about the vertical axis prescribed by the spin-up law.
    Returns t, tip axial (u) and transverse (w) displacement in the rotating frame [m]."""
    p = SPINUP
    b = SceneBuilder(gravity=(0, 0, 0), inertia=inertia)
    sec = Section.user(np.diag([p["EA"], p["GA"], p["GA"], p["EI"], p["EI"], p["EI"]]),
                       np.diag([p["rhoA"]] * 3 + [2 * p["rhoI"], p["rhoI"], p["rhoI"]]))
    beam = b.add_beam((0, 0, 0), (p["length"], 0, 0), elements, sec, None)
    b.add_joint("revolute", None, beam.first, position=(0, 0, 0), axis=(0, 0, 1), drive=Drive.spinup(w_s, t_s))
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    n = int(round(t_end / h))
    t = np.arange(n + 1) * h
    th = spinup_angle(t, w_s, t_s)
    tip = np.zeros((n + 1, 3))
    tip[0] = state.pose.numpy()[0, beam.last, :3, 3]
    status = 0
    for k in range(1, n + 1):
        sim.step(state)
        tip[k] = state.pose.numpy()[0, beam.last, :3, 3]
        status = int(state.status.numpy()[0])
        if status:
            t, tip, th = t[: k + 1], tip[: k + 1], th[: k + 1]
            break
    c, s = np.cos(th), np.sin(th)
    u = c * tip[:, 0] + s * tip[:, 1] - p["length"]
    w = -s * tip[:, 0] + c * tip[:, 1]
    return dict(t=t, u=u, w=w, status=status)


def spinup_summary(res, t_s=15.0):
    t, w, u = res["t"], res["w"], res["u"]
    k = int(np.argmax(np.abs(w)))
    after = t > t_s
    after_max = float(np.abs(w[after]).max()) if after.any() else float("nan")
    return dict(peak_w=float(w[k]), t_peak=float(t[k]), max_abs_w_after=after_max,
                u_end=float(u[-1]), t_end=float(t[-1]), status=res["status"])


def spinup_cases(w_s=6.0, device="cpu"):
    """The exact beam (10 elements, h = 1e-2) with its own convergence (20 elements, h = 5e-3) and the linear
    floating-frame model with geometric stiffening (floating_frame_spinup below) as an independent check."""
    base = spinup_summary(spinup_exact(10, 1e-2, 30.0, w_s=w_s, device=device))
    fine = spinup_summary(spinup_exact(20, 5e-3, 30.0, w_s=w_s, device=device))
    lin = floating_frame_spinup(20, 5e-3, 30.0, w_s=w_s, stiffening=True)
    lin_s = spinup_summary(lin)
    conv = floating_frame_spinup(20, 5e-3, 30.0, w_s=w_s, stiffening=False)
    return dict(exact10=base, exact20=fine, linear_stiffened=lin_s, linear_conventional=dict(
        diverged=bool(conv["diverged"]), t_diverged=conv["t"][-1] if conv["diverged"] else None,
        max_abs_w=float(np.abs(conv["w"]).max())))


def floating_frame_spinup(elements=10, h=1e-2, t_end=30.0, w_s=6.0, t_s=15.0, stiffening=False, bound=100.0):
    """Planar small-deflection FE model of the spin-up beam in the rotating frame (axial u: linear elements,
    transverse w: Hermite cubics, Euler-Bernoulli), clamped at the root in the rotating frame, with every rigid-body
    inertia coupling (centrifugal Omega^2 M, Coriolis 2 Omega, Euler alpha) but linear strains - the conventional
    floating-frame model. stiffening=True adds the geometric stiffness of the centrifugal axial force
    N(x) = rhoA Omega^2 (L^2 - x^2) / 2. Newmark average acceleration (trapezoidal, unconditionally stable for the
    linear system). Returns t, tip u, w [m] and whether |w| exceeded `bound`."""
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
            arg = 2 * np.pi * t / t_s
            return w_s / t_s * (t - t_s / (2 * np.pi) * np.sin(arg)), w_s / t_s * (1 - np.cos(arg))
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
    p = SPINUP
    return 1.875104069**2 * math.sqrt(p["EI"] / (p["rhoA"] * p["length"] ** 4))
