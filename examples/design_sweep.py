"""Design sweep of the FF two-link arm: which tube keeps the tip sag under a bound at the lowest mass?

Both links are aluminium tubes with a fixed wall thickness; the outer diameter and the tip payload are swept on a
grid (flexwarp.studies.sweep, sampler "grid"). Each arm starts at rest in static equilibrium under gravity
(static_init) and makes a rest-to-rest quarter turn of joint 1; the tip sag is the peak |z| of the tip over the
run (static sag plus the vertical vibration excited by the move). For every payload the answer is the lightest
tube (smallest link mass = smallest diameter, the wall being fixed) whose peak sag stays under the bound.

    python examples/design_sweep.py [--bound 0.03] [--out design_sweep_out] [--quick]

Rerunning with the same settings reuses the finished chunks (--resume semantics); another --out starts afresh.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np


def config(quick: bool, wall: float) -> dict:
    # 1 mm steps of the outer diameter (5 mm with --quick); peak sag converged to 0.3 % in elements and dt
    # (8 elements, dt 1e-2 against 4 elements or dt 5e-3)
    diameters = dict(dist="uniform", low=0.030, high=0.070, num=9 if quick else 41)
    payloads = dict(dist="choice", values=[0.0, 1.0] if quick else [0.0, 0.5, 1.0, 1.5, 2.0])
    return dict(
        sampler="grid", seed=0, dt=2e-2 if quick else 1e-2, t_end=3.0 if quick else 4.0, rho_inf=0.5,
        static_init=True, settle_about="final",
        base=dict(model="FF", elements=2 if quick else 8, material="aluminium_6061", wall=wall,
                  drive="rest-to-rest", drive_amplitude=math.pi / 2, drive_duration=2.0, joint_damping=0.05),
        params=dict(d_outer=diameters, payload=payloads),
    )


def lightest_tubes(rows, payloads, bound, wall) -> dict:
    """{payload: row of the lightest tube whose peak sag stays under bound}; prints the table and the answer."""
    print(f"{'payload [kg]':>12} {'d_outer [mm]':>13} {'link mass [kg]':>15} {'peak sag [mm]':>14} "
          f"{'peak torque [N m]':>18}")
    answer = {}
    for p in payloads:
        ok = [r for r in rows if r["payload"] == p and r["peak_tip_sag"] <= bound]
        if not ok:
            print(f"{p:>12.2f} {'none':>13}   (no tube of the grid meets the bound)")
            continue
        best = min(ok, key=lambda r: r["link_mass"])
        answer[p] = best
        print(f"{p:>12.2f} {best['d_outer'] * 1e3:>13.1f} {best['link_mass']:>15.3f} "
              f"{best['peak_tip_sag'] * 1e3:>14.2f} {best['peak_torque']:>18.2f}")
    if answer:
        worst = max(answer)
        b = answer[worst]
        print(f"\nanswer: for payloads up to {worst:g} kg the lightest tube under {bound * 1e3:.0f} mm of sag is "
              f"d_outer = {b['d_outer'] * 1e3:.1f} mm x {wall * 1e3:.1f} mm wall ({b['link_mass']:.3f} kg of tube)"
              if len(answer) == len(payloads) else
              f"\nanswer: the bound is met up to payload {worst:g} kg only (see the table)")
    return answer


def plot(png, rows, payloads, answer, bound):
    """Peak sag and peak torque against the tube diameter, one line per payload (written whole)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from flexwarp.io import atomic

    fig = Figure(figsize=(9, 3.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for p in payloads:
        sel = sorted((r for r in rows if r["payload"] == p), key=lambda r: r["d_outer"])
        d = np.array([r["d_outer"] for r in sel]) * 1e3
        line, = ax.plot(d, [r["peak_tip_sag"] * 1e3 for r in sel], "o-", ms=3, label=f"payload {p:g} kg")
        ax2.plot(d, [r["peak_torque"] for r in sel], "o-", ms=3, color=line.get_color())
        if p in answer:
            ax.plot(answer[p]["d_outer"] * 1e3, answer[p]["peak_tip_sag"] * 1e3, "*", ms=14, color=line.get_color())
    ax.axhline(bound * 1e3, color="k", ls="--", lw=1, label="bound")
    ax.set_xlabel("tube outer diameter [mm]")
    ax.set_ylabel("peak tip sag |z| [mm]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("star: lightest tube under the bound", fontsize=9)
    ax2.set_xlabel("tube outer diameter [mm]")
    ax2.set_ylabel("peak joint-1 torque [N m]")
    ax2.set_title("drive effort of the quarter turn", fontsize=9)
    atomic.savefig(fig, png, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bound", type=float, default=0.03, help="allowed peak tip sag [m] (default 0.03)")
    ap.add_argument("--wall", type=float, default=0.0015, help="tube wall thickness [m] (default 1.5 mm)")
    ap.add_argument("--out", default="design_sweep_out", help="output directory")
    ap.add_argument("--chunk", type=int, default=None, help="samples per batch (default: one batch per 32)")
    ap.add_argument("--device", default=None, help="Warp device(s), e.g. cpu or cuda:0,cuda:1")
    ap.add_argument("--quick", action="store_true", help="toy size: coarse grid, 2 elements per link (seconds)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)

    from flexwarp.runtime import init_warp

    init_warp()
    from flexwarp.errors import InputError
    from flexwarp.studies.sweep import run_sweep

    t0 = time.perf_counter()
    try:
        res = run_sweep(config(args.quick, args.wall), args.out, resume=True, chunk=args.chunk, devices=args.device,
                        quiet=args.quiet)
    except InputError as e:
        print(f"design_sweep: error: {e}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - t0
    rows = [r for r in res.rows if r["status"] == 0]
    payloads = sorted({r["payload"] for r in res.rows})
    print(res.summary())
    print(f"\ntube sweep: {len(res.rows)} designs ({len(res.rows) - len(rows)} failed), wall {args.wall * 1e3:.1f} "
          f"mm, bound on peak tip sag {args.bound * 1e3:.1f} mm, {elapsed:.1f} s")
    answer = lightest_tubes(rows, payloads, args.bound, args.wall)
    png = Path(args.out) / "design_sweep.png"
    plot(png, rows, payloads, answer, args.bound)
    print(f"plot: {png}; table: {Path(args.out) / 'results.csv'}; report: {Path(args.out) / 'report'}")
    return 0 if res.ok and not res.failed_instances else 3


if __name__ == "__main__":
    sys.exit(main())
