"""Vibration-free move of the seed arm (issue 15 item 2; docs/vibration_free_move.md).

One full turn of joint 1 in the seed's move time 2 pi s, from the static equilibrium under gravity, (a) with the
elbow locked and (b) with the elbow passive: the seed's q1 = t - sin t, ZV / ZVD input shapers from
flexwarp.modes, and a move optimised through the adjoint gradient (L-BFGS-B, rate/acceleration limits).

    python examples/vibration_free_move.py --out results/         # FF4 arm, h = 1e-2 s: minutes
    python examples/vibration_free_move.py --quick --out /tmp/m    # FF1, h = 2e-2 s, few iterations: seconds

Writes DIR/vibration_free_move.json (the summary), DIR/vibration_free_move.png (tip deflection and elbow rate over
time, every method) and DIR/vibration_free_move.gif (the arms: (a) in joint 1's rotating frame, deflection
magnified; (b) top view).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from flexwarp.errors import InputError
from flexwarp.io.atomic import check_writable, savefig, write_bytes, write_text
from flexwarp.studies.vibration_free_move import MOVE_TIME, MoveSettings, summary

COLORS = {"open_loop": "tab:red", "zv": "tab:orange", "zvd": "tab:green", "optimized": "tab:blue"}
LABELS = {"open_loop": "q1 = t - sin t", "zv": "ZV shaper", "zvd": "ZVD shaper", "optimized": "optimised (adjoint)"}


def plot(series, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(12, 8), constrained_layout=True)
    sa, sb = series["locked"], series["passive"]
    post = sa["t"] > MOVE_TIME
    for i, m in enumerate(sa["methods"]):
        c, lab = COLORS[m], LABELS[m]
        ax[0, 0].plot(sa["t"], 1e3 * (sa["deflection"][i, :, 1] - sa["rest_deflection"][1]), color=c, label=lab)
        err = np.linalg.norm(sa["deflection"][i, post] - sa["rest_deflection"], axis=1)
        ax[0, 1].semilogy(sa["t"][post] - MOVE_TIME, np.maximum(err, 1e-12), color=c, label=lab)
        ax[1, 0].plot(sb["t"], sb["elbow_rate"][i], color=c, label=lab)
        ax[1, 1].plot(sb["t"], 1e3 * np.linalg.norm(sb["deflection"][i, :, :2], axis=1), color=c, label=lab)
    ax[0, 1].axhline(1.0e-3, color="k", lw=0.8, ls=":", label="1 mm (settled)")
    ax[0, 0].set(title="(a) elbow locked: in-plane tip deflection from the rigid pose", xlabel="t [s]",
                 ylabel="deflection y - rest [mm]")
    ax[0, 1].set(title="(a) after the move: |tip deflection - rest|", xlabel="t - T [s]", ylabel="[m]")
    ax[1, 0].set(title="(b) elbow passive: elbow rate", xlabel="t [s]", ylabel="dq2/dt [rad/s]")
    ax[1, 1].set(title="(b) in-plane tip deflection from the rigid pose", xlabel="t [s]", ylabel="|(dx, dy)| [mm]")
    for a in ax.ravel():
        if a is not ax[0, 1]:
            a.axvline(MOVE_TIME, color="k", lw=0.6, alpha=0.5)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    savefig(fig, path, dpi=110)
    plt.close(fig)


def rotation(q):
    """R_z(-q) in the plane, (..., 2, 2): world -> joint 1's rotating frame."""
    c, s = np.cos(q), np.sin(q)
    return np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)


