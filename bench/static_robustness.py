"""Robustness of the static solvers (issue 17; formulation Sec. 14): each case is solved by the legacy Newton
(load steps + rotation limiter), the line search without and with the mixed (MIP) tangent, and arc length, and
compared with its independent reference:

  cantilever  EA L^2/EI = 1e7, tip dead force P L^2/EI = 10, 10 and 20 elements: tip against the elastica
              (SciPy solve_bvp; the difference is the element's discretisation error, order 2)
  truss       von Mises truss (h/a = 0.1), load 1.5 x the far-branch load at w = 2.5 h, beyond the limit load:
              every path point against the closed form P(w), the apex deflection at the target against the
              far-branch root
  toggle      Williams' toggle frame, 10 elements per member, apex load 60 lb (beyond the limit load of about
              34 lb): the path (or the end point) against P(w) of the planar Reissner beam equations (solve_bvp)
  bend45      45-degree bend (Bathe & Bolourchi), 8 elements, P = 600: tip against the published table

Prints a markdown table headed by the device, commit and batch (each instance a copy of the case; the wall time
covers the whole batch, kernels compiled beforehand), and writes it to --out.

  python bench/static_robustness.py [--device cpu] [--batch 1] [--out bench/out/static_robustness.md]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp.io.atomic import check_writable, write_text
from flexwarp.provenance import device_name, git_commit
from flexwarp.solver import solve_static
from flexwarp.verify import static_robustness as cases
from flexwarp.verify.beam_statics import cantilever
from flexwarp.verify.references import BEND45, bend45_poses

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out", "static_robustness.md")
METHODS = (("newton", 20, {}), ("newton", 200, {}), ("line_search", 20, {"mixed": False}), ("line_search", 20, {}),
           ("line_search", 1, {}), ("arc_length", 20, {}))


def bend45_case():
    e, g = 1e7, 0.5e7
    k = np.diag([e, g * 5 / 6, g * 5 / 6, g * 0.141, e / 12, e / 12])
    b, beam = cantilever(bend45_poses(8), 8, k)
    b.add_load(beam.last, force=(0, 0, 600.0))
    return b, beam.last


def solve(builder, batch, device, method, steps, opts):
    """(converged instances, accepted steps, Newton assemblies (max over instances), wall s, state, result)."""
    model, state = builder.finalize(batch=batch, device=device)
    t0 = time.perf_counter()
    if method == "newton":
        try:
            its = solve_static(model, state, load_steps=steps)
            return batch, steps, sum(its), time.perf_counter() - t0, state, None
        except RuntimeError:
            return 0, 0, 0, time.perf_counter() - t0, state, None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = solve_static(model, state, load_steps=steps, method=method, **opts)
    return int(res.converged.sum()), int(res.steps.max()), int(res.assemblies.max()), time.perf_counter() - t0, \
        state, res


def cantilever_rows(batch, device, ref):
    rows = []
    for n in (10, 20):
        b, beam = cases.stiff_cantilever(n)
        for method, steps, opts in METHODS:
            ok, acc, its, wall, state, _ = solve(b, batch, device, method, steps, opts)
            err = np.abs(state.pose.numpy()[:, beam.last, :2, 3] - ref).max() if ok == batch else np.nan
            rows.append((f"cantilever, {n} el", method, opts, steps, ok, acc, its, f"tip - elastica {err:.2e} m",
                         wall))
    return rows


def truss_rows(batch, device):
    _, p_lim = cases.truss_limit()
    p_ref = 1.5 * float(cases.truss_load(2.5 * cases.TRUSS_RISE))
    w_far = cases.truss_far_branch(p_ref)
    b, apex = cases.von_mises_truss(p_ref)
    rows = []
    for method, steps, opts in METHODS:
        if steps == 200:
            continue
        steps = min(steps, 10)
        ok, acc, its, wall, state, res = solve(b, batch, device, method, steps, opts)
        w_end = cases.TRUSS_RISE - state.pose.numpy()[:, apex, 1, 3]
        text = f"w - far root {np.abs(w_end - w_far).max():.1e} m" if ok == batch else "-"
        if res is not None and method == "arc_length" and ok == batch:
            w = cases.TRUSS_RISE - res.positions[:, :, apex, 1]
            gap = np.abs(res.load_factor * p_ref - cases.truss_load(w)).max() / p_lim
            text += f"; path vs P(w) {gap:.1e} P_lim; min P {np.nanmin(res.load_factor) * p_ref / p_lim:.3f} P_lim"
        rows.append(("truss, snap-through", method, opts, steps, ok, acc, its, text, wall))
    return rows


def toggle_rows(batch, device):
    from scipy.interpolate import CubicSpline

    h, p_ref = cases.TOGGLE_RISE, 60.0
    grid = np.linspace(0, 2 * h, 61)
    ref = CubicSpline(grid, cases.toggle_load(grid))
    b, apex = cases.toggle_frame(10, p_ref)
    rows = []
    for method, steps, opts in METHODS:
        if steps == 200:
            continue
        ok, acc, its, wall, state, res = solve(b, batch, device, method, steps, opts)
        w_end = h - state.pose.numpy()[:, apex, 1, 3]
        text = f"P_bvp(w_end) - P {np.abs(ref(w_end) - p_ref).max():.2f} lb" if ok == batch else "-"
        if res is not None and method == "arc_length" and ok == batch:
            w = h - res.positions[:, :, apex, 1]
            sel = w <= 2 * h
            text += f"; path {np.abs(res.load_factor * p_ref - ref(np.where(sel, w, 0)))[sel].max():.2f} lb"
        rows.append(("toggle, 10 el/member", method, opts, steps, ok, acc, its, text, wall))
    return rows


def bend_rows(batch, device):
    b, tip = bend45_case()
    ref = np.array(BEND45[8][600])
    rows = []
    for method, steps, opts in METHODS:
        if steps == 200:
            continue
        steps = min(steps, 10)
        ok, acc, its, wall, state, _ = solve(b, batch, device, method, steps, opts)
        err = np.abs(state.pose.numpy()[:, tip, :3, 3] - ref).max() if ok == batch else np.nan
        rows.append(("bend45, 8 el, P = 600", method, opts, steps, ok, acc, its, f"tip - table {err:.3f} m", wall))
    return rows


def table(rows, batch, device) -> str:
    head = [f"device: {device_name(device)}; commit {git_commit()}; batch {batch} (copies of each case); "
            "tol 1e-10 on max |dx|; max_iter 50 per load step", "",
            "| case | method | load steps given | instances converged | steps accepted | Newton assemblies (all) | "
            "against the reference | wall [s] |", "|---|---|---|---|---|---|---|---|"]
    for case, method, opts, steps, ok, acc, its, err, wall in rows:
        name = method + (" (no MIP)" if opts.get("mixed") is False else "")
        head.append(f"| {case} | {name} | {steps} | {ok}/{batch} | {acc} | {its} | {err} | {wall:.2f} |")
    return "\n".join(head) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu", help="Warp device (default: %(default)s)")
    p.add_argument("--batch", type=int, default=1, help="copies of each case (default: %(default)s)")
    p.add_argument("--out", default=OUT, help="markdown table ('' = none; default: %(default)s)")
    a = p.parse_args(argv)
    if a.out:
        check_writable(a.out)
    ref = cases.elastica_tip(10.0)
    solve(cases.stiff_cantilever(2)[0], a.batch, a.device, "arc_length", 1, {})  # compile the kernels
    rows = cantilever_rows(a.batch, a.device, ref) + truss_rows(a.batch, a.device) + toggle_rows(a.batch, a.device)
    rows += bend_rows(a.batch, a.device)
    text = table(rows, a.batch, a.device)
    print(text)
    if a.out:
        write_text(a.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
