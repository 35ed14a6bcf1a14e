"""flexwarp two-link: the seed paper's two-link arm (RR, RF, FR, FF) and its step-size study."""
from __future__ import annotations

import math

from flexwarp.errors import InputError

NAME = "two-link"
HELP = "the seed paper's two-link arm (RR, RF, FR, FF) and its study"


def check_device(name: str) -> str:
    """Returns the device name, or raises InputError naming the devices this machine has."""
    import warp as wp

    try:
        wp.get_device(name)
    except (ValueError, RuntimeError):
        have = ", ".join(d.alias for d in wp.get_devices())
        raise InputError(f"--device {name!r} is not available on this machine (devices: {have})") from None
    return name


def add_arguments(t):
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


def run(args) -> int:
    from flexwarp import twolink

    if args.batch < 1:
        raise InputError(f"--batch must be >= 1, got {args.batch}")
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
