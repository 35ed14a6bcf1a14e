"""Validation cases against published results (flexwarp/verify/validation_cases.py): our numbers beside the
published ones, as markdown.

  python bench/validation_report.py                # every case (~10-30 s on a 2-core CPU) -> bench/out/validation.md
  python bench/validation_report.py --write-docs   # regenerate the committed docs/validation.md
  python bench/validation_report.py --out -        # print instead
"""
from __future__ import annotations

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
DOCS = os.path.join(os.path.dirname(HERE), "docs", "validation.md")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=os.path.join(HERE, "out", "validation.md"),
                   help="output markdown ('-' = stdout; default: %(default)s)")
    p.add_argument("--write-docs", action="store_true", help=f"write {os.path.relpath(DOCS)} instead of --out")
    p.add_argument("--device", default="cpu", help="Warp device (default: %(default)s)")
    a = p.parse_args(argv)
    out = DOCS if a.write_docs else a.out

    from flexwarp.runtime import init_warp

    init_warp()
    import warp as wp

    from flexwarp.errors import InputError
    from flexwarp.io.atomic import check_writable
    from flexwarp.provenance import device_name, git_commit
    from flexwarp.verify import validation_report as vr

    try:
        if out != "-":
            check_writable(out, "--out")
    except InputError as e:
        print(f"validation_report: {e}", file=sys.stderr)
        return 2

    commit, dev = git_commit(), device_name(a.device)
    print(f"validation report: device {dev}, commit {commit}, warp {wp.__version__}, {vr.SETTINGS}", file=sys.stderr)
    res = vr.compute(a.device, echo=lambda s: print(s, file=sys.stderr, flush=True))
    text = vr.render(res, vr.header(commit, dev, wp.__version__))
    if out == "-":
        print(text)
    else:
        vr.write(out, text)
        print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
