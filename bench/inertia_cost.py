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
  python bench/inertia_cost.py --robust FF2,FF5,FF10   # pass/fail of both tangents on the step grid of
                                                       # bench/stability.py case 6 (flexwarp.verify.largest_step)
  python bench/inertia_cost.py --agreement             # whole 2 pi s runs of --cases against a run converged to
                                                       # 1e-14: largest state differences, Newton iterations
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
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


def trajectory(name, dt, tangent, device, **opts):
    """The benchmark run to 2 pi s (batch 1): node positions and velocities of every step, Newton iterations."""
    lab = parse_label(name)
    b, _ = two_link(model=lab.kinds, elements=lab.elements, inertia="consistent")
    model, state = b.finalize(batch=1, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.5, inertia_tangent=tangent, **opts))
    sim.initialize(state)
    pos, vel, its = [], [], []
    for _ in range(int(round(2 * 3.141592653589793 / dt))):
        sim.step(state)
        pos.append(state.pose.numpy()[0, :, :3, 3].copy())
        vel.append(state.v.numpy()[0].copy())
        its.append(int(state.newton_iters.numpy()[0]))
    assert int(state.status.numpy()[0]) == 0, (name, dt, tangent)
    return np.array(pos), np.array(vel), np.array(its)


def agreement(cases, tangents, device):
    """Markdown rows: per case and tangent, the largest position / velocity difference over the whole run from the
    run converged to atol = rtol = 1e-14 (relative to the largest |position| / |velocity| of the run) and from the
    first tangent's run, and the Newton iterations per step (mean, max)."""
    rows = []
    for case in cases:
        name, dt = case.split(":")
        p_ref, v_ref, _ = trajectory(name, float(dt), tangents[0], device, atol=1e-14, rtol=1e-14, max_iter=60)
        runs = {t: trajectory(name, float(dt), t, device) for t in tangents}
        for t in tangents:
            p, v, it = runs[t]
            p0, v0, _ = runs[tangents[0]]
            cells = [name, f"{float(dt):g}", t, f"{abs(p - p_ref).max() / abs(p_ref).max():.1e}",
                     f"{abs(v - v_ref).max() / abs(v_ref).max():.1e}", f"{abs(p - p0).max() / abs(p_ref).max():.1e}",
                     f"{abs(v - v0).max() / abs(v_ref).max():.1e}", f"{it.mean():.3f} / {it.max()}"]
            rows.append("| " + " | ".join(cells) + " |")
            print(rows[-1], flush=True)
    head = ("| model | h [s] | inertia_tangent | pos. diff vs converged | vel. diff vs converged | "
            f"pos. diff vs {tangents[0]} | vel. diff vs {tangents[0]} | Newton it/step mean / max |")
    return head + "\n" + "|---" * 8 + "|\n" + "\n".join(rows) + "\n"


def robustness(models, rhos, tangents, device, h_max=0.5, h_min=0.01, scan=2 ** 0.5):
    """Runs flexwarp.verify.largest_step.passes (the two-link benchmark to 2 pi s, every step converged, tip bounded)
    with each inertia_tangent on every step of its scan grid h_max / sqrt(2)^k >= h_min; returns markdown rows: the
    largest passing step below which every grid step passes, and the failing grid steps."""
    import functools

    from flexwarp.verify import largest_step as ls

    grid = []
    h = h_max
    while h >= h_min * (1 - 1e-12):
        grid.append(h)
        h /= scan
    rows = []
    for name in models:
        m, n = ls.lab_split(name)
        for rho in rhos:
            cells = []
            for t in tangents:
                ls.SolverOptions = functools.partial(SolverOptions, inertia_tangent=t)  # passes() builds its options
                assert ls.SolverOptions(dt=0.1).inertia_tangent == t
                try:
                    res = [ls.passes(m, n, hh, rho, inertia="consistent", device=device) for hh in grid]
                finally:
                    ls.SolverOptions = SolverOptions
                fails = [hh for hh, (ok, _) in zip(grid, res) if not ok]
                below = [hh for i, hh in enumerate(grid) if all(ok for ok, _ in res[i:])]
                cells.append(f"{below[0]:.3g}" if below else "-")
                cells.append(f"{len(fails)}")
            rows.append(f"| {name} | {rho:g} | " + " | ".join(cells) + " |")
            print(rows[-1], flush=True)
    head = "| model | rho_inf | " + " | ".join(f"{t}: all pass below [s] | {t}: failing steps" for t in tangents)
    return (head + " |\n" + "|---" * (2 + 2 * len(tangents)) + "|\n" + "\n".join(rows) + "\n",
            f"{len(grid)} steps h = {h_max:g} / sqrt(2)^k down to {grid[-1]:.3g} s")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--cases", default="FF5:1e-2,FF10:1e-3", help="MODEL:DT list")
    p.add_argument("--batches", default="1,64")
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--tangents", default="exact,mass_gyro",
                   help="SolverOptions.inertia_tangent values (the first: reference of max diff)")
    p.add_argument("--robust", default="", help="models (FF2,FF5,...): robustness table instead of timing")
    p.add_argument("--rhos", default="0,0.5,0.9", help="rho_inf values of --robust")
    p.add_argument("--agreement", action="store_true", help="whole-run differences of the tangents (see above)")
    p.add_argument("--out")
    a = p.parse_args(argv)
    out = a.out or os.path.join(OUT_DIR, f"inertia_cost_{a.device.replace(':', '')}.md")
    tangents = a.tangents.split(",")
    wp.init()
    if a.agreement:
        text = (f"### inertia_cost --agreement: {device_name(a.device)}, commit {git_commit()}, "
                f"{time.strftime('%Y-%m-%d %H:%M')}\n\nconsistent inertia, two-link benchmark to 2 pi s, rho_inf 0.5, "
                "atol 1e-10, rtol 1e-8 (converged run: 1e-14)\n\n" + agreement(a.cases.split(","), tangents, a.device))
        print(text)
        os.makedirs(os.path.dirname(out), exist_ok=True)
        write_text(out, text)
        return 0
    if a.robust:
        table, grid = robustness(a.robust.split(","), [float(r) for r in a.rhos.split(",")], tangents, a.device)
        text = (f"### inertia_cost --robust: {device_name(a.device)}, commit {git_commit()}, "
                f"{time.strftime('%Y-%m-%d %H:%M')}, 1-min load {os.getloadavg()[0]:.1f}\n\nconsistent inertia, "
                f"two-link benchmark to 2 pi s (flexwarp.verify.largest_step.passes) on {grid}\n\n" + table)
        print(text)
        os.makedirs(os.path.dirname(out), exist_ok=True)
        write_text(out, text)
        return 0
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
