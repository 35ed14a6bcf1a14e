"""Sweep throughput against worker processes (`flexwarp sweep --workers N`): the same sweep run with 1, 2, ... worker
processes into fresh folders; every run's results.csv must equal the one-worker run's byte for byte.

Prints a markdown table headed by the machine, commit and settings and writes it to --out (default
bench/out/sweep_workers.md). Wall = the whole run_sweep call (process start, Warp load, every chunk, results files;
report skipped) with a warm kernel cache (a one-step run first compiles every module). "1 (threads)" is the
in-process backend (workers = 1), the baseline of the speed-up.

  python bench/bench_sweep_workers.py --workers 1,2 --samples 64 --chunk 8 --model FF2 --t-end 1
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp.io.atomic import write_text
from flexwarp.labels import parse_label
from flexwarp.provenance import device_name, git_commit
from flexwarp.studies.sweep import run_sweep

OUT = Path(__file__).resolve().parent / "out" / "sweep_workers.md"


def config(a) -> dict:
    label = parse_label(a.model, "--model")
    return dict(samples=a.samples, seed=1, sampler="lhs", dt=a.dt, t_end=a.t_end, rho_inf=0.5, chunk=a.chunk,
                base=dict(model=label.kinds, elements=max(label.elements, 1), wall=0.0015),
                params=dict(d_outer=dict(dist="uniform", low=0.02, high=0.04),
                            E=dict(dist="normal", mean=68.9e9, std=2e9, low=60e9),
                            payload=dict(dist="lognormal", median=0.5, sigma=0.3)))


def cpu_topology() -> str:
    """Logical CPUs, the ones this process may use, physical cores (distinct (package, core id) in /proc/cpuinfo)
    and the cgroup CPU quota, where the OS tells them: what bounds N workers on a host."""
    parts = [f"{os.cpu_count()} logical CPUs"]
    if hasattr(os, "sched_getaffinity"):
        parts.append(f"{len(os.sched_getaffinity(0))} usable")
    try:
        cores, pkg = set(), "0"
        for line in open("/proc/cpuinfo"):
            key, _, val = line.partition(":")
            if key.strip() == "physical id":
                pkg = val.strip()
            elif key.strip() == "core id":
                cores.add((pkg, val.strip()))
        if cores:
            parts.append(f"{len(cores)} physical cores")
    except OSError:
        pass
    try:
        quota, period = open("/sys/fs/cgroup/cpu.max").read().split()[:2]
        parts.append("no cgroup CPU quota" if quota == "max" else f"cgroup quota {int(quota) / int(period):g} CPUs")
    except (OSError, ValueError):
        pass
    return ", ".join(parts)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", default="1,2", help="comma list of worker counts (1 = in-process threads)")
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--chunk", type=int, default=8)
    p.add_argument("--model", default="FF2")
    p.add_argument("--dt", type=float, default=1e-2)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--repeats", type=int, default=1, help="runs per worker count (the fastest counts)")
    p.add_argument("--out", default=str(OUT))
    a = p.parse_args(argv)
    cfg = config(a)
    counts = [int(s) for s in a.workers.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        warm = dict(cfg, samples=1, chunk=1, t_end=cfg["dt"])
        run_sweep(warm, Path(tmp) / "warm", quiet=True, report=False, devices="cpu")  # compile every module
        rows, ref, base = [], None, None
        for n in counts:
            walls = []
            for r in range(a.repeats):
                out = Path(tmp) / f"w{n}_{r}"
                load = os.getloadavg()[0]
                t0 = time.perf_counter()
                res = run_sweep(cfg, out, quiet=True, report=False, devices="cpu", workers=n)
                walls.append((time.perf_counter() - t0, load))
                data = (out / "results.csv").read_bytes()
                ref = ref if ref is not None else data
                same = data == ref
                assert res.ok and same, f"workers {n}: results differ from the first run"
            wall, load = min(walls)
            base = base or wall
            isteps = a.samples * round(a.t_end / a.dt)
            rows.append(f"| {n}{' (threads)' if n == 1 else ''} | {wall:.2f} | {isteps / wall:.4g} | "
                        f"{base / wall:.2f}x | {base / wall / n:.2f} | {load:.2f} | identical |")
    head = (f"### sweep workers: {device_name('cpu')}, {cpu_topology()}, commit {git_commit()}, "
            f"{time.strftime('%Y-%m-%d')}\n\n{a.samples} samples of {a.model} (h = {a.dt:g} s, t_end = {a.t_end:g} s, "
            f"chunk {a.chunk}), fastest of {a.repeats}; load = 1-min load average when the run started.\n\n"
            "| workers | wall [s] | instance-steps/s | speed-up | per worker | load | results.csv vs first |\n"
            "|---|---|---|---|---|---|---|\n")
    text = head + "\n".join(rows) + "\n"
    print(text)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    write_text(a.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
