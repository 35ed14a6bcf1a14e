"""Stability experiment 6: the largest stable and converging step of the two-link benchmark per model and rho_inf
(scan, then bisection in log h)."""
from __future__ import annotations

import math

import numpy as np

from flexwarp.kernels.codes import status_text
from flexwarp.scenes import tip_positions, two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions


def passes(model_name, elements, h, rho_inf, t_end=2 * math.pi, inertia="lumped", bound_xy=3.5, bound_z=1.0,
           device="cpu"):
    """Runs the benchmark (q1 = t - sin t) to t_end: True if every step converges and the tip stays in the physical
    range (|tip| <= 3.5 m, |z| <= 1 m). Returns (ok, why)."""
    b, hd = two_link(model=model_name, elements=elements, inertia=inertia)
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    n = int(math.ceil(t_end / h - 1e-9))
    for k in range(n):
        sim.step(state)
        st = int(state.status.numpy()[0])
        if st:
            return False, f"{status_text(st)} at t = {(k + 1) * h:.3g} s"
        tip = tip_positions(state, hd)[0]
        if not np.all(np.isfinite(tip)) or np.linalg.norm(tip) > bound_xy or abs(tip[2]) > bound_z:
            return False, f"unbounded at t = {(k + 1) * h:.3g} s"
    return True, ""


SQRT2 = math.sqrt(2)


def largest_step(model_name, elements, rho_inf, inertia="lumped", t_end=2 * math.pi, h_min=1e-3, h_max=0.5,
                 ratio=1.05, scan=SQRT2, device="cpu"):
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
            results[hh] = passes(model_name, elements, hh, rho_inf, t_end, inertia, device=device)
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


def lab_split(lab):
    m = lab[:2]
    return m, int(lab[2:] or 1)
