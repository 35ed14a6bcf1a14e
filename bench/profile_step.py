"""Per-kernel time of eager Newton steps (synchronised launches), to find what limits a step. The first step
(compile/load) runs before the timed ones and is reported apart. Prints a markdown table headed by the device,
commit, batch and settings and writes it to --out (default bench/out/profile_step_<model>_<device>.md). Models are
labels as everywhere (RR, RF5, FR2, FF10; flexwarp.labels).

  python bench/profile_step.py --device cuda:0 --model FF10 --batch 65536 --dt 1e-3
"""
import argparse
import collections
import os
import sys
import time

import warp as wp

import flexwarp  # noqa: F401
from flexwarp.errors import InputError
from flexwarp.io.atomic import check_writable, write_text
from flexwarp.labels import parse_label
from flexwarp.provenance import device_name, git_commit
from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions

OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")


def profile(sim, state, steps, device):
    """Seconds and launches per kernel over `steps` steps (wp.launch wrapped with synchronisation)."""
    times = collections.defaultdict(float)
    counts = collections.defaultdict(int)
    orig = wp.launch

    def timed(kernel, *args, **kw):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        orig(kernel, *args, **kw)
        wp.synchronize_device(device)
        times[kernel.key] += time.perf_counter() - t0
        counts[kernel.key] += 1

    wp.launch = timed
    try:
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step(state)
        total = time.perf_counter() - t0
    finally:
        wp.launch = orig
    return total, times, counts


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu", help="Warp device")
    p.add_argument("--model", default="FF10", help="model label (RR, RF5, FR2, FF10, ...)")
    p.add_argument("--batch", type=int, default=1024, help="instances")
    p.add_argument("--dt", type=float, default=1e-3, help="time step [s]")
    p.add_argument("--steps", type=int, default=3, help="profiled steps after the first")
    p.add_argument("--inertia", default="lumped", choices=("lumped", "consistent"), help="beam inertia")
    p.add_argument("--ncu-range", action="store_true",
                   help="bracket the profiled steps with cuProfilerStart/Stop (for ncu --profile-from-start off)")
    p.add_argument("--out", help="markdown table to write (default bench/out/profile_step_<model>_<device>.md)")
    a = p.parse_args(argv)
    label = parse_label(a.model, "--model")
    tag = f"{label}{'c' if a.inertia == 'consistent' else ''}_{a.device.replace(':', '')}"
    out = a.out or os.path.join(OUT_DIR, f"profile_step_{tag}.md")
    check_writable(out, "--out")
    wp.init()
    b, _ = two_link(model=label.kinds, elements=label.elements, inertia=a.inertia)
    model, state = b.finalize(batch=a.batch, device=a.device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=a.dt, rho_inf=0.5, use_graphs=False))
    t0 = time.perf_counter()
    sim.initialize(state)
    sim.step(state)
    wp.synchronize_device(a.device)
    first = time.perf_counter() - t0
    if a.ncu_range:
        import ctypes

        cuda = ctypes.CDLL("libcuda.so.1")
        with wp.ScopedDevice(a.device):
            cuda.cuProfilerStart()
            total, times, counts = profile(sim, state, a.steps, a.device)
            cuda.cuProfilerStop()
    else:
        total, times, counts = profile(sim, state, a.steps, a.device)
    head = (f"### profile_step: {device_name(a.device)}, commit {git_commit()}, warp {wp.__version__}, "
            f"{time.strftime('%Y-%m-%d')}\n\n"
            f"{label} ({a.inertia} inertia) batch {a.batch}, h = {a.dt:g} s, rho_inf 0.5, eager launches (no graphs), "
            "synchronised; "
            f"first step (compile/load) {first:.2f} s; {a.steps} profiled steps: "
            f"{total / a.steps * 1e3:.2f} ms/step; Newton iterations/step "
            f"{float(state.newton_iters.numpy().mean()):.2f} (last step).\n\n"
            "| kernel | ms/step | launches/step |\n|---|---|---|\n")
    lines = [f"| {k} | {v / a.steps * 1e3:.3f} | {counts[k] / a.steps:.1f} |"
             for k, v in sorted(times.items(), key=lambda kv: -kv[1])]
    print(head + "\n".join(lines))
    write_text(out, head + "\n".join(lines) + "\n")
    print(f"\ntable: {out}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except InputError as e:
        print(f"profile_step: {e}", file=sys.stderr)
        sys.exit(2)
