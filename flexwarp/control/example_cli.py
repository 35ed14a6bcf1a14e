"""The command line shared by examples/mpc_payload.py and examples/mpc_tracking.py: run every method on one
task, write summary.json, the figure, the GIF and the score table (scores.md) into --out."""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from flexwarp.control.arm import ArmConfig
from flexwarp.control.figures import animate_study, plot_study
from flexwarp.control.study import StudyConfig, run_study, score_table, summary
from flexwarp.control.tasks import Task
from flexwarp.errors import InputError
from flexwarp.io import atomic


def quick_config(cfg: StudyConfig) -> StudyConfig:
    """Toy size for tests: plant FF4 at h = 2e-3 s, 8 rollouts, horizon 0.4 s, few gradient steps."""
    cfg.plant = ArmConfig(cfg.plant.model, 4, 2e-3, cfg.plant.payload, cfg.plant.joint_damping)
    cfg.rollouts, cfg.horizon, cfg.hold, cfg.open_loop_iters, cfg.grad_iters = 8, 4, 10, 3, 1
    return cfg


def main(name: str, task: Task, quick_duration: float, argv=None, doc: str = "", mppi_init: str = "hold") -> int:
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--out", default=f"{name}_out", help="output directory")
    ap.add_argument("--device", default="cpu", help="Warp device")
    ap.add_argument("--plants", type=int, default=1, help="plants in the batch, each with its own controller")
    ap.add_argument("--rollouts", type=int, default=32, help="MPPI rollouts per plant")
    ap.add_argument("--methods", default="mppi,mppi_exact,adjoint_mpc,pd,open_loop",
                    help="comma-separated subset of mppi, mppi_exact, adjoint_mpc, pd, open_loop")
    ap.add_argument("--mppi-init", choices=("hold", "ik"), default=mppi_init,
                    help="MPPI nominal joint targets: start at the current angles, or follow the rigid inverse "
                         "kinematics of the targets")
    ap.add_argument("--no-gif", action="store_true", help="skip the animation")
    ap.add_argument("--quick", action="store_true", help=f"toy size, {quick_duration} s of task (tests)")
    args = ap.parse_args(argv)
    try:
        methods = tuple(m for m in args.methods.split(",") if m)
        bad = [m for m in methods if m not in StudyConfig().methods]
        if bad or not methods:
            raise InputError(f"--methods: unknown method {bad[0] if bad else '(none)'!r}")
        if args.plants < 1 or args.rollouts < 1:
            raise InputError("--plants and --rollouts must be >= 1")
        out = atomic.check_writable(Path(args.out) / "summary.json", "--out").parent
        cfg = StudyConfig(plants=args.plants, rollouts=args.rollouts, methods=methods, device=args.device,
                          mppi_init=args.mppi_init)
        if args.quick:
            cfg = quick_config(cfg)
            task.duration, task.window = quick_duration, min(task.window, quick_duration / 3)
        t0 = time.perf_counter()
        res = run_study(task, cfg)
    except InputError as e:
        print(f"error: {e}")
        return 2
    out.mkdir(parents=True, exist_ok=True)
    summ = summary(task, cfg, res)
    summ["wall_s"] = time.perf_counter() - t0
    plot_study(res, task, 1.5, 1.5, out / f"{name}.png")
    if not args.no_gif:
        animate_study(res, 1.5, 1.5, out / f"{name}.gif")
    table = score_table(res)
    atomic.write_text(out / "scores.md", table + "\n")
    atomic.write_text(out / "summary.json", json.dumps(summ, indent=1) + "\n")
    print(table)
    print(f"summary: {out / 'summary.json'} ({summ['wall_s']:.1f} s)")
    return 0
