"""flexwarp two-link: the seed paper's two-link arm (RR, RF, FR, FF) and its step-size study."""
from __future__ import annotations

import math
from pathlib import Path

from flexwarp.cli import EXIT_FAILED, EXIT_OK
from flexwarp.errors import InputError
from flexwarp.io.devices import check_device

NAME = "two-link"
HELP = "the seed paper's two-link arm (RR, RF, FR, FF) and its study"
DESCRIPTION = """The seed paper's two-link arm (formulation Sec. 7): link 1 and link 2 rigid (R) or flexible (F),
joint 1 driven, joint 2 passive, gravity -z. One run (--model, --dt, ...), or --study: the paper's grid of models
and steps with the time table beside its Table II.

  flexwarp two-link --model FF10 --dt 1e-3 --batch 64 --out ff10.npz --plot ff10.png
  flexwarp two-link --study --out-dir results            # --resume skips the runs already written

Exit codes: 0 ok, 2 bad input, 3 an instance failed (the others ran on), 130 interrupted."""


def add_arguments(p):
    from flexwarp.studies import two_link as tl

    one = p.add_argument_group("one run")
    one.add_argument("--model", default="FF", metavar="LABEL",
                     help="link kinds RR, RF, FR or FF (link 1, link 2; R rigid, F flexible), optionally with the "
                          "elements per flexible link, e.g. FF10")
    one.add_argument("--elements", type=int, default=None,
                     help="beam elements per flexible link (default: the count in --model, else 1; both given must "
                          "agree)")
    one.add_argument("--dt", type=float, default=1e-2, help="time step h [s]")
    one.add_argument("--t-end", type=float, default=tl.DEFAULT_T_END, help="simulated time [s] (2 pi: the paper's)")
    one.add_argument("--inertia", choices=["lumped", "consistent"], default="lumped", help="beam inertia")
    one.add_argument("--inertia-tangent", choices=["exact", "mass_gyro"], default=None,
                     help="iteration-matrix tangent of the consistent inertia: mass_gyro (default; 1.3-1.5x the lumped "
                          "cost) or exact (3-4x; same residual, results equal to the Newton tolerance)")
    one.add_argument("--coordinates", choices=["nodal", "joint"], default="nodal",
                     help="nodal SE(3) frames with joint multipliers, or joint coordinates (RR only; formulation "
                          "Sec. 15)")
    one.add_argument("--batch", type=int, default=1, help="identical instances simulated together")
    one.add_argument("--out", help="output .npz: t (T,) [s], tip (B,T,3) [m], q (B,T,2) [rad], status (B,), "
                                   "newton_iters (T-1,) (default: not written)")
    one.add_argument("--plot", help="tip-trajectory PNG of instance 0 (default: not drawn)")
    both = p.add_argument_group("one run and the study")
    both.add_argument("--drive", choices=["rest-to-rest", "constant"], default="rest-to-rest",
                      help="joint-1 motion: rest-to-rest q1 = t - sin t over 2 pi s, or constant rate 1 rad/s")
    both.add_argument("--rho-inf", type=float, default=tl.DEFAULT_RHO_INF,
                      help="spectral radius at infinity of generalized-alpha (numerical damping; 1 = none)")
    both.add_argument("--device", default="cpu", help="Warp device: cpu, cuda:0, ...")
    both.add_argument("--quiet", action="store_true", help="no progress bars (and, with --study, no rows as they come)")
    study = p.add_argument_group("study (--study)")
    study.add_argument("--study", action="store_true",
                       help=f"run the paper's grid {', '.join(tl.STUDY_MODELS)} x the steps and print the Table II "
                            "comparison")
    study.add_argument("--steps", default=",".join(f"{h:g}" for h in tl.STUDY_STEPS),
                       help="comma-separated step sizes [s] of the study")
    study.add_argument("--out-dir", default="results",
                       help=f"where the study writes {tl.TABLE_NAME}, two_link_<model>_h<h>.npz and {tl.FIGURE_NAME}")
    study.add_argument("--resume", action="store_true",
                       help="skip the runs whose npz in --out-dir was written with the same settings")


