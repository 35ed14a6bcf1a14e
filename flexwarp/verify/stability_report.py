"""Runs the six stability experiments (stability_cases.py) and tabulates them as markdown; `compute` runs them,
`render` writes the tables, stability_chart.py draws the figure."""
from __future__ import annotations

import time

import numpy as np

from flexwarp.kernels.codes import status_text
from flexwarp.scenes import two_link
from flexwarp.verify import stability_cases as st

EXPLICIT_LABELS = ("FF", "FF2", "FF5")
STEP_LABELS_QUICK = ["RR", "FF", "FF5"]
STEP_LABELS = ["RR", "RF", "FR", "FF", "FF2", "FF5", "FF10", "FF20"]
STEP_RHOS = [0.0, 0.5, 0.8, 0.9, 1.0]
W0_TOP = np.array([0.0, 150.0, -4.61538])


def settings(quick: bool) -> str:
    labels = STEP_LABELS_QUICK if quick else STEP_LABELS
    return f"one instance per run (batch 1); step table for {', '.join(labels)}, rho_inf {STEP_RHOS}"


def compute(quick: bool = False, device: str = "cpu", log=None) -> dict:
    """Runs every experiment; returns their results by section name."""
    log = log or (lambda s: None)
    t0 = time.perf_counter()
    res = {}
    log("1. explicit vs implicit")
    res["explicit"] = _explicit(device)
    log("2. floating frame spin-up")
    res["spinup"] = dict(ex=st.spinup_exact(10, 1e-2, 30.0, device=device),
                         lin=st.floating_frame_spinup(20, 5e-3, 30.0, stiffening=False),
                         lin_g=st.floating_frame_spinup(20, 5e-3, 30.0, stiffening=True),
                         w1=st.first_bending_frequency_clamped())
    log("3. rotation vector")
    res["rotation"] = dict(rv=st.rotation_vector_rk4(1e-3, 0.5, W0_TOP),
                           rv_reset=st.rotation_vector_rk4(1e-3, 0.5, W0_TOP, reset=True),
                           lg=st.lie_group_free_body(1e-3, 0.5, W0_TOP, device=device),
                           top=st.heavy_top_spherical(t_end=0.5, device=device))
    log("4. conditioning")
    res["cond"] = {lab: st.conditioning(*st.lab_split(lab), device=device) for lab in ("RR", "FF2")}
    res["newton"] = {(h, sc): st.newton_counts("FF", 2, h, 50, sc, device=device)
                     for h in (1e-2, 1e-4, 1e-6) for sc in (False, True)}
    log("5. rho_inf = 1 with constraints")
    res["osc"] = _oscillations(device)
    log("6. largest stable and converging step")
    res["labels"] = STEP_LABELS_QUICK if quick else STEP_LABELS
    res["rhos"] = STEP_RHOS
    res["table"] = _step_table(res["labels"], quick, device, log)
    res["run_time"] = time.perf_counter() - t0
    return res


def _explicit(device):
    return dict(wmax={lab: st.highest_frequency(*st.lab_split(lab), device=device) for lab in EXPLICIT_LABELS},
                crit={lab: st.explicit_critical_step(*st.lab_split(lab), t_end=0.02, device=device)
                      for lab in EXPLICIT_LABELS},
                ex_div=st.explicit_euler("FF", 1, 1e-4, 0.02, device=device),
                ex_ok=st.explicit_euler("FF", 1, 5e-6, 0.02, device=device),
                ga_fine=st.implicit_run("FF", 1, 1e-4, 0.02, device=device),
                ga_big=st.implicit_run("FF", 1, 1e-2, 1.0, device=device))


def _oscillations(device):
    osc = {}
    for name, mk in (("RR", lambda: two_link(model="RR")[0]), ("four-bar", st.four_bar_builder)):
        for rho in (1.0, 0.95, 0.8, 0.5):
            osc[(name, rho)] = st.oscillation_run(mk(), 1e-2, 20.0, rho, device=device)
    return osc


def _step_table(labels, quick, device, log):
    table = {}
    for lab in labels:
        for rho in STEP_RHOS:
            table[(lab, "lumped", rho)] = st.largest_step(*st.lab_split(lab), rho, device=device)
            log(f"  {lab} rho {rho}: {table[(lab, 'lumped', rho)]}")
    if not quick:
        for lab in ("FF2", "FF5", "FF10"):
            for rho in (0.0, 0.5, 0.9):
                table[(lab, "consistent", rho)] = st.largest_step(*st.lab_split(lab), rho, inertia="consistent",
                                                                  device=device)
                log(f"  {lab} consistent rho {rho}: {table[(lab, 'consistent', rho)]}")
    return table


