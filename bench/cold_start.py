"""Cold start of the main job: `flexwarp two-link --study` from an empty Warp kernel cache, with the load/compile
time of every kernel module (Warp's own module-load report) and the warm rerun beside it.

Runs the study twice in subprocesses with wp.config.kernel_cache_dir pointing to a fresh temporary folder: cold
(every module compiled) and warm (every module loaded from that cache). Prints a markdown table headed by the
machine, commit and load average and writes it to --out (default bench/out/cold_start.md).

  python bench/cold_start.py
"""
from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "out", "cold_start.md")
# Warp: "Module flexwarp.kernels.nodes 1a2b3c4 load on device 'cpu' took 1234.56 ms  (compiled)"
LINE = re.compile(r"Module (\S+) (\w+) load on device '([^']+)' took ([\d.]+) ms\s*\((\w+)\)")
DRIVER = """
import sys, time
t0 = time.perf_counter()
import warp as wp
wp.config.kernel_cache_dir = sys.argv[1]
wp.config.quiet = False
import flexwarp.runtime
wp.config.log_level = wp.LOG_INFO  # Warp's per-module "load ... took ... ms (compiled)" lines
flexwarp.runtime.init_warp = lambda show_warnings=None: wp.init()  # keep Warp's module-load lines
from flexwarp.cli import main
if sys.argv[2] != "-1":  # compile the kernel modules named in argv[3] first, in that many threads (0: serially)
    import importlib
    names = sys.argv[3].split(",")
    for name in names:
        importlib.import_module(name)
    from warp._src.context import user_modules
    t1 = time.perf_counter()
    if sys.argv[2].startswith("p"):  # one compiler process per module, N at a time, then load them here
        import subprocess
        code = ("import sys, warp as wp, importlib; wp.config.kernel_cache_dir = sys.argv[1]; wp.config.quiet = True; "
                "importlib.import_module(sys.argv[2]); wp.load_module(sys.argv[2], device='cpu')")
        todo, running = list(names), []
        while todo or running:
            while todo and len(running) < int(sys.argv[2][1:]):
                running.append(subprocess.Popen([sys.executable, "-c", code, sys.argv[1], todo.pop(0)]))
            running[0].wait()
            running.pop(0)
        wp.force_load(device="cpu", modules=[user_modules[n] for n in names], max_workers=0)
    else:
        wp.force_load(device="cpu", modules=[user_modules[n] for n in names], max_workers=int(sys.argv[2]))
    print(f"DRIVER precompile {time.perf_counter() - t1:.3f}", flush=True)
code = main(sys.argv[4:])
print(f"DRIVER wall {time.perf_counter() - t0:.3f}", flush=True)
sys.exit(code)
"""


def run(cache, args, precompile=-1, modules=()):
    import resource

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", DRIVER, cache, str(precompile), ",".join(modules) or "-", *args],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    run.cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)  # CPU seconds of the study process (+kids)
    if p.returncode not in (0, 3):
        sys.exit(f"cold_start: the study failed ({p.returncode}):\n{p.stderr[-2000:]}")
    mods = collections.OrderedDict()
    for m in LINE.finditer(p.stdout + p.stderr):
        name, _, dev, ms, how = m.groups()
        d = mods.setdefault((name, dev), dict(ms=0.0, how=set(), n=0))
        d["ms"] += float(ms)
        d["how"].add(how)
        d["n"] += 1
    pre = re.search(r"DRIVER precompile ([\d.]+)", p.stdout)
    return wall, mods, float(pre.group(1)) if pre else None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=OUT)
    p.add_argument("--study-args", default="--study --quiet", help="arguments of `flexwarp two-link`")
    p.add_argument("--precompile", default="",
                   help="comma list of thread counts (pN: N compiler processes): also cold runs that first compile "
                        "the modules the plain cold run used (wp.force_load(max_workers=N))")
    a = p.parse_args(argv)
    from flexwarp.provenance import git_commit

    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        args = ["two-link", *a.study_args.split(), "--out-dir", os.path.join(tmp, "res")]
        cache = os.path.join(tmp, "kernels")
        cold, mods, _ = run(cache, args)
        cold_cpu = run.cpu
        warm_args = ["two-link", *a.study_args.split(), "--out-dir", os.path.join(tmp, "res2")]
        warm, wmods, _ = run(cache, warm_args)
        warm_cpu = run.cpu
        pre_lines = []
        for n in [x.strip() for x in a.precompile.split(",") if x.strip()]:
            c2 = os.path.join(tmp, f"kernels{n}")
            w, m, t = run(c2, ["two-link", *a.study_args.split(), "--out-dir", os.path.join(tmp, f"res{n}p")], n,
                          [name for name, dev in mods if dev == "cpu"])
            how = f"{n[1:]} compiler processes" if n.startswith("p") else f"{n} threads (0 = serial)"
            hows = "/".join(sorted({h for d in m.values() for h in d["how"]}))
            pre_lines.append(f"| precompile, {how} | {w:.1f} | {run.cpu:.1f} | {t:.1f} | {len(m)} ({hows} in the main "
                             "process) |")
    total = sum(d["ms"] for d in mods.values()) / 1e3
    rows = [f"| {name} | {dev} | {d['ms'] / 1e3:.2f} | {'/'.join(sorted(d['how']))} | "
            f"{wmods.get((name, dev), {}).get('ms', float('nan')) / 1e3:.3f} |"
            for (name, dev), d in sorted(mods.items(), key=lambda kv: -kv[1]["ms"])]
    text = (f"### cold_start: `flexwarp two-link {a.study_args}`, commit {git_commit()}, {os.cpu_count()} cores, "
            f"1-min load {load:.2f}, {time.strftime('%Y-%m-%d %H:%M')}\n\n"
            f"Cold (empty kernel cache): {cold:.1f} s wall ({cold_cpu:.1f} s CPU), of which {total:.1f} s module "
            "compile+load "
            f"({len(mods)} modules); warm (same cache): {warm:.1f} s wall ({warm_cpu:.1f} s CPU), "
            f"{sum(d['ms'] for d in wmods.values()) / 1e3:.2f} s module load.\n\n"
            "| module | device | cold compile+load [s] | how | warm load [s] |\n|---|---|---|---|---|\n"
            + "\n".join(rows) + "\n")
    if pre_lines:
        text += ("\nCold runs that first compile the same modules in N threads (wp.force_load(max_workers=N)):\n\n"
                 "| run | wall [s] | CPU [s] | of which precompile [s] | modules |\n|---|---|---|---|---|\n"
                 f"| plain (modules compiled on first use) | {cold:.1f} | {cold_cpu:.1f} | - | {len(mods)} |\n"
                 + "\n".join(pre_lines) + "\n")
    print(text)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        f.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
