"""Cost of the consistent beam inertia against the lumped one, per step and per Newton iteration.

For each model and step size: CPU time of the process (time.process_time, robust to other processes sharing the
cores, unlike wall time) per instance-step, fastest of --repeats runs of --steps graph-replayed steps after two
warm-up steps, the lumped inertia and the consistent one with each iteration-matrix tangent (SolverOptions.
inertia_tangent, --tangents: "exact" and "mass_gyro") alternating; the ratio per iteration divides out the
Newton iteration counts (the "mass_gyro" tangent may need more). "max diff": the largest difference of the final
node positions and velocities of a tangent from the first one's, relative to the largest value. On a CUDA device
wall time with synchronisation is used instead. Prints a markdown table and writes it to --out (default
bench/out/inertia_cost_<device>.md).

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


def timed_run(name, dt, batch, inertia, steps, device, tangent="exact"):
    """(time per instance-step, Newton iterations per step, final (node positions, velocities) as NumPy)."""
    lab = parse_label(name)
    b, _ = two_link(model=lab.kinds, elements=lab.elements, inertia=inertia)
    model, state = b.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.5, inertia_tangent=tangent))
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
    return t / steps / batch, iters / steps, (state.pose.numpy()[:, :, :3, 3], state.v.numpy())


def state_difference(s, ref):
    """Largest position and velocity difference, each relative to the largest reference value."""
    return max(float(abs(x - y).max() / max(abs(y).max(), 1e-300)) for x, y in zip(s, ref))


def _header(tangents):
    cols = ["model", "h [s]", "batch", "lumped [us]"] + [f"{t} [us]" for t in tangents]
    cols += [f"ratio {t}" for t in tangents] + ["Newton it/step lumped / " + " / ".join(tangents)]
    cols += [f"ratio per iteration {t}" for t in tangents] + [f"max diff {t}" for t in tangents[1:]]
    return "| " + " | ".join(cols) + " |\n" + "|---" * len(cols) + "|\n"


def _row(name, dt, batch, best, tangents):
    tl, il, _ = best["lumped"]
    ref = best[tangents[0]][2]
    cells = [name, f"{float(dt):g}", str(batch), f"{tl * 1e6:.1f}"]
    cells += [f"{best[t][0] * 1e6:.1f}" for t in tangents] + [f"{best[t][0] / tl:.2f}x" for t in tangents]
    cells += [f"{il:.2f} / " + " / ".join(f"{best[t][1]:.2f}" for t in tangents)]
    cells += [f"{(best[t][0] / best[t][1]) / (tl / il):.2f}x" for t in tangents]
    cells += [f"{state_difference(best[t][2], ref):.1e}" for t in tangents[1:]]
    return "| " + " | ".join(cells) + " |"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--cases", default="FF5:1e-2,FF10:1e-3", help="MODEL:DT list")
    p.add_argument("--batches", default="1,64")
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--tangents", default="exact,mass_gyro",
                   help="SolverOptions.inertia_tangent values (the first: reference of max diff)")
    p.add_argument("--out")
    a = p.parse_args(argv)
    out = a.out or os.path.join(OUT_DIR, f"inertia_cost_{a.device.replace(':', '')}.md")
    tangents = a.tangents.split(",")
    wp.init()
    rows = []
    for case in a.cases.split(","):
        name, dt = case.split(":")
        for batch in [int(x) for x in a.batches.split(",")]:
            best = {}
            for _ in range(a.repeats):
                for key in ["lumped"] + tangents:
                    inertia, tangent = ("lumped", "exact") if key == "lumped" else ("consistent", key)
                    res = timed_run(name, float(dt), batch, inertia, a.steps, a.device, tangent)
                    if key not in best or res[0] < best[key][0]:
                        best[key] = res
            rows.append(_row(name, dt, batch, best, tangents))
            print(rows[-1], flush=True)
    clock = "wall (synchronised)" if wp.get_device(a.device).is_cuda else "process CPU time"
    text = (f"### inertia_cost: {device_name(a.device)}, commit {git_commit()}, {time.strftime('%Y-%m-%d %H:%M')}, "
            f"1-min load {os.getloadavg()[0]:.1f}\n\n{clock} per instance-step, fastest of {a.repeats} runs of "
            f"{a.steps} steps (rho_inf 0.5); consistent inertia with inertia_tangent = {', '.join(tangents)}\n\n"
            + _header(tangents) + "\n".join(rows) + "\n")
    print(text)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    write_text(out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
