"""Validation cases against published results; writes docs/validation.md (our numbers beside the published ones).

Each case is a function returning a dict of measured numbers; tests/test_validation.py calls the same functions with
the same settings and asserts on them, so the document shows exactly what the tests measure.

  python bench/validation_report.py            # runs every case (~1 min on a 2-core CPU), writes docs/validation.md
  python bench/validation_report.py --out -    # print instead
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

import numpy as np

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:  # use the checkout this script lives in, whatever is installed
    sys.path.insert(0, _ROOT)

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp import se3np
from flexwarp.builder import Drive, SceneBuilder
from flexwarp.references import bend45_poses, rr_reference
from flexwarp.scenes import TwoLinkSpec, tip_positions, two_link
from flexwarp.sections import Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


# ---------------------------------------------------------------------------------------------
# 1. Roll-up of a cantilever into a full circle (Simo & Vu-Quoc 1986; exact solution), formulation Sec. 6.1
# ---------------------------------------------------------------------------------------------


def cantilever(poses_or_length, elements, stiffness, mass=None):
    b = SceneBuilder(gravity=(0, 0, 0))
    sec = Section.user(stiffness, np.eye(6) if mass is None else mass)
    if isinstance(poses_or_length, (int, float)):
        beam = b.add_beam((0, 0, 0), (poses_or_length, 0, 0), elements, sec, None)
    else:
        beam = b.add_beam_from_poses(poses_or_length, sec, None)
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    return b, beam


def rollup(elements=(3, 4, 10, 20), length=10.0, ei=100.0, load_steps=16):
    """End moment M = 2 pi EI / L: exact solution is a closed circle of radius L / (2 pi)."""
    out = {}
    for n in elements:
        k = np.diag([1e4, 1e4, 1e4, 100.0, ei, ei])
        b, beam = cantilever(length, n, k)
        b.add_load(beam.last, moment=(0, 0, 2 * math.pi * ei / length))
        model, state = b.finalize()
        its = solve_static(model, state, load_steps=load_steps, max_rotation=0.3)
        pose = state.pose.numpy()[0]
        tip = pose[beam.last]
        rad = length / (2 * math.pi)
        dist = np.linalg.norm(pose[:, :3, 3] - np.array([0, rad, 0]), axis=1)
        out[n] = dict(tip_position_error=float(np.linalg.norm(tip[:3, 3])),
                      tip_rotation_error=float(np.linalg.norm(se3np.so3_log(tip[:3, :3]))),
                      radius_error=float(np.abs(dist - rad).max()), newton_iterations=int(sum(its)))
    return out


# ---------------------------------------------------------------------------------------------
# 2. 45-degree bend (Bathe & Bolourchi 1979; Simo & Vu-Quoc 1986), formulation Sec. 6.2
# ---------------------------------------------------------------------------------------------

BEND45_PUBLISHED = {
    "Simo & Vu-Quoc (1986), 8 elements": {300: (58.84, 22.33, 40.08), 450: (52.32, 18.62, 48.39), 600: (47.23, 15.79, 53.37)},
    "Bathe & Bolourchi (1979)": {600: (47.2, 15.9, 53.4)},
    "EXUDYN ObjectBeamGeometricallyExact, 8 el, J = 0.141": {300: (58.60, 22.14, 40.36), 450: (52.05, 18.40, 48.57), 600: (46.98, 15.59, 53.46)},
    "EXUDYN, 32 el, J = 0.141": {600: (46.90, 15.56, 53.60)},
}
BEND45_LOADS = (300, 450, 600)


def bend45(elements=8, torsion="st-venant", loads=BEND45_LOADS, load_steps=10):
    """Tip positions (x, y, z) under a tip force P along +z. torsion: 'st-venant' (J = 0.141, EXUDYN) or
    'polar' (GJ = G (I2 + I3) = 8.333e5, what Simo & Vu-Quoc evidently used)."""
    e, g = 1e7, 0.5e7
    gj = g * 0.141 if torsion == "st-venant" else g / 6
    k = np.diag([e, g * 5 / 6, g * 5 / 6, gj, e / 12, e / 12])
    out = {}
    for p in loads:
        b, beam = cantilever(bend45_poses(elements), elements, k)
        b.add_load(beam.last, force=(0, 0, p))
        model, state = b.finalize()
        solve_static(model, state, load_steps=load_steps, max_rotation=0.3)
        out[p] = tuple(float(x) for x in state.pose.numpy()[0, beam.last, :3, 3])
    return out


# ---------------------------------------------------------------------------------------------
# 3. Spin-up of a flexible beam (Simo & Vu-Quoc 1986), formulation Sec. 6.4
# ---------------------------------------------------------------------------------------------

SPINUP = dict(length=10.0, EA=2.8e7, GA=1e7, EI=1.4e4, rhoA=1.2, rhoI=6e-4)


def spinup_angle(t, w_s, t_s):
    t = np.asarray(t, dtype=float)
    c = t_s / (2 * math.pi)
    return np.where(t <= t_s, w_s / t_s * (t**2 / 2 + c * c * (np.cos(2 * np.pi * t / t_s) - 1)), w_s * (t - t_s / 2))


def spinup_exact(elements=10, h=1e-2, t_end=30.0, w_s=6.0, t_s=15.0, rho_inf=0.5, inertia="lumped"):
    """Geometrically exact beam pinned at the root, rotation about the vertical axis prescribed by the spin-up law.
    Returns t, tip axial (u) and transverse (w) displacement in the rotating frame [m]."""
    p = SPINUP
    b = SceneBuilder(gravity=(0, 0, 0), inertia=inertia)
    sec = Section.user(np.diag([p["EA"], p["GA"], p["GA"], p["EI"], p["EI"], p["EI"]]),
                       np.diag([p["rhoA"]] * 3 + [2 * p["rhoI"], p["rhoI"], p["rhoI"]]))
    beam = b.add_beam((0, 0, 0), (p["length"], 0, 0), elements, sec, None)
    b.add_joint("revolute", None, beam.first, position=(0, 0, 0), axis=(0, 0, 1), drive=Drive.spinup(w_s, t_s))
    model, state = b.finalize()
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
    return dict(peak_w=float(w[k]), t_peak=float(t[k]), max_abs_w_after=float(np.abs(w[after]).max()) if after.any() else float("nan"),
                u_end=float(u[-1]), t_end=float(t[-1]), status=res["status"])


def spinup_cases(w_s=6.0):
    """The exact beam (10 elements, h = 1e-2) with its own convergence (20 elements, h = 5e-3) and the linear
    floating-frame model with geometric stiffening (bench/stability.py) as an independent check."""
    from stability import floating_frame_spinup  # noqa: E402 (bench/ is on sys.path when run from here or tests)

    base = spinup_summary(spinup_exact(10, 1e-2, 30.0, w_s=w_s))
    fine = spinup_summary(spinup_exact(20, 5e-3, 30.0, w_s=w_s))
    lin = floating_frame_spinup(20, 5e-3, 30.0, w_s=w_s, stiffening=True)
    lin_s = spinup_summary(lin)
    conv = floating_frame_spinup(20, 5e-3, 30.0, w_s=w_s, stiffening=False)
    return dict(exact10=base, exact20=fine, linear_stiffened=lin_s, linear_conventional=dict(
        diverged=bool(conv["diverged"]), t_diverged=conv["t"][-1] if conv["diverged"] else None,
        max_abs_w=float(np.abs(conv["w"]).max())))


# ---------------------------------------------------------------------------------------------
# 4. Right-angle cantilever (Simo & Vu-Quoc 1988; Bruls, Cardona, Arnold 2012 Example 7.2), formulation Sec. 6.3
# ---------------------------------------------------------------------------------------------


def right_angle_load(t):
    return 50 * t if t < 1 else (100 - 50 * t if t < 2 else 0.0)


def mechanical_energy(model, state, builder):
    """Kinetic (lumped node masses) + strain energy (L/2 eps^T K eps per element) of instance 0 [J]."""
    pose, v = state.pose.numpy()[0], state.v.numpy()[0]
    nm = model.node_mass.numpy()[0]
    ke = sum(0.5 * v[6 * i : 6 * i + 6] @ nm[i] @ v[6 * i : 6 * i + 6] for i in range(model.n_node))
    se = 0.0
    for e in builder.elements:
        a, b = e.nodes
        eps = (se3np.log(se3np.inv(pose[a]) @ pose[b]) - e.d0) / e.length
        se += 0.5 * e.length * eps @ e.stiffness @ eps
    return float(ke), float(se)


def right_angle(h=0.1, rho_inf=0.9, t_end=30.0, elements=5):
    """L-frame A(0,0,0)-B(10,0,0)-C(10,10,0), clamped at A, arms rigidly connected at B, out-of-plane triangular
    load at B (peak 50 N at t = 1 s, off after 2 s), then free vibration. Lumped inertia (node masses)."""
    b = SceneBuilder(gravity=(0, 0, 0))
    sec = Section.user(np.diag([1e6, 1e6, 1e6, 1e3, 1e3, 1e3]), np.diag([1.0, 1.0, 1.0, 20.0, 10.0, 10.0]))
    a1 = b.add_beam((0, 0, 0), (10, 0, 0), elements, sec, None)
    a2 = b.add_beam((10, 0, 0), (10, 10, 0), elements, sec, None)
    b.add_joint("rigid", None, a1.first, position=(0, 0, 0))
    b.add_joint("rigid", a1.last, a2.first, position=(10, 0, 0))
    b.add_load(a1.last, force=(0, 0, 1.0))
    model, state = b.finalize()
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    state.load_factor.assign(np.array([0.0]))
    sim.initialize(state)
    n = int(round(t_end / h))
    t = np.arange(1, n + 1) * h
    energy, tip, elbow = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
    status = 0
    for k in range(n):
        state.load_factor.assign(np.array([right_angle_load(t[k])]))
        sim.step(state)
        status = int(state.status.numpy()[0])
        if status:
            break
        energy[k] = sum(mechanical_energy(model, state, b))
        p = state.pose.numpy()[0]
        tip[k], elbow[k] = p[a2.last, :3, 3], p[a1.last, :3, 3]
    k2 = int(round(2.0 / h)) - 1  # index of t = 2 s (load just removed)
    free = energy[k2:]
    return dict(status=status, max_tip_z=float(np.abs(tip[:, 2]).max()), max_elbow_z=float(np.abs(elbow[:, 2]).max()),
                max_tip_displacement=float(np.linalg.norm(tip - np.array([10.0, 10.0, 0.0]), axis=1).max()),
                energy_t2=float(energy[k2]), energy_end=float(energy[-1]), energy_ratio=float(energy[-1] / energy[k2]),
                energy_spread=float((free.max() - free.min()) / energy[k2]), t=t, energy=energy, tip=tip, elbow=elbow)


# ---------------------------------------------------------------------------------------------
# 5. Rigid two-link arm against its minimal-coordinate ODE, formulation Sec. 6.6
# ---------------------------------------------------------------------------------------------


RR_FORMULATION = {math.pi / 2: -1.28919125, math.pi: -1.16347077, 3 * math.pi / 2: 3.69102828, 2 * math.pi: 8.21634613}


def rigid_arm(steps=(0.02, 0.01, 0.005, 0.0025), t_check=1.0, rho_inf=0.5, long_h=math.pi / 2000):
    """Elbow angle error at t_check for each h (and the observed order), and at the four quarter periods for
    h = long_h against the ODE."""
    ref = rr_reference(np.array([t_check]))[0]
    errs = {}
    for h in steps:
        b, _ = two_link(model="RR")
        model, state = b.finalize()
        sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf, atol=1e-12, rtol=1e-10))
        sim.initialize(state)
        for _ in range(int(round(t_check / h))):
            sim.step(state)
        errs[h] = abs(float(state.q.numpy()[0, 0]) - ref)
    hs = list(steps)
    orders = [math.log(errs[a] / errs[b]) / math.log(a / b) for a, b in zip(hs[:-1], hs[1:])]
    times = sorted(RR_FORMULATION)
    ode = rr_reference(np.array(times))
    b, hd = two_link(model="RR")
    model, state = b.finalize()
    sim = GeneralizedAlpha(model, SolverOptions(dt=long_h, rho_inf=rho_inf, atol=1e-12, rtol=1e-10))
    sim.initialize(state)
    ours, k = {}, 0
    for t in times:
        while k < int(round(t / long_h)):
            sim.step(state)
            k += 1
        ours[t] = float(state.q.numpy()[0, 0])
    spec = TwoLinkSpec()
    th = 2 * math.pi + ode[-1]  # q1(2 pi) = 2 pi; absolute angle of link 2
    tip_ode = (spec.length1 + spec.length2 * math.cos(th), spec.length2 * math.sin(th))
    return dict(ref_t_check=float(ref), errors=errs, orders=orders, ode=dict(zip(times, map(float, ode))), ours=ours,
                long_h=long_h, tip_2pi=tuple(float(x) for x in tip_positions(state, hd)[0]), tip_2pi_ode=tip_ode)


# ---------------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------------


def _xyz(p):
    return "(" + ", ".join(f"{x:.2f}" for x in p) + ")"


def report(echo=print) -> str:
    import warp as wp

    from flexwarp.provenance import git_commit

    t0 = time.perf_counter()
    lines = ["# Validation against published cases", "",
             f"Generated by `python bench/validation_report.py` (commit {git_commit()}, warp {wp.__version__}, "
             f"{platform.machine()} CPU, {time.strftime('%Y-%m-%d')}). `tests/test_validation.py` runs the same functions "
             "with the same settings (or a subset of them) and asserts on the numbers below. Formulation references: "
             "`../shared/design/formulation.md` Sec. 6. Stability experiments (where other methods fail) are in "
             "`bench/stability.py` and `tests/test_stability.py`; work-precision in `bench/work_precision.py`.", "",
             "SUMMARY_PLACEHOLDER", ""]
    summary = ["| case | published / reference | flexwarp | verdict |", "|---|---|---|---|"]

    echo("roll-up ...")
    ru = rollup()
    lines += ["## 1. Cantilever rolled into a circle (Simo & Vu-Quoc 1986; exact)", "",
              "Straight cantilever L = 10, EI = 100 (EA = GA = 1e4), end moment M = 2 pi EI / L, 16 load steps with a "
              "0.3 rad increment cap. Published/exact: a closed circle of radius L / (2 pi) - tip back at the root, "
              "tip rotation 2 pi (identity), every node on the circle.", "",
              "| elements | tip position error [m] | tip rotation error [rad] | max node radius error [m] | Newton iterations (all load steps) |",
              "|---|---|---|---|---|"]
    for n, r in ru.items():
        lines.append(f"| {n} | {r['tip_position_error']:.1e} | {r['tip_rotation_error']:.1e} | {r['radius_error']:.1e} | {r['newton_iterations']} |")
    worst = max(max(r["tip_position_error"], r["radius_error"]) for r in ru.values())
    summary.append(f"| 1. roll-up into a circle | exact circle | max position error {worst:.1e} m (N = "
                   f"{', '.join(map(str, ru))}) | exact to round-off |")
    lines += ["", "Exact to round-off for every N >= 3 (the helicoidal SE(3) interpolation represents constant curvature "
              "exactly; N = 2 cannot, as each element would have to turn by pi).", ""]

    echo("45-degree bend ...")
    ours = {n: bend45(n) for n in (8, 16, 32)}
    polar8 = bend45(8, torsion="polar")
    lines += ["## 2. 45-degree bend (Bathe & Bolourchi 1979)", "",
              "Arc of radius 100, 45 degrees, in the xy plane, clamped at the origin (tangent +x), tip dead load P along +z; "
              "unit square section, E = 1e7, nu = 0, k = 5/6; 10 load steps. Tip position (x, y, z):", "",
              "| source | P = 300 | P = 450 | P = 600 |", "|---|---|---|---|"]
    for src, vals in BEND45_PUBLISHED.items():
        lines.append(f"| {src} | " + " | ".join(_xyz(vals[p]) if p in vals else "-" for p in BEND45_LOADS) + " |")
    for n, vals in ours.items():
        lines.append(f"| **flexwarp, {n} el, J = 0.141** | " + " | ".join(_xyz(vals[p]) for p in BEND45_LOADS) + " |")
    lines.append("| **flexwarp, 8 el, GJ = G (I2 + I3)** | " + " | ".join(_xyz(polar8[p]) for p in BEND45_LOADS) + " |")
    ex = BEND45_PUBLISHED["EXUDYN ObjectBeamGeometricallyExact, 8 el, J = 0.141"]
    dex = max(np.abs(np.array(ours[8][p]) - ex[p]).max() for p in BEND45_LOADS)
    svq = BEND45_PUBLISHED["Simo & Vu-Quoc (1986), 8 elements"]
    dsvq = max(np.abs(np.array(polar8[p]) - svq[p]).max() for p in BEND45_LOADS)
    dbb = np.abs(np.array(ours[32][600]) - BEND45_PUBLISHED["Bathe & Bolourchi (1979)"][600]).max()
    summary.append(f"| 2. 45-degree bend | Simo & Vu-Quoc 8 el (47.23, 15.79, 53.37) at P = 600; EXUDYN; Bathe & "
                   f"Bolourchi | {_xyz(polar8[600])} (8 el, polar GJ); {_xyz(ours[32][600])} (32 el) | within "
                   f"{max(dsvq, dex):.2f} of the same-element-count published values |")
    lines += ["", f"8 elements, J = 0.141 vs EXUDYN (same element family): max |difference| {dex:.3f}. "
              f"8 elements with the polar torsion constant vs Simo & Vu-Quoc's 8-element values: {dsvq:.3f} "
              f"(they evidently used GJ = G (I2 + I3)). 32 elements vs Bathe & Bolourchi at P = 600: {dbb:.2f} "
              "(published values differ by ~1 % between authors).", ""]

    echo("spin-up ...")
    sp = spinup_cases()
    e10, e20, ls = sp["exact10"], sp["exact20"], sp["linear_stiffened"]
    cv = sp["linear_conventional"]
    lines += ["## 3. Spin-up of a flexible beam (Simo & Vu-Quoc 1986)", "",
              "L = 10, EA = 2.8e7, GA = 1e7, GJ = EI = 1.4e4, rhoA = 1.2, rhoI = 6e-4; pinned at the root with the "
              "rotation about the vertical axis prescribed, theta = (w_s/T_s)[t^2/2 + (T_s/2 pi)^2 (cos(2 pi t/T_s) - 1)] "
              "for t <= T_s, w_s (t - T_s/2) after; T_s = 15 s, w_s = 6 rad/s (AeroBeams' data; the first bending "
              "frequency of the clamped beam is 3.80 rad/s, so the final spin rate is above it). Tip displacement in the "
              "rotating frame, rho_inf = 0.5, lumped inertia, no gravity.", "",
              "Published (Simo & Vu-Quoc 1986, plots only): the geometrically exact beam's transverse tip deflection is "
              "bounded (it lags during the spin-up) and returns to small oscillations about zero once the rate is "
              "constant; the conventional linear floating-frame model diverges at this spin rate (loss of centrifugal "
              "stiffening, also reported by Kane, Ryan & Banerjee 1987 [not re-read here]).", "",
              "| model | peak transverse tip deflection [m] (at t [s]) | max abs after T_s [m] | axial tip displacement at 30 s [m] |",
              "|---|---|---|---|"]
    for name, r in (("flexwarp SE(3) beam, 10 el, h = 1e-2", e10), ("flexwarp SE(3) beam, 20 el, h = 5e-3", e20),
                    ("linear floating frame + geometric stiffening, 20 el, h = 5e-3 (bench/stability.py)", ls)):
        lines.append(f"| {name} | {r['peak_w']:.4f} ({r['t_peak']:.2f}) | {r['max_abs_w_after']:.4f} | {r['u_end']:.2e} |")
    lines.append(f"| conventional linear floating frame (no stiffening), 20 el | diverges: |w| > {cv['max_abs_w']:.0f} m at "
                 f"t = {cv['t_diverged']:.2f} s | - | - |")
    summary.append(f"| 3. spin-up (w_s = 6 rad/s) | bounded, back to small oscillations; linear model diverges | peak "
                   f"{e10['peak_w']:.3f} m, {e10['max_abs_w_after'] * 1e3:.1f} mm after T_s; linear model diverges at "
                   f"{cv['t_diverged']:.1f} s | qualitative match; stiffened linear model agrees to "
                   f"{abs(e20['peak_w'] - ls['peak_w']):.0e} m |")
    lines += ["", f"The exact beam's peak deflection changes by {abs(e10['peak_w'] - e20['peak_w']):.4f} m from 10 to 20 "
              f"elements and agrees with the stiffened linear model to {abs(e20['peak_w'] - ls['peak_w']):.1e} m; after "
              f"the spin-up the residual oscillation is {e10['max_abs_w_after'] / abs(e10['peak_w']) * 100:.1f} % of the "
              "peak.", ""]

    echo("right-angle cantilever ...")
    ra = {(h, rho): right_angle(h, rho) for h in (0.1, 0.05) for rho in (1.0, 0.9, 0.5, 0.0)}
    lines += ["## 4. Right-angle cantilever (Simo & Vu-Quoc 1988; Bruls, Cardona & Arnold 2012, Ex. 7.2)", "",
              "L-frame of two arms of 10 (5 elements each), clamped at A, rigidly joined at the elbow B; EA = GA = 1e6, "
              "GJ = EI = 1e3, rhoA = 1, rotational inertia diag(20, 10, 10) per length; out-of-plane load at B: 50 t "
              "(t < 1), 100 - 50 t (1 <= t < 2), 0 afterwards; free vibration to 30 s, lumped inertia.", "",
              "Published: response plots only (large out-of-plane and torsional motion, free vibration after t = 2 s); no "
              "tabulated values were found, so this case is a qualitative/regression check: the motion stays bounded, "
              "and the mechanical energy after the load is removed is conserved for rho_inf near 1 and decays for "
              "rho_inf < 1 (numerical dissipation).", "",
              "| h [s] | rho_inf | max abs tip z [m] | max abs elbow z [m] | energy at t = 2 s [J] | E(30 s) / E(2 s) | (max - min) E / E(2) over [2, 30] s |",
              "|---|---|---|---|---|---|---|"]
    for (h, rho), r in ra.items():
        lines.append(f"| {h:g} | {rho:g} | {r['max_tip_z']:.3f} | {r['max_elbow_z']:.3f} | {r['energy_t2']:.3f} | "
                     f"{r['energy_ratio']:.5f} | {r['energy_spread']:.1e} |")
    r1, r0 = ra[(0.1, 1.0)], ra[(0.1, 0.0)]
    summary.append(f"| 4. right-angle cantilever | large bounded 3D motion (plots only) | max tip z {r1['max_tip_z']:.2f} m; "
                   f"E(30)/E(2) = {r1['energy_ratio']:.4f} (rho 1), {r0['energy_ratio']:.3f} (rho 0) | qualitative / "
                   "regression |")
    lines += ["", "Lumped kinetic energy 1/2 v^T M v plus strain energy L/2 eps^T K eps per element.", ""]

    echo("rigid two-link arm ...")
    rr = rigid_arm()
    lines += ["## 5. Rigid two-link arm against its minimal-coordinate ODE", "",
              "RR arm of the seed benchmark (formulation Sec. 7), joint 1 driven with q1 = t - sin t, passive elbow, "
              "rest start; reference: planar minimal-coordinate ODE (DOP853, rtol 1e-12). rho_inf = 0.5, Newton "
              "atol 1e-12, rtol 1e-10. Elbow angle error at t = 1 s:", "",
              "| h [s] | abs error [rad] | observed order |", "|---|---|---|"]
    hs = list(rr["errors"])
    for i, h in enumerate(hs):
        lines.append(f"| {h:g} | {rr['errors'][h]:.3e} | {rr['orders'][i - 1]:.3f} |" if i else f"| {h:g} | {rr['errors'][h]:.3e} | - |")
    lines += ["", f"Elbow angle at the quarter periods (h = pi/2000 = {rr['long_h']:.6g} s) beside the formulation's DOP853 values "
              "(Sec. 6.6, own computation, not published):", "",
              "| t [s] | formulation Sec. 6.6 [rad] | ODE here [rad] | flexwarp [rad] | flexwarp - ODE [rad] |", "|---|---|---|---|---|"]
    for t in sorted(rr["ode"]):
        lines.append(f"| {t:.4f} | {RR_FORMULATION[t]:.8f} | {rr['ode'][t]:.8f} | {rr['ours'][t]:.8f} | "
                     f"{rr['ours'][t] - rr['ode'][t]:.1e} |")
    lines += ["", f"Tip at t = 2 pi: ({rr['tip_2pi'][0]:.5f}, {rr['tip_2pi'][1]:.5f}, {rr['tip_2pi'][2]:.1e}) m; "
              f"from the ODE ({rr['tip_2pi_ode'][0]:.5f}, {rr['tip_2pi_ode'][1]:.5f}) m (formulation Sec. 6.6: "
              "~ (0.9692, 1.4030)). The elbow whirls; over long horizons the error grows like the "
              "sensitivity of this chaotic-looking motion, so convergence is checked at t = 1 s.", ""]
    summary.append(f"| 5. rigid two-link arm | minimal-coordinate ODE | order {np.mean(rr['orders']):.2f}; "
                   f"{max(abs(rr['ours'][t] - rr['ode'][t]) for t in rr['ode']):.1e} rad over 2 pi s at h = pi/2000 | "
                   "second order, as designed |")
    lines[lines.index("SUMMARY_PLACEHOLDER")] = "\n".join(summary)
    lines += [f"Total run time of this report: {time.perf_counter() - t0:.0f} s.", ""]
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "validation.md"), help="output markdown ('-' = stdout)")
    a = p.parse_args(argv)
    text = report(echo=lambda s: print(s, file=sys.stderr, flush=True))
    if a.out == "-":
        print(text)
    else:
        os.makedirs(os.path.dirname(a.out), exist_ok=True)
        with open(a.out, "w") as f:
            f.write(text)
        print(f"wrote {a.out}", file=sys.stderr)
    return 0


sys.path.insert(0, HERE)  # so that `from stability import ...` works when imported from tests

if __name__ == "__main__":
    sys.exit(main())
