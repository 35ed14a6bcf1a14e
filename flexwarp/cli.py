"""`flexwarp` command line."""
from __future__ import annotations

import argparse
import math
import sys

from flexwarp.errors import InputError


def check_device(name: str) -> str:
    """Returns the device name, or raises InputError naming the devices this machine has."""
    import warp as wp

    try:
        wp.get_device(name)
    except (ValueError, RuntimeError):
        have = ", ".join(d.alias for d in wp.get_devices())
        raise InputError(f"--device {name!r} is not available on this machine (devices: {have})") from None
    return name


def _two_link(args):
    from flexwarp import twolink

    check_device(args.device)
    if args.study:
        steps = [float(h) for h in args.steps.split(",")] if args.steps else twolink.STUDY_STEPS
        rows, table = twolink.study(steps=steps, out_dir=args.out_dir, device=args.device, rho_inf=args.rho_inf,
                                    drive=args.drive, progress=not args.quiet,
                                    echo=(lambda s: None) if args.quiet else print)
        print(table)
        print(f"table: {args.out_dir}/two_link_table.md  figure: {args.out_dir}/two_link_tip.png")
        return 0
    res = twolink.run(args.model, args.elements, dt=args.dt, t_end=args.t_end, drive=args.drive, rho_inf=args.rho_inf,
                      batch=args.batch, device=args.device, inertia=args.inertia, progress=not args.quiet)
    if args.out:
        res.save(args.out)
    if args.plot:
        twolink.plot_tips({res.label: res}, args.plot)
    fails = res.failures()
    steps = len(res.t) - 1
    print(f"{res.label}: {steps} steps x {args.batch} instances in {res.wall_s:.3f} s "
          f"({steps * args.batch / res.wall_s:.0f} instance-steps/s; compile+first step {res.warmup_s:.2f} s), "
          f"mean Newton iterations {res.newton_iters.mean():.2f}, failed: {len(fails)}")
    for i, why, t in fails:
        print(f"  instance {i}: {why} at t = {t:.6g} s")
    print(f"final tip of instance 0: {res.tip[0, -1]} m")
    return 0 if not fails else 3


def build_parser():
    p = argparse.ArgumentParser(prog="flexwarp", description="Batched flexible-manipulator simulation on Warp")
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("two-link", help="the seed paper's two-link arm (RR, RF, FR, FF)")
    t.add_argument("--model", choices=["RR", "RF", "FR", "FF"], default="FF")
    t.add_argument("--elements", type=int, default=1, help="beam elements per flexible link")
    t.add_argument("--dt", type=float, default=1e-2)
    t.add_argument("--t-end", type=float, default=2 * math.pi)
    t.add_argument("--drive", choices=["rest-to-rest", "constant"], default="rest-to-rest")
    t.add_argument("--rho-inf", type=float, default=0.5)
    t.add_argument("--inertia", choices=["lumped", "consistent"], default="lumped")
    t.add_argument("--batch", type=int, default=1)
    t.add_argument("--device", default="cpu")
    t.add_argument("--out", help="output .npz (t, tip (B,T,3) [m], q (B,T,2) [rad], status)")
    t.add_argument("--plot", help="tip-trajectory PNG")
    t.add_argument("--study", action="store_true", help="run the paper's grid and print the Table II comparison")
    t.add_argument("--steps", help="comma-separated step sizes for --study (default 1e-3,1e-2,1e-1)")
    t.add_argument("--out-dir", default="results", help="where --study writes its table, npz files and figure")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=_two_link)
    for name, text in EXTERNAL.items():
        sub.add_parser(name, help=text[1], add_help=False)
    return p


# subcommands implemented in their own modules: name -> (module, help); each module has main(argv) -> int
EXTERNAL = {
    "sweep": ("flexwarp.sweep", "Monte-Carlo design sweep from a TOML config"),
    "run": ("flexwarp.scenefile", "run a TOML scene file"),
    "plot": ("flexwarp.scenefile", "plot a run file"),
    "advise": ("flexwarp.advise", "cheapest model that meets a tolerance"),
}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in EXTERNAL:
        import importlib

        mod = importlib.import_module(EXTERNAL[argv[0]][0])
        entry = getattr(mod, f"main_{argv[0]}", None) or mod.main
        try:
            return entry(argv[1:])
        except InputError as e:
            print(f"flexwarp: error: {e}", file=sys.stderr)
            return 2
    args = build_parser().parse_args(argv)
    try:
        if args.batch < 1 if hasattr(args, "batch") else False:
            raise InputError(f"--batch must be >= 1, got {args.batch}")
        return args.func(args)
    except InputError as e:
        print(f"flexwarp: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