def render(res: dict, head: str) -> str:
    """Markdown of every table, under the provenance line `head`."""
    md = [head + "\n"]
    md += _render_explicit(res["explicit"])
    md += _render_spinup(res["spinup"])
    md += _render_rotation(res["rotation"])
    md += _render_conditioning(res["cond"], res["newton"])
    md += _render_oscillations(res["osc"])
    md += _render_steps(res["table"], res["labels"], res["rhos"])
    return "\n".join(md) + f"\n\n(stability run time {res['run_time']:.0f} s.)\n"


def _render_explicit(r):
    wmax, crit, ex_div, ex_ok, ga_fine, ga_big = (r[k] for k in ("wmax", "crit", "ex_div", "ex_ok", "ga_fine",
                                                                 "ga_big"))
    md = ["**1. Explicit vs implicit** (two-link FF arm, lumped inertia, rest start under gravity). Symplectic Euler "
          "on flexwarp's assembled forces and mass matrix, constraints at acceleration level:\n",
          "| model | omega_max of the linearised arm [rad/s] | 2/omega_max [s] | explicit: largest bounded step over "
          "0.02 s (bisection) [s] |",
          "|---|---|---|---|"]
    for lab in wmax:
        lo, hi = crit[lab]
        md.append(f"| {lab} | {wmax[lab]:.3g} | {2 / wmax[lab]:.2e} | {lo:.2e} (diverges at {hi:.2e}) |")
    md.append("\nomega_max is the shear / rotary-inertia mode sqrt(k G A / (rho I)) of the tube, independent of the "
              "mesh; generalized-alpha runs the same arms at steps four orders of magnitude larger over the whole "
              "2 pi s benchmark (table 6).")
    sub = ex_ok["tip"][::20]
    agree = np.abs(sub[: len(ga_fine["tip"])] - ga_fine["tip"][: len(sub)]).max()
    md.append(f"\nFF, h = 1e-4: explicit diverges at t = {ex_div['t_fail']:.2e} s; generalized-alpha at h = 1e-4 and "
              f"1e-2 runs (ok: {ga_fine['ok']}, {ga_big['ok']}). At h = 5e-6 the explicit tip agrees with "
              f"generalized-alpha (h = 1e-4) to {agree:.1e} m over 0.02 s.\n")
    return md


def _render_spinup(r):
    ex, lin, lin_g = r["ex"], r["lin"], r["lin_g"]
    return [f"**2. Linear floating frame vs SE(3) beam** (Simo & Vu-Quoc spin-up, w_s = 6 rad/s, T_s = 15 s; first "
            f"clamped bending frequency {r['w1']:.2f} rad/s). Transverse tip deflection in the rotating frame:\n",
            "| model | max abs w [m] | max abs w after T_s [m] | status |", "|---|---|---|---|",
            f"| flexwarp SE(3) beam, 10 el, h = 1e-2 | {np.abs(ex['w']).max():.4f} | "
            f"{np.abs(ex['w'][ex['t'] > 15]).max():.4f} | bounded |",
            f"| linear floating frame + geometric stiffening, 20 el | {np.abs(lin_g['w']).max():.4f} | "
            f"{np.abs(lin_g['w'][lin_g['t'] > 15]).max():.4f} | bounded |",
            f"| linear floating frame, no stiffening (conventional), 20 el | > {np.abs(lin['w']).max():.0f} | - | "
            f"diverged at t = {lin['t'][-1]:.2f} s |",
            ""]


def _render_rotation(r):
    rv, rv_reset, lg, top = r["rv"], r["rv_reset"], r["lg"], r["top"]
    return ["**3. Global rotation vector vs Lie-group update** (torque-free heavy-top disk, J = (0.234, 0.469, "
            "0.234) kg m^2, w0 = (0, 150, -4.6) rad/s, h = 1e-3 s, 0.5 s = 12 turns; error = max rotation angle to a "
            "quaternion DOP853 reference):\n", "| method | max rotation error [rad] |", "|---|---|",
            f"| RK4 on the rotation vector, no reset | {np.nanmax(rv['error']):.3g} |",
            f"| RK4 on the rotation vector, reset past pi ({rv_reset['resets']} resets) | "
            f"{np.nanmax(rv_reset['error']):.2e} |",
            f"| flexwarp node (Lie-group generalized-alpha, rho 0.9) | {np.nanmax(lg['error']):.2e} |",
            "", f"flexwarp's own spherical joint (heavy top, same data, gravity, 0.5 s): {top['status_name']}"
            + (f" at t = {top['t_fail']:.3f} s" if top["t_fail"] else "")
            + f", largest |q_J| = {top['max_q_norm']:.2f} rad: its exponential coordinates are re-charted past pi "
            "(kernels/joint_charts.py rechart_joints); tests/test_stability.py checks order 2 against an ODE.\n"]


