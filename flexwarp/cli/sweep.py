"""flexwarp sweep: Monte-Carlo design sweep of the two-link arm from a TOML config (docs/sweep_format.md)."""
from __future__ import annotations

import argparse
import shlex
import sys

NAME = "sweep"
HELP = "Monte-Carlo design sweep from a TOML config"
DESCRIPTION = """Monte-Carlo design sweep of the two-link arm from a TOML config (keys: docs/sweep_format.md).

Writes DIR/results.csv (one row per sample; units in DIR/columns.json), DIR/report/ and one file per finished
chunk; --resume continues an interrupted sweep. Exit codes: 0 ok, 2 bad input, 3 some chunks or instances
failed, 130 interrupted."""


def add_arguments(p):
    from flexwarp.studies.sweep.fields import DEFAULT_CHUNK, DEFAULT_RETRIES

    p.add_argument("config", help="sweep configuration (TOML, see docs/sweep_format.md)")
    p.add_argument("--out", required=True, default=argparse.SUPPRESS, help="output folder (checked before the run)")
    p.add_argument("--resume", action="store_true",
                   help="keep the finished chunks of an interrupted sweep in --out and run the rest")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: worker threads, one per --device; ray: one Ray task per chunk")
    p.add_argument("--chunk", type=int, default=None,
                   help=f"samples per batch; default: the config's chunk, else {DEFAULT_CHUNK}")
    p.add_argument("--device", default=None,
                   help="Warp device(s): 'cpu', 'cuda:0', or a comma list, one local worker each (default: every "
                        "CUDA device, else cpu); ray: one device or 'auto' (default: cuda:0 if the task has a GPU)")
    p.add_argument("--workers", type=int, default=1,
                   help="local backend: N workers, one core each (this process and N-1 worker processes; 0: one "
                        "per core; default 1: threads in this process, one per --device); worker i runs on the i-th "
                        "--device, cyclically")
    p.add_argument("--retries", type=int, default=None,
                   help=f"re-runs of a chunk that raised; default: the config's retries, else {DEFAULT_RETRIES}")
    p.add_argument("--ray-address", default=None, help="Ray cluster address; default: start a local instance")
    p.add_argument("--ray-gpus", type=float, default=0.0, help="GPUs per Ray task")
    p.add_argument("--no-report", action="store_true", help="skip the report (PNG plots and influence.csv)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress messages")
    return p


def run(args) -> int:
    from flexwarp.studies.sweep import run_sweep

    res = run_sweep(args.config, args.out, resume=args.resume, backend=args.backend, chunk=args.chunk,
                    devices=args.device, quiet=args.quiet, retries=args.retries, report=not args.no_report,
                    ray_address=args.ray_address, ray_num_gpus=args.ray_gpus, workers=args.workers)
    print(res.summary())
    if not args.no_report:
        print(f"report: {res.out_dir / 'report'}")
    print(f"results: {res.out_dir / 'results.csv'} ({len(res.rows)} rows, units in columns.json; computed "
          f"{len(res.computed_chunks)} chunks, kept {len(res.skipped_chunks)} finished ones)")
    code = 0
    if res.failed:
        print(f"flexwarp sweep: {len(res.failed)} chunk(s) failed: {sorted(res.failed)} (see failures.json); "
              f"rerun: {resume_command(args)}", file=sys.stderr)
        code = 3
    bad = [i for i in res.failed_instances if res.rows[i]["status"] > 0]
    if bad:
        print(f"flexwarp sweep: {len(bad)} instance(s) failed (status > 0 in results.csv): samples "
              f"{bad[:10]}{' ...' if len(bad) > 10 else ''}", file=sys.stderr)
        code = 3
    return code


def resume_command(args) -> str:
    """The exact command that continues this sweep."""
    cmd = ["flexwarp", "sweep", args.config, "--out", args.out, "--resume"]
    for opt in ("backend", "chunk", "device", "workers", "retries", "ray_address", "ray_gpus"):
        v = getattr(args, opt, None)
        if v is not None and not (opt == "backend" and v == "local") and not (opt == "ray_gpus" and v == 0.0) \
                and not (opt == "workers" and v == 1):
            cmd += [f"--{opt.replace('_', '-')}", str(v)]
    cmd += [f"--{f.replace('_', '-')}" for f in ("no_report", "quiet") if getattr(args, f)]
    return shlex.join(cmd)


def interrupted(args) -> str:
    return f"finished chunks are kept in {args.out}; continue with: {resume_command(args)}"
