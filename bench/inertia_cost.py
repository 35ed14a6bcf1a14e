"""Cost of the consistent beam inertia against the lumped one, per step and per Newton iteration.

For each model and step size: CPU time of the process (time.process_time, robust to other processes sharing the
cores, unlike wall time) per instance-step, fastest of --repeats runs of --steps graph-replayed steps after two
warm-up steps, both inertias alternating; the ratio per iteration divides out the Newton iteration counts (the
consistent inertia's tangents may need more). On a CUDA device wall time with synchronisation is used instead.
Prints a markdown table and writes it to --out (default bench/out/inertia_cost_<device>.md).

  python bench/inertia_cost.py --cases FF5:1e-2,FF10:1e-3 --batches 1,64
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import warp as wp

import flexwarp  # noqa: F401
from flexwarp.io.atomic import write_text
from flexwarp.labels import parse_label
from flexwarp.provenance import device_name, git_commit
from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions

OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")


def timed_run(name, dt, batch, inertia, steps, device):
    lab = parse_label(name)
    b, _ = two_link(model=lab.kinds, elements=lab.elements, inertia=inertia)
    model, state = b.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.5))
    sim.initialize(state)
    sim.step(state)
    sim.step(state)
    wp.synchronize_device(device)
    clock = time.perf_counter if wp.get_device(device).is_cuda else time.process_time
    iters = 0.0
    t0 = clock()
    for _ in range(steps):
        sim.step(state)
        if not wp.get_device(device).is_cuda:
            iters += float(state.newton_iters.numpy().mean())
    wp.synchronize_device(device)
    t = clock() - t0
    if wp.get_device(device).is_cuda:
        iters = float(state.newton_iters.numpy().mean()) * steps
    return t / steps / batch, iters / steps


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--cases", default="FF5:1e-2,FF10:1e-3", help="MODEL:DT list")
    p.add_argument("--batches", default="1,64")
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out")
    a = p.parse_args(argv)
    out = a.out or os.path.join(OUT_DIR, f"inertia_cost_{a.device.replace(':', '')}.md")
    wp.init()
    rows = []
    for case in a.cases.split(","):
        name, dt = case.split(":")
        for batch in [int(x) for x in a.batches.split(",")]:
            best = {}
            for _ in range(a.repeats):
                for inertia in ("lumped", "consistent"):
                    t, it = timed_run(name, float(dt), batch, inertia, a.steps, a.device)
                    if inertia not in best or t < best[inertia][0]:
                        best[inertia] = (t, it)
            (tl, il), (tc, ic) = best["lumped"], best["consistent"]
            rows.append(f"| {name} | {float(dt):g} | {batch} | {tl * 1e6:.1f} | {tc * 1e6:.1f} | {tc / tl:.2f}x | "
                        f"{il:.2f} / {ic:.2f} | {(tc / ic) / (tl / il):.2f}x |")
            print(rows[-1], flush=True)
    clock = "wall (synchronised)" if wp.get_device(a.device).is_cuda else "process CPU time"
    text = (f"### inertia_cost: {device_name(a.device)}, commit {git_commit()}, {time.strftime('%Y-%m-%d %H:%M')}, "
            f"1-min load {os.getloadavg()[0]:.1f}\n\n{clock} per instance-step, fastest of {a.repeats} runs of "
            f"{a.steps} steps (rho_inf 0.5)\n\n| model | h [s] | batch | lumped [us] | consistent [us] | "
            "ratio per step | Newton it/step lumped / consistent | ratio per iteration |\n"
            "|---|---|---|---|---|---|---|---|\n"
            + "\n".join(rows) + "\n")
    print(text)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    write_text(out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