def _render_conditioning(cond, newt):
    md = ["**4. Conditioning** (iteration matrix of the first Newton iteration after 3 steps; float32 error = "
          "relative error of an LU solve with partial pivoting in float32):\n",
          "| model | h [s] | cond unscaled | cond scaled | float32 solve error unscaled | scaled |",
          "|---|---|---|---|---|---|"]
    for lab, rows in cond.items():
        for r in rows:
            md.append(f"| {lab} | {r['h']:g} | {r['cond_unscaled']:.2e} | {r['cond_scaled']:.2e} | "
                      f"{r['f32_err_unscaled']:.1e} | {r['f32_err_scaled']:.1e} |")
    for lab, rows in cond.items():
        hs = [r["h"] for r in rows]
        md.append(f"\n{lab}: slope of log cond vs log h: unscaled "
                  f"{st.slope(hs, [r['cond_unscaled'] for r in rows]):.2f}, "
                  f"scaled {st.slope(hs, [r['cond_scaled'] for r in rows]):.2f}.")
    md.append("\nFloat64 Newton (FF2, 50 steps): mean iterations unscaled / scaled: " + ", ".join(
        f"h = {h:g}: {newt[(h, False)]['mean_iters']:.2f} / {newt[(h, True)]['mean_iters']:.2f}"
        for h in (1e-2, 1e-4, 1e-6))
        + ". In float64 with partial pivoting the unscaled Newton does not degrade (LU is invariant to column "
        "scaling and the float64 residual refines the solve); the h^-4 growth shows in reduced precision.\n")
    return md


def _render_oscillations(osc):
    md = ["**5. rho_inf = 1 with constraints** (h = 1e-2 s, 20 s; period-2h content = max |x_{n+1} - 2 x_n + "
          "x_{n-1}| / max |x| over the first and the last quarter of the run):\n",
          "| scene | rho_inf | status | accelerations first / last | multipliers first / last |",
          "|---|---|---|---|---|"]
    for (name, rho), r in osc.items():
        stat = "ok" if r["status"] == 0 else f"{status_text(r['status'])} at t = {r['t_fail']:.2f} s"
        if "acc_osc_first" in r:
            md.append(f"| {name} | {rho:g} | {stat} | {r['acc_osc_first']:.2e} / {r['acc_osc_last']:.2e} | "
                      f"{r['lam_osc_first']:.2e} / {r['lam_osc_last']:.2e} |")
        else:
            md.append(f"| {name} | {rho:g} | {stat} | - | - |")
    md.append("")
    return md


def _step_cell(r):
    if r is None:
        return "-"
    txt = ">= 0.5" if r["h_fail"] is None else (f"{r['h_ok']:.3g}" if r["h_ok"] else f"< {r['h_fail']:.3g}")
    if r["why_fail"]:
        txt += f" ({r['why_fail'].split(' at ')[0]})"
    if not r["monotone"]:
        txt += " non-monotone"
    return txt


def _render_steps(table, labels, rhos):
    md = ["**6. Largest stable and converging step** over the full benchmark run (q1 = t - sin t, 2 pi s): every "
          "Newton step converges (25 iterations max) and the tip stays physical (|tip| <= 3.5 m, |z| <= 1 m). Scan "
          "h = 0.5 / sqrt(2)^k down to the first step that passes with its two smaller neighbours, then bisection "
          "to 5 %; 'non-monotone' marks a larger step that failed between passing ones.\n",
          "| model | inertia | " + " | ".join(f"rho_inf {r:g}" for r in rhos) + " |",
          "|---|---|" + "---|" * len(rhos)]
    for lab in labels:
        for inertia in ("lumped", "consistent"):
            cells = [_step_cell(table.get((lab, inertia, rho))) for rho in rhos]
            if any(c != "-" for c in cells):
                md.append(f"| {lab} | {inertia} | " + " | ".join(cells) + " |")
    return md
