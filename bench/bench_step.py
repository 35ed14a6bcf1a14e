"""End-to-end step throughput of the two-link arm: instance-steps per second against batch size.

Prints a markdown table headed by the device, commit, batch sizes and settings, and writes it to --out (default
bench/out/bench_step_<device>.md). Compile/capture time (the warm-up steps) is reported apart from the steady-state
time. --check compares the final tip of every instance with a CPU single-instance run of the same model (the device
results must agree to 1e-9). Models are labels as everywhere (RR, RF5, FR2, FF10; flexwarp.labels).

  python bench/bench_step.py --device cpu --models RR,FF,FF10 --dt 1e-3,1e-2 --batches 1,64,1024 --steps 50
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import warp as wp

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp.errors import InputError
from flexwarp.io.atomic import check_writable, savefig, write_text
from flexwarp.labels import parse_label
from flexwarp.provenance import device_name, git_commit
from flexwarp.scenes import tip_positions, two_link
from flexwarp.solver import SolverOptions, make_solver

OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")
WARM_STEPS = 2  # eager step (compile/load) + graph capture, then a replay


def arrays_bytes(*objs):
    total = 0
    for o in objs:
        for v in vars(o).values():
            if isinstance(v, wp.array):
                total += getattr(v, "storage", v).capacity
            elif isinstance(v, dict):
                total += sum(getattr(a, "storage", a).capacity for a in v.values() if isinstance(a, wp.array))
    return total


def build(name, batch, device, inertia="lumped"):
    label = parse_label(name, "--models")
    b, hd = two_link(model=label.kinds, elements=label.elements, inertia=inertia)
    model, state = b.finalize(batch=batch, device=device)
    return model, state, hd


def run_case(name, dt, batch, steps, device, rho_inf, inertia="lumped", coordinates="nodal"):
    model, state, hd = build(name, batch, device, inertia)
    sim = make_solver(model, SolverOptions(dt=dt, rho_inf=rho_inf, coordinates=coordinates))
    t0 = time.perf_counter()
    sim.initialize(state)
    for _ in range(WARM_STEPS):
        sim.step(state)
    wp.synchronize_device(device)
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(state)
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    ok = int((state.status.numpy() == 0).sum())
    mem = arrays_bytes(model, state, getattr(sim, "ws", sim)) / batch  # JointCoordinates: its own arrays
    return dict(model=name, inertia=inertia, elements=parse_label(name).elements, dt=dt, batch=batch, steps=steps,
                wall=wall, warm=warm, rate=batch * steps / wall, us_step=wall / steps * 1e6,
                iters=float(state.newton_iters.numpy().mean()), ok=ok, mem_kb=mem / 1024,
                tip=tip_positions(state, hd), total_steps=steps + WARM_STEPS)


def cpu_reference(name, dt, n_steps, rho_inf, inertia="lumped", coordinates="nodal"):
    model, state, hd = build(name, 1, "cpu", inertia)
    sim = make_solver(model, SolverOptions(dt=dt, rho_inf=rho_inf, coordinates=coordinates))
    sim.initialize(state)
    for _ in range(n_steps):
        sim.step(state)
    return tip_positions(state, hd)[0]


def header(a, devname):
    return (f"### bench_step: {devname}, commit {git_commit()}, warp {wp.__version__}, {time.strftime('%Y-%m-%d')}\n\n"
            f"two-link arm, models {a.models}, h {a.dt} s, batches {a.batches}, rho_inf {a.rho_inf}, {a.steps} timed "
            f"steps after {WARM_STEPS} warm-up steps (first = compile/load + graph capture), float64, "
            f"{a.coordinates} coordinates"
            f"{inertia_note(a)}.\n\n"
            "| model | dt [s] | batch | instance-steps/s | us/step | warm-up [s] | Newton it | ok | "
            "mem/instance [KiB] | max |tip - CPU| [m] |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")


def inertia_note(a):
    return "" if a.inertia == "lumped" else f"; inertia {a.inertia} (the model column says which)"


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu", help="Warp device")
    p.add_argument("--models", default="RR,FF,FF10", help="comma-separated model labels (RR, RF5, FR2, FF10, ...)")
    p.add_argument("--dt", default="1e-3,1e-2", help="comma-separated time steps [s]")
    p.add_argument("--batches", default="1,16,256,1024", help="comma-separated batch sizes")
    p.add_argument("--steps", type=int, default=20, help="timed steps per case")
    p.add_argument("--rho-inf", type=float, default=0.5, help="spectral radius at infinite frequency")
    p.add_argument("--inertia", default="lumped", help="comma-separated: lumped, consistent")
    p.add_argument("--coordinates", choices=("nodal", "joint"), default="nodal",
                   help="SolverOptions.coordinates (joint: rigid models only, e.g. RR)")
    p.add_argument("--check", action="store_true", help="compare the tips with a CPU single-instance run")
    p.add_argument("--out", help="markdown table to write (default bench/out/bench_step_<device>.md)")
    p.add_argument("--time-budget", type=float, default=1e9, help="stop starting new cases after this many s")
    p.add_argument("--chart", help="log-log PNG of time per instance-step against elements per link, one line per "
                   "batch")
    a = p.parse_args(argv)
    for name in a.models.split(","):
        parse_label(name, "--models")
    a.out = a.out or os.path.join(OUT_DIR, f"bench_step_{a.device.replace(':', '')}.md")
    check_writable(a.out, "--out")
    if a.chart:
        check_writable(a.chart, "--chart")
    return a


def main(argv=None):
    a = parse_args(argv)
    wp.init()
    devname = device_name(a.device)
    head = header(a, devname)
    print(head, end="", flush=True)
    lines, refs, start, results = [], {}, time.perf_counter(), []
    for name in a.models.split(","):
        for dt, inertia, batch in cases(a):
            if time.perf_counter() - start > a.time_budget:
                break
            r = run_case(name, dt, batch, a.steps, a.device, a.rho_inf, inertia, a.coordinates)
            err = "-"
            if a.check:
                key = (name, dt, inertia)
                if key not in refs:
                    refs[key] = cpu_reference(name, dt, r["total_steps"], a.rho_inf, inertia, a.coordinates)
                err = f"{np.abs(r['tip'] - refs[key]).max():.1e}"
            label = name if inertia == "lumped" else f"{name} c"
            line = (f"| {label} | {dt:g} | {batch} | {r['rate']:.4g} | {r['us_step']:.1f} | {r['warm']:.2f} | "
                    f"{r['iters']:.2f} | {r['ok']}/{batch} | {r['mem_kb']:.1f} | {err} |")
            print(line, flush=True)
            lines.append(line)
            results.append(r)
    write_text(a.out, head + "\n".join(lines) + "\n")
    print(f"\ntable: {a.out}")
    if a.chart:
        growth_chart(results, a.chart, devname)
    return 0


def cases(a):
    """(dt, inertia, batch) of one model, in the order run."""
    return [(float(dt), inertia, int(batch)) for dt in a.dt.split(",") for inertia in a.inertia.split(",")
            for batch in a.batches.split(",")]


def growth_chart(results, path, devname):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for dt in sorted({r["dt"] for r in results}):
        for batch in sorted({r["batch"] for r in results}):
            pts = sorted((r["elements"], 1e6 / r["rate"]) for r in results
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
    savefig(fig, path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except InputError as e:
        print(f"bench_step: {e}", file=sys.stderr)
        sys.exit(2)
