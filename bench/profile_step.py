"""Per-kernel time of one eager Newton step (synchronised launches), to find what limits a step.

  python bench/profile_step.py --device cuda:0 --model FF10 --batch 65536 --dt 1e-3
"""
import argparse
import collections
import time

import warp as wp

import flexwarp  # noqa: F401
from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cpu")
    p.add_argument("--model", default="FF10")
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--steps", type=int, default=3)
    a = p.parse_args(argv)
    name = a.model
    b, _ = two_link(model="FF" if name.startswith("FF") else name, elements=int(name[2:] or 1) if name.startswith("FF") else 1)
    model, state = b.finalize(batch=a.batch, device=a.device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=a.dt, rho_inf=0.5, use_graphs=False))
    sim.initialize(state)
    sim.step(state)
    wp.synchronize_device(a.device)
    times = collections.defaultdict(float)
    counts = collections.defaultdict(int)
    orig = wp.launch

    def timed(kernel, *args, **kw):
        wp.synchronize_device(a.device)
        t0 = time.perf_counter()
        orig(kernel, *args, **kw)
        wp.synchronize_device(a.device)
        times[kernel.key] += time.perf_counter() - t0
        counts[kernel.key] += 1

    wp.launch = timed
    t0 = time.perf_counter()
    for _ in range(a.steps):
        sim.step(state)
    total = time.perf_counter() - t0
    wp.launch = orig
    print(f"{name} batch {a.batch} dt {a.dt} on {a.device}: {total / a.steps * 1e3:.2f} ms/step (synchronised)")
    for k, v in sorted(times.items(), key=lambda kv: -kv[1]):
        print(f"  {k:32s} {v / a.steps * 1e3:9.3f} ms/step  {counts[k] / a.steps:5.1f} launches/step")


if __name__ == "__main__":
    main()
