"""End-to-end step throughput of the two-link arm: instance-steps per second against batch size.

Prints a markdown table (device, commit, settings) and appends it to --record (default bench/RESULTS.md).
Compile/capture time (first step) is reported apart from the steady-state time. --check compares the final tip
of every instance with a CPU single-instance run of the same model (the device results must agree to 1e-9).

  python bench/bench_step.py --device cpu --models RR,FF,FF10 --dt 1e-3,1e-2 --batches 1,64,1024 --steps 50
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

import numpy as np
import warp as wp

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp.scenes import tip_positions, two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions


def commit():
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=here,
                              timeout=5).stdout.strip() or os.environ.get("FLEXWARP_COMMIT", "unknown")
    except Exception:
        return os.environ.get("FLEXWARP_COMMIT", "unknown")


def parse_model(name):
    if name in ("RR", "RF", "FR"):
        return name, 1
    return "FF", int(name[2:] or 1)


def arrays_bytes(*objs):
    total = 0
    for o in objs:
        for v in vars(o).values():
            if isinstance(v, wp.array):
                total += getattr(v, "storage", v).capacity
            elif isinstance(v, dict):
                total += sum(getattr(a, 'storage', a).capacity for a in v.values() if isinstance(a, wp.array))
    return total


def run_case(name, dt, batch, steps, device, warm_steps=2):
    model_name, ne = parse_model(name)
    b, hd = two_link(model=model_name, elements=ne)
    model, state = b.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.5))
    t0 = time.perf_counter()
    sim.initialize(state)
    for _ in range(warm_steps):  # eager step (compile/load) + capture, then a replay
        sim.step(state)
    wp.synchronize_device(device)
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(state)
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    ok = int((state.status.numpy() == 0).sum())
    mem = arrays_bytes(model, state, sim.ws) / batch
    return dict(model=name, dt=dt, batch=batch, steps=steps, wall=wall, warm=warm, rate=batch * steps / wall,
                us_step=wall / steps * 1e6, iters=float(state.newton_iters.numpy().mean()), ok=ok,
                mem_kb=mem / 1024, tip=tip_positions(state, hd), total_steps=steps + warm_steps)


def cpu_reference(name, dt, n_steps):
    model_name, ne = parse_model(name)
    b, hd = two_link(model=model_name, elements=ne)
    model, state = b.finalize(batch=1, device="cpu")
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.5))
    sim.initialize(state)
    for _ in range(n_steps):
        sim.step(state)
    return tip_positions(state, hd)[0]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--models", default="RR,FF,FF10")
    p.add_argument("--dt", default="1e-3,1e-2")
    p.add_argument("--batches", default="1,16,256,1024")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--check", action="store_true")
    p.add_argument("--record", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "RESULTS.md"))
    p.add_argument("--time-budget", type=float, default=1e9, help="stop starting new cases after this many s")
    p.add_argument("--chart", help="log-log PNG of time per instance-step against elements per link, one line per batch")
    a = p.parse_args(argv)
    wp.init()
    dev = wp.get_device(a.device)
    devname = dev.name if dev.is_cuda else f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"
    head = (f"\n### bench_step: {devname}, commit {commit()}, warp {wp.__version__}, {time.strftime('%Y-%m-%d')}\n\n"
            f"two-link arm, rho_inf 0.5, {a.steps} timed steps after 2 warm-up steps (first = compile/load + "
            f"graph capture), float64.\n\n"
            "| model | dt [s] | batch | instance-steps/s | us/step | warm-up [s] | Newton it | ok | mem/instance [KiB] | max |tip - CPU| [m] |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    print(head, end="", flush=True)
    lines, refs, start, results = [], {}, time.perf_counter(), []
    for name in a.models.split(","):
        for dt in [float(x) for x in a.dt.split(",")]:
            for batch in [int(x) for x in a.batches.split(",")]:
                if time.perf_counter() - start > a.time_budget:
                    break
                r = run_case(name, dt, batch, a.steps, a.device)
                err = "-"
                if a.check:
                    key = (name, dt)
                    if key not in refs:
                        refs[key] = cpu_reference(name, dt, r["total_steps"])
                    err = f"{np.abs(r['tip'] - refs[key]).max():.1e}"
                line = (f"| {name} | {dt:g} | {batch} | {r['rate']:.4g} | {r['us_step']:.1f} | {r['warm']:.2f} | "
                        f"{r['iters']:.2f} | {r['ok']}/{batch} | {r['mem_kb']:.1f} | {err} |")
                print(line, flush=True)
                lines.append(line)
                results.append(r)
    if a.record:
        with open(a.record, "a") as f:
            f.write(head + "\n".join(lines) + "\n")
    if a.chart:
        growth_chart(results, a.chart, devname)
    return 0


def growth_chart(results, path, devname):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for dt in sorted({r["dt"] for r in results}):
        for batch in sorted({r["batch"] for r in results}):
            pts = sorted((parse_model(r["model"])[1], 1e6 / r["rate"]) for r in results
                         if r["batch"] == batch and r["dt"] == dt and r["model"].startswith("FF"))
            if len(pts) > 1:
                x, y = zip(*pts)
                ax.loglog(x, y, "o-", label=f"batch {batch}, h = {dt:g}")
    ax.set_xlabel("elements per link")
    ax.set_ylabel("time per instance-step [us]")
    ax.set_title(f"FF growth on {devname}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