def animate(series, path, frames, magnify=20.0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flexwarp.plots.run_plots import _gif_bytes

    sa, sb = series["locked"], series["passive"]
    t = sa["t"]
    idx = np.linspace(0, t.size - 1, frames).round().astype(int)
    rest = sa["nodes"][:, 0]  # the static start (one full turn returns there)
    frame = [sa["nodes"][i, :, :, :2] @ rotation(sa["q1"][i]).transpose(0, 2, 1) for i in range(len(sa["methods"]))]
    span = 1.1 * magnify * max(np.abs(f[..., 1] - r[:, 1]).max() for f, r in zip(frame, rest))
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 5), constrained_layout=True)
    a0.set(xlim=(-0.1, 3.2), ylim=(-span, span), xlabel="x' [m] (along the rigid arm)",
           ylabel=f"in-plane deflection x {magnify:g} [m]", title="(a) locked, joint 1's rotating frame")
    a1.set(xlim=(-3.3, 3.3), ylim=(-3.3, 3.3), aspect="equal", xlabel="x [m]", ylabel="y [m]",
           title="(b) passive elbow, top view")
    for a in (a0, a1):
        a.grid(alpha=0.3)
    la = {m: a0.plot([], [], "o-", color=COLORS[m], ms=3, label=LABELS[m])[0] for m in sa["methods"]}
    lb = {m: a1.plot([], [], "o-", color=COLORS[m], ms=3, label=LABELS[m])[0] for m in sb["methods"]}
    a0.legend(fontsize=8, loc="upper left")
    title = fig.suptitle("")

    def draw(k):
        n = idx[k]
        for i, m in enumerate(sa["methods"]):
            p = frame[i][n]
            la[m].set_data(p[:, 0], magnify * (p[:, 1] - rest[i, :, 1]))
            pb = sb["nodes"][i, n]
            lb[m].set_data(pb[:, 0], pb[:, 1])
        title.set_text(f"t = {t[n]:.2f} s (move ends at {MOVE_TIME:.2f} s)")

    write_bytes(path, _gif_bytes(fig, draw, len(idx), fps=15))
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=".", help="folder for the JSON summary, figure and animation")
    p.add_argument("--quick", action="store_true", help="FF1, h = 2e-2 s, 6 terms, 4 iterations, short window")
    p.add_argument("--elements", type=int, default=4, help="elements per link")
    p.add_argument("--dt", type=float, default=1e-2, help="time step [s]")
    p.add_argument("--terms", type=int, default=10, help="basis functions of the optimised move")
    p.add_argument("--iterations", type=int, default=60, help="L-BFGS-B iterations per variant")
    p.add_argument("--frames", type=int, default=120, help="animation frames")
    p.add_argument("--check-elements", type=int, default=8,
                   help="re-run every command on a finer arm (elements per link; 0: no check)")
    p.add_argument("--check-dt", type=float, default=2.5e-3, help="time step of the finer arm [s]")
    p.add_argument("--device", default="cpu")
    a = p.parse_args(argv)
    if a.quick:
        settings = MoveSettings(elements=1, dt=2e-2, n_terms=6, maxiter=4, post=1.0)
        a.frames = 12
    else:
        settings = MoveSettings(elements=a.elements, dt=a.dt, n_terms=a.terms, maxiter=a.iterations)
    check = None
    if a.check_elements and not a.quick:
        check = MoveSettings(elements=a.check_elements, dt=a.check_dt, post=settings.post)
    out = Path(a.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        check_writable(out / "vibration_free_move.json", "--out")
    except (InputError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    res, series = summary(settings, a.device, check=check)
    res["wall_s"] = time.perf_counter() - t0
    write_text(out / "vibration_free_move.json", json.dumps(res, indent=1))
    plot(series, out / "vibration_free_move.png")
    animate(series, out / "vibration_free_move.gif", a.frames)
    print(f"(a) locked elbow, move {res['move_time_s']:.4g} s: residual tip vibration (peak to peak, {settings.post:g}"
          f" s after): q1 = t - sin t {res['residual_open_loop_m']:.3g} m, ZV {res['residual_zv_m']:.3g} m, "
          f"ZVD {res['residual_zvd_m']:.3g} m, optimised {res['residual_optimized_m']:.3g} m; goal met: "
          f"{res['goal_a_met']}")
    print(f"(b) passive elbow: residual elbow rate (rms) q1 = t - sin t {res['elbow_rate_open_loop']:.3g} rad/s, "
          f"optimised {res['elbow_rate_optimized']:.3g} rad/s; goal (<= 1 %) met: {res['goal_b_met']}")
    if check is not None:
        ca, cb = res["check"]["locked"], res["check"]["passive"]
        print(f"the same commands on FF{check.elements} at h = {check.dt:g} s: (a) residual "
              + ", ".join(f"{m} {ca[m]['residual_m']:.3g} m" for m in ca) + "; (b) elbow rate "
              + ", ".join(f"{m} {cb[m]['elbow_rate']:.3g} rad/s" for m in cb))
    print(f"wrote {out / 'vibration_free_move.json'}, .png, .gif in {res['wall_s']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