def _steps(text: str) -> list[float]:
    out = []
    for s in str(text).split(","):
        try:
            h = float(s)
        except ValueError:
            raise InputError(f"--steps must be comma-separated numbers, got {text!r}") from None
        if not (math.isfinite(h) and h > 0):
            raise InputError(f"--steps must be positive numbers, got {s.strip()!r}")
        out.append(h)
    return out


def _check(args):
    """Everything that can be refused before a run starts: options, device, output paths."""
    from flexwarp.io.atomic import check_writable, remove_stale_temps
    from flexwarp.studies.two_link import TABLE_NAME, model_label

    if args.study:
        given = [opt for opt, v in (("--out", args.out), ("--plot", args.plot)) if v is not None]
        if given:
            raise InputError(f"{', '.join(given)} belong to one run; --study writes into --out-dir")
        steps = _steps(args.steps)
        if getattr(args, "coordinates", "nodal") != "nodal":
            raise InputError("--coordinates belongs to one run (the study runs every model on nodal coordinates)")
        if getattr(args, "inertia_tangent", None) is not None:
            raise InputError("--inertia-tangent belongs to one run (the study runs the lumped inertia)")
    else:
        if args.resume:
            raise InputError("--resume belongs to --study (one run is not checkpointed)")
        model_label(args.model, args.elements)
        steps = None
    check_device(args.device)
    if args.study:
        check_writable(Path(args.out_dir) / TABLE_NAME, "--out-dir")
    for opt, path in (("--out", args.out), ("--plot", args.plot)):
        if path is not None:
            check_writable(path, opt)
            remove_stale_temps(Path(path).parent)  # left by an interrupted run (issue 17)
    return steps


def run(args) -> int:
    from flexwarp.studies import two_link

    steps = _check(args)
    if args.study:
        rows, table = two_link.study(steps=steps, out_dir=args.out_dir, device=args.device, rho_inf=args.rho_inf,
                                  drive=args.drive, progress=not args.quiet,
                                  echo=(lambda s: None) if args.quiet else print, resume=args.resume)
        print(table)
        print(f"table: {Path(args.out_dir) / two_link.TABLE_NAME}  figure: {Path(args.out_dir) / two_link.FIGURE_NAME}")
        return EXIT_OK if all(r["status"] == "ok" for r in rows) else EXIT_FAILED
    res = two_link.run(args.model, args.elements, dt=args.dt, t_end=args.t_end, drive=args.drive,
                       rho_inf=args.rho_inf, batch=args.batch, device=args.device, inertia=args.inertia,
                       progress=not args.quiet, coordinates=args.coordinates,
                       **({"inertia_tangent": args.inertia_tangent} if args.inertia_tangent else {}))
    if args.out:
        res.save(args.out)
    if args.plot:
        from flexwarp.plots.two_link_plots import plot_tips

        plot_tips({res.label: res}, args.plot)
    _report(res, args.batch)
    return EXIT_OK if not res.failures() else EXIT_FAILED


def _report(res, batch):
    fails = res.failures()
    steps = len(res.t) - 1
    print(f"{res.label}: {steps} steps x {batch} instances in {res.wall_s:.3f} s "
          f"({steps * batch / res.wall_s:.0f} instance-steps/s; compile+first step {res.warmup_s:.2f} s), "
          f"mean Newton iterations {res.newton_iters.mean():.2f}, failed: {len(fails)}")
    for i, why, t in fails:
        print(f"  instance {i}: {why} at t = {t:.6g} s")
    print(f"final tip of instance 0: {res.tip[0, -1]} m")


def interrupted(args) -> str:
    if args.study:
        return f"the runs finished so far are in {args.out_dir}/; the same command with --resume skips them"
    return "nothing was written (a single run keeps no checkpoint); run it again"
