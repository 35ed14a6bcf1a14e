"""MPPI tracking with the soft arm's tip through its four tendons (flexwarp.scenes.soft_arm, the arm of
PyElastica's RL case 1; issue 15 item 3c; docs/control.md). The target runs once round a circle of radius 0.25 m
in the plane y = 0.8 m in front of the arm (4 s). Plant: 20 elements at h = 5e-3 s; "mppi": the controller's model
has 10 elements at h = 1e-2 s; "mppi_exact": 20 elements at 1e-2 s; "zero": no tension (the reference).
Writes summary.json, mpc_soft_arm.png, mpc_soft_arm.gif into --out.

    python examples/mpc_soft_arm.py [--out mpc_soft_arm_out] [--device cpu] [--rollouts 32] [--quick]
"""
import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

from flexwarp.control.soft_arm_mpc import SoftConfig, run_soft_tracking
from flexwarp.io import atomic


def figures(res, out: Path, gif: bool):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4.5))
    t, _, tg, _, _ = next(iter(res.values()))
    a0.plot(tg[:, 0], tg[:, 2], "k--", label="target")
    for name, (t, tip, tg, _, _) in res.items():
        a0.plot(tip[:, 0, 0], tip[:, 0, 2], label=name)
        a1.plot(t, 1e3 * np.linalg.norm(tip[:, 0] - tg, axis=1), label=name)
    a0.set(xlabel="x [m]", ylabel="z [m]", title="tip path (view along the arm)", aspect="equal")
    a1.set(xlabel="t [s]", ylabel="tip to target [mm]", title="tracking error")
    a0.legend(fontsize=7)
    a1.legend(fontsize=7)
    fig.tight_layout()
    atomic.savefig(fig, out / "mpc_soft_arm.png", dpi=110)
    plt.close(fig)
    if not gif:
        return
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    ax.set(xlim=(-0.45, 0.45), ylim=(-0.45, 0.45), aspect="equal", xlabel="x [m]", ylabel="z [m]")
    frames = []
    stride = max(1, int(round(0.1 / (t[1] - t[0]))))
    for i in range(0, t.size, stride):
        for artist in list(ax.lines):
            artist.remove()
        ax.plot(tg[:i + 1, 0], tg[:i + 1, 2], "k:", lw=0.8)
        ax.plot([tg[i, 0]], [tg[i, 2]], "k*", ms=12)
        for name, (_, tip, _, _, _) in res.items():
            ax.plot(tip[: i + 1, 0, 0], tip[: i + 1, 0, 2], lw=1, label=name)
        ax.set_title(f"t = {t[i]:.2f} s")
        fig.canvas.draw()
        frames.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3]).convert("P"))
    plt.close(fig)
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=100, loop=0)
    atomic.write_bytes(out / "mpc_soft_arm.gif", buf.getvalue())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="mpc_soft_arm_out")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--rollouts", type=int, default=32)
    ap.add_argument("--no-gif", action="store_true")
    ap.add_argument("--quick", action="store_true", help="toy size: 10-element plant, 8 rollouts, 0.6 s")
    args = ap.parse_args(argv)
    if args.rollouts < 1:
        print("error: --rollouts must be >= 1")
        return 2
    out = atomic.check_writable(Path(args.out) / "summary.json", "--out").parent
    plant = SoftConfig(elements=10 if args.quick else 20, h=1e-2 if args.quick else 5e-3)
    models = {"zero": None, "mppi": SoftConfig(elements=5 if args.quick else 10, h=1e-2)}
    if not args.quick:
        models["mppi_exact"] = SoftConfig(elements=20, h=1e-2)
    dur, k = (0.6, 8) if args.quick else (4.0, args.rollouts)
    t0 = time.perf_counter()
    res = {name: run_soft_tracking(plant, cc, dur, k=k, t_max=1875.0, sigma=300.0, device=args.device)
           for name, cc in models.items()}
    out.mkdir(parents=True, exist_ok=True)
    figures(res, out, not args.no_gif)
    summ = {"duration_s": dur, "plant": plant.__dict__, "rollouts": k, "wall_s": time.perf_counter() - t0,
            "methods": {name: r[4] for name, r in res.items()}}
    atomic.write_text(out / "summary.json", json.dumps(summ, indent=1) + "\n")
    for name, r in res.items():
        print(name, {a: round(b, 4) for a, b in r[4].items()})
    print(f"summary: {out / 'summary.json'} ({summ['wall_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
