"""Cold start of the main job: `flexwarp two-link --study` from an empty Warp kernel cache, with the compile time
of every kernel module and the warm rerun beside it.

Runs the study in subprocesses, --repeat times, interleaved: cold with the background compile of
flexwarp.compile_ahead (its default threads), cold without it (FLEXWARP_COMPILE_THREADS=0: every module compiled
on its first launch, as before), and warm (the first cold run's cache). Cold = wp.config.kernel_cache_dir set to a
fresh empty folder. CPU = user + system time of the study process and its threads; wall = the subprocess's; the
1-minute load average is read before each run (the machine is shared: wall times depend on it, CPU times much
less). The runs' outputs (every npz but its timing fields, and the table's non-timing columns) are compared byte
for byte between the runs. A separate process compiles a one-kernel module first (Warp's clang precompiled
header, built on a thread's first CPU compile) and then each study module alone: the compile account.

  python bench/cold_start.py --repeat 3
"""
from __future__ import annotations

import argparse
import glob
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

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
code = main(sys.argv[2:])
print(f"DRIVER wall {time.perf_counter() - t0:.3f}", flush=True)
sys.exit(code)
"""
ACCOUNT = """
import sys, time, importlib
import warp as wp
wp.config.kernel_cache_dir = sys.argv[1]
wp.config.quiet = True
wp.init()
import warp._src.build as build
native = build.build_cpu
spent = []
def timed(*a, **k):
    c = time.thread_time()
    native(*a, **k)
    spent.append(time.thread_time() - c)
build.build_cpu = timed
sys.path.insert(0, sys.argv[2])
for name in ["first_kernel"] + sys.argv[3].split(","):
    importlib.import_module(name)
    c = time.thread_time()
    wp.load_module(wp.get_module(name), device="cpu")
    print(f"ACCOUNT {name} {time.thread_time() - c:.3f} {spent[-1]:.3f}", flush=True)
"""
FIRST_KERNEL = '''import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def first(a: wp.array(dtype=int)):
    a[0] = 1
'''


def run(cache, args, threads=None, pycache=None, source=None):
    """(wall [s], CPU [s], {module: (ms, how)}) of one study subprocess; pycache: a folder for Python's bytecode
    cache (PYTHONPYCACHEPREFIX, PYTHONDONTWRITEBYTECODE unset), else the environment's setting."""
    import resource

    env = dict(os.environ)
    if source is not None:  # another checkout's flexwarp first on the path (its flexwarp/kernels -> ../kernels)
        env["PYTHONPATH"] = os.pathsep.join([source] + [x for x in [env.get("PYTHONPATH")] if x])
    if pycache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = pycache
    if threads is not None:
        env["FLEXWARP_COMPILE_THREADS"] = str(threads)
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", DRIVER, cache, *args], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if p.returncode not in (0, 3):
        sys.exit(f"cold_start: the study failed ({p.returncode}):\n{p.stderr[-2000:]}")
    mods = {}
    for m in LINE.finditer(p.stdout + p.stderr):
        name, _, dev, ms, how = m.groups()
        old = mods.get(name, (0.0, ""))
        mods[name] = (old[0] + float(ms), how if not old[1] else f"{old[1]}/{how}")
    return wall, cpu, mods


def same_results(a, b) -> bool:
    """Every npz of two study folders equal byte for byte but wall_s/warmup_s, and the tables' non-timing columns."""
    fa = sorted(os.path.basename(p) for p in glob.glob(os.path.join(a, "*.npz")))
    if not fa or fa != sorted(os.path.basename(p) for p in glob.glob(os.path.join(b, "*.npz"))):
        return False
    for f in fa:
        with np.load(os.path.join(a, f)) as za, np.load(os.path.join(b, f)) as zb:
            if sorted(za.files) != sorted(zb.files):
                return False
            for k in za.files:
                if k not in ("wall_s", "warmup_s") and (za[k].dtype != zb[k].dtype or za[k].shape != zb[k].shape
                                                        or za[k].tobytes() != zb[k].tobytes()):
                    return False

    def rows(folder):  # h, model, paper, Newton it/step, min tip z, status
        with open(os.path.join(folder, "two_link_table.md")) as f:
            cells = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in f if re.match(r"\| \d", ln)]
        return [[c[0], c[1], c[4], c[6], c[7], c[8]] for c in cells]

    return rows(a) == rows(b)


def account(tmp, modules):
    """[(module, CPU of its load [s], of which native compile [s])] in one fresh process, a one-kernel module first."""
    pkg = os.path.join(tmp, "account")
    os.makedirs(pkg, exist_ok=True)
    with open(os.path.join(pkg, "first_kernel.py"), "w") as f:
        f.write(FIRST_KERNEL)
    p = subprocess.run([sys.executable, "-c", ACCOUNT, os.path.join(tmp, "account_cache"), pkg, ",".join(modules)],
                       capture_output=True, text=True)
    return [(m.group(1), float(m.group(2)), float(m.group(3)))
            for m in re.finditer(r"ACCOUNT (\S+) ([\d.]+) ([\d.]+)", p.stdout)]


