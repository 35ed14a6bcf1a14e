"""Stability where methods fail (flexwarp/verify/stability_cases.py): each experiment runs a weak method and
flexwarp's on the same problem - explicit vs implicit, linear floating frame vs SE(3) beam, rotation vector vs Lie
group, conditioning of the iteration matrix, rho_inf = 1 with constraints, largest stable step.

  python bench/stability.py            # every model (a few minutes on a 2-core CPU) -> bench/out/stability.{md,png}
  python bench/stability.py --quick    # step table for RR, FF, FF5 only
"""
from __future__ import annotations

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "out")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="step table for RR, FF, FF5 only")
    p.add_argument("--png", default=os.path.join(OUT, "stability.png"), help="figure (default: %(default)s)")
    p.add_argument("--out", default=os.path.join(OUT, "stability.md"),
                   help="markdown tables ('' = none; default: %(default)s)")
    p.add_argument("--device", default="cpu", help="Warp device (default: %(default)s)")
    a = p.parse_args(argv)

    from flexwarp.runtime import init_warp

    init_warp()
    import time

    import warp as wp

    from flexwarp.errors import InputError
    from flexwarp.io.atomic import check_writable, write_text
    from flexwarp.provenance import device_name, git_commit
    from flexwarp.verify import stability_report
    from flexwarp.verify.stability_chart import chart

    try:
        for path, what in ((a.png, "--png"), (a.out, "--out")):
            if path:
                check_writable(path, what)
    except InputError as e:
        print(f"stability: {e}", file=sys.stderr)
        return 2

    head = (f"### stability: device {device_name(a.device)}, commit {git_commit()}, warp {wp.__version__}, "
            f"{stability_report.settings(a.quick)}, {time.strftime('%Y-%m-%d')}")
    print(head, flush=True)
    res = stability_report.compute(a.quick, a.device, log=lambda s: print(s, flush=True))
    text = stability_report.render(res, head)
    print(text)
    if a.png:
        chart(a.png, res)
    if a.out:
        write_text(a.out, text)
    print("wrote " + ", ".join(x for x in (a.png, a.out) if x))
    return 0


if __name__ == "__main__":
    sys.exit(main())