def _range(xs):
    return f"{min(xs):.1f}" if max(xs) - min(xs) < 0.05 else f"{min(xs):.1f}-{max(xs):.1f}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=OUT)
    p.add_argument("--study-args", default="--study --quiet", help="arguments of `flexwarp two-link`")
    p.add_argument("--repeat", type=int, default=2, help="rounds of (cold runs, warm run)")
    p.add_argument("--pyc", action="store_true",
                   help="also rounds with Python's bytecode cache filled (as after an ordinary install; this "
                        "environment sets PYTHONDONTWRITEBYTECODE, so every run compiles flexwarp's Python source)")
    p.add_argument("--baseline", metavar="DIR",
                   help="also cold and warm rounds of the flexwarp in DIR (e.g. `git archive <commit>` unpacked, "
                        "with a link DIR/flexwarp/kernels -> ../kernels), for before/after tables")
    p.add_argument("--threads", "--precompile", default="",
                   help="comma list of background compile thread counts of the cold runs (default: "
                        "flexwarp.compile_ahead's default, and 0); entries pN (compiler processes, an older "
                        "experiment) are skipped")
    a = p.parse_args(argv)
    from flexwarp.compile_ahead import default_threads
    from flexwarp.provenance import git_commit

    threads = default_threads()
    counts = [int(x) for x in a.threads.split(",") if x.strip().isdigit()] or [threads, 0]
    kinds = tuple((f"cold, {n} threads" if n else "cold, serial", n) for n in dict.fromkeys(counts + [0]))
    kinds += (("warm", threads),)
    if a.pyc:
        kinds += (("cold, bytecode cached", threads), ("warm, bytecode cached", threads))
    if a.baseline:
        kinds = (("baseline cold", 0),) + kinds + (("baseline warm", 0),)
    rows, res = [], {k: [] for k, _ in kinds}
    with tempfile.TemporaryDirectory() as tmp:
        warm_cache, base_cache, first_dirs, mods = None, None, {}, {}
        pyc = os.path.join(tmp, "pyc") if a.pyc else None
        if pyc:  # fill the bytecode cache
            subprocess.run([sys.executable, "-c", "import flexwarp.cli, flexwarp.studies.two_link, matplotlib.pyplot"],
                           env={k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
                           | {"PYTHONPYCACHEPREFIX": pyc}, check=True, capture_output=True)
        for r in range(a.repeat):
            for i, (kind, n) in enumerate(kinds):
                out_dir = os.path.join(tmp, f"res_{r}_{i}")
                base = kind.startswith("baseline")
                cache = (base_cache if base else warm_cache) if "warm" in kind else os.path.join(tmp, f"k{r}_{i}")
                load = os.getloadavg()[0]
                wall, cpu, m = run(cache, ["two-link", *a.study_args.split(), "--out-dir", out_dir], n,
                                   pyc if "bytecode" in kind else None, a.baseline if base else None)
                if base:
                    base_cache = base_cache or cache
                else:
                    warm_cache = warm_cache or cache
                first_dirs.setdefault(kind, out_dir)
                mods.setdefault(kind, m)
                res[kind].append((wall, cpu, load))
                rows.append(f"| {kind} | {r + 1} | {load:.2f} | {wall:.1f} | {cpu:.1f} | "
                            f"{sum(1 for v in m.values() if 'compiled' in v[1])} |")
        same = all(same_results(first_dirs["cold, serial"], d) for d in first_dirs.values())
        acc = account(tmp, [n for n in mods["cold, serial"] if n.startswith("flexwarp.")])
    loads = [x[2] for v in res.values() for x in v]
    summary = "; ".join(f"{k}: {_range([x[0] for x in v])} s wall, {_range([x[1] for x in v])} s CPU"
                        for k, v in res.items())
    text = (f"### cold_start: `flexwarp two-link {a.study_args}`, commit {git_commit()}, {os.cpu_count()} cores, "
            f"1-min load {min(loads):.2f}-{max(loads):.2f}, {time.strftime('%Y-%m-%d %H:%M')}\n\n"
            f"{summary}. Results of all runs identical: {'yes' if same else 'NO'}.\n\n"
            "| run | round | 1-min load | wall [s] | CPU [s] | modules compiled |\n|---|---|---|---|---|---|\n"
            + "\n".join(rows) + "\n\nModule loads of the serial cold run (Warp's report, wall) and the compile "
            "account (one fresh process, one thread: a one-kernel module first, which builds the precompiled "
            "header, then each module alone; CPU of the load, of which the native compile):\n\n"
            "| module | serial cold load [s] | alone: load CPU [s] | of which native [s] |\n|---|---|---|---|\n"
            + "\n".join(f"| {name} | {mods['cold, serial'].get(name, (float('nan'),))[0] / 1e3:.2f} | {c:.2f} | "
                        f"{nat:.2f} |" for name, c, nat in acc) + "\n")
    print(text)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        f.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
