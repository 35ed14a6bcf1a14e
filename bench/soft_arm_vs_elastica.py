"""Soft arm: flexwarp against PyElastica (issue 13 item 6) on the same arm and drive, then flexwarp's throughput.

Arm: flexwarp.scenes.soft_arm defaults = PyElastica's RL case 1 arm (Naughton et al. 2021; length 1 m along +y,
radius 0.05 m, E = 1e7 Pa, G = E/3, rho = 1000 kg/m^3), clamped at the base, no damping in either code (flexwarp's
beam has none; case 1's PyElastica damping is left out of both). PyElastica model: bench/soft_arm_elastica.py.
Drives both codes express exactly (--drive):
  gravity    g = (0, 0, -9.81) m/s^2 switched on at t = 0: the horizontal arm swings down (default);
  curvature  rest curvature about the section's normal (flexwarp kappa_z = PyElastica kappa_1) ramped linearly
             from 0 to --k0 [1/m] over --t-ramp, then held (needs flexwarp's rest-strain inputs).
(PyElastica has no tendon in core; the curvature drive is the muscle-like drive both have natively.)

Measured on --elastica-device (this CPU): (1) the largest stable step of each code at case 1's 20 elements;
(2) for each code the cheapest (elements, dt) whose tip stays within --tol (1 mm) of a converged reference over
the whole run (sampled every 0.01 s for --t-end s) and its wall time per simulated second, one instance;
reference: flexwarp at 80 elements, dt = 2.5e-4 s; (3) the tip difference between the two codes at converged
settings (flexwarp reference vs PyElastica's finest run, and vs PyElastica extrapolated in 1/n). Then on
--device: flexwarp's step throughput at batch 1..16384 and SoftArmEnv's.

    python bench/soft_arm_vs_elastica.py --out bench/out            # CPU: all parts; writes the markdown table
    python bench/soft_arm_vs_elastica.py --device cuda:0 --skip-peer --out bench/out   # GPU throughput only
    python bench/soft_arm_vs_elastica.py --record bench/RESULTS.md  # also appends the table there
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import time

import numpy as np
import soft_arm_elastica as pe  # bench/soft_arm_elastica.py (this script's folder is on sys.path)
import warp as wp

from flexwarp.io.atomic import check_writable, write_text
from flexwarp.provenance import device_name, git_commit
from flexwarp.scenes.soft_arm import SoftArmSpec, soft_arm
from flexwarp.solver import GeneralizedAlpha, SolverOptions

SAMPLE = 0.01  # s between tip samples
HEADING = "### soft arm: flexwarp against PyElastica"
DISMECH = ("DisMech (theirs, Choi and Tong 2025): 500 parallel environments about 6x faster than Elastica "
           "without contact, 40x with contact")


def arm_spec(elements: int, drive: dict) -> SoftArmSpec:
    g = tuple(drive["g"]) if drive["kind"] == "gravity" else (0.0, 0.0, 0.0)
    return SoftArmSpec(elements=elements, gravity=g, actuation="none")


# ---------------------------------------------------------------------------------------------------------------
# flexwarp side
def fw_build(elements: int, drive: dict, batch: int, device: str, dt: float, rho_inf: float):
    spec = arm_spec(elements, drive)
    builder, handles = soft_arm(spec)
    rest = None
    if drive["kind"] == "curvature":
        if not hasattr(builder, "add_rest_strain"):
            raise SystemExit("--drive curvature needs flexwarp's rest-strain inputs (SceneBuilder.add_rest_strain)")
        rest = builder.add_rest_strain(handles.beam, components=("kappa_z",))
    model, state = builder.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=rho_inf))
    return model, state, sim, handles, rest


def _drive_input(drive, t):
    return drive["k0"] * min(t / drive["t_ramp"], 1.0) if drive["t_ramp"] > 0 else drive["k0"]


def fw_run(elements, drive, dt, t_end, device="cpu", rho_inf=0.9):
    """Tip of one instance at every SAMPLE (n, 3), wall time of the stepping [s] (median step time x steps), ok
    (every step converged, tip finite and bounded)."""
    model, state, sim, h, rest = fw_build(elements, drive, 1, device, dt, rho_inf)
    sim.initialize(state)
    per = max(1, int(round(SAMPLE / dt)))
    n = max(1, int(round(t_end / (per * dt))))
    out = np.full((n, 3), np.nan)
    view = wp.to_torch(state.strain_input) if rest is not None else None
    step_walls, t = [], 0.0
    for k in range(n):
        for _ in range(per):
            t += dt
            if view is not None:
                view[:, 0] = _drive_input(drive, t)
            t0 = time.perf_counter()
            sim.step(state)
            step_walls.append(time.perf_counter() - t0)
        tip = state.pose.numpy()[0, h.tip_node, :3, 3]
        if state.status.numpy()[0] != 0 or not np.all(np.isfinite(tip)) or np.linalg.norm(tip) > 3.0:
            return out, math.nan, False
        out[k] = tip
    # median step time x steps: robust against the other processes of a shared CPU (first step: compilation)
    walls = step_walls[1:] or step_walls
    return out, float(np.median(walls)) * len(step_walls), True


def fw_largest_stable(drive, t_end, candidates, device):
    best, bad = math.nan, math.nan
    for dt in candidates:
        ok = fw_run(20, drive, dt, t_end, device)[2]
        if not ok:
            bad = dt
            break
        best = dt
    return best, bad


def tip_error(tips, ref):
    """Largest tip distance [m] over the common sample times; `ref` is sampled every SAMPLE, `tips` every
    len(ref) / len(tips) SAMPLEs (a run with dt > SAMPLE samples every step)."""
    stride = max(1, int(round(len(ref) / len(tips))))
    r = ref[stride - 1 :: stride]
    m = min(len(tips), len(r))
    return float(np.max(np.linalg.norm(tips[:m] - r[:m], axis=1)))


# ---------------------------------------------------------------------------------------------------------------
# the comparison on the CPU
def richardson_line(pe_runs, ref):
    """PyElastica's finest run against the flexwarp reference, and its extrapolation in 1/n with the order observed
    from its own three finest element counts (no use of flexwarp there)."""
    by_n = {r["n"]: r for r in pe_runs if r["ok"]}  # the last (smallest) dt of each element count
    ns = sorted(by_n)
    fine = by_n[ns[-1]]
    line = (f"tip difference between the codes at converged settings: flexwarp 80 el. dt 2.5e-4 s against PyElastica "
            f"{fine['n']} el. dt {fine['dt']:g} s: max over the run {fine['err'] * 1e3:.3f} mm")
    if len(ns) < 3:
        return line
    t1, t2, t3 = (by_n[n]["tips"] for n in ns[-3:])
    d12, d23 = np.max(np.linalg.norm(t1 - t2, axis=1)), np.max(np.linalg.norm(t2 - t3, axis=1))
    order = math.log2(d12 / d23)
    extrap = t3 + (t3 - t2) / (2**order - 1)
    return line + (f"; PyElastica's observed order in 1/n from {ns[-3]}/{ns[-2]}/{ns[-1]} elements: {order:.2f}; "
                   f"PyElastica extrapolated to n -> infinity (Richardson) against flexwarp: "
                   f"{tip_error(extrap, ref) * 1e3:.3f} mm max over the run")


def projection_line(pe_runs, tol, best_fw):
    """Where no PyElastica run of the grid meets tol: the element count and wall time it would need, projected from
    its two finest runs (error ~ n^-p with the order p they show, wall ~ n^2: dt ~ 1/n and cost per step ~ n)."""
    by_n = {r["n"]: r for r in pe_runs if r["ok"]}
    ns = sorted(by_n)
    if len(ns) < 2:
        return "PyElastica: too few runs to project its cost at the tolerance"
    r1, r2 = by_n[ns[-2]], by_n[ns[-1]]
    p = math.log(r1["err"] / r2["err"]) / math.log(r2["n"] / r1["n"])
    n_tol = r2["n"] * (r2["err"] / tol) ** (1 / p)
    wall = r2["wall"] * (n_tol / r2["n"]) ** 2
    return (f"PyElastica projected (not measured) from {r1['n']}/{r2['n']} elements (error ~ n^-{p:.2f}, wall ~ n^2): "
            f"{n_tol:.0f} elements and about {wall:.3g} s per simulated s for {tol * 1e3:g} mm, "
            f"{wall / best_fw['wall']:.0f}x flexwarp's")


def cheapest(runs, tol):
    """The run (dict) of least wall time whose error <= tol, or None."""
    good = [r for r in runs if r["ok"] and r["err"] <= tol]
    return min(good, key=lambda r: r["wall"]) if good else None


def compare(a, drive, lines):
    dev = a.elastica_device
    t_end = a.t_end
    ref, _, ok = fw_run(80, drive, 2.5e-4, t_end, dev)
    assert ok, "the flexwarp reference run failed"
    fw_runs = []
    for n in (10, 20, 40):
        for dt in (2e-2, 1e-2, 5e-3, 2e-3, 1e-3):
            tips, wall, ok = fw_run(n, drive, dt, t_end, dev)
            fw_runs.append(dict(code="flexwarp", n=n, dt=dt, ok=ok, err=tip_error(tips, ref) if ok else math.nan,
                                wall=wall / t_end if ok else math.nan))
    fw_stable = fw_largest_stable(drive, t_end, (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1, 0.2), dev)
    lines.append(f"flexwarp largest stable step (20 elements, {t_end:g} s): {fw_stable[0]:g} s "
                 f"(first unstable candidate: {fw_stable[1]:g})")
    pe_runs = []
    if pe.available():
        pe.warm_up(arm_spec(20, drive), drive)
        for n in a.pe_elements:
            for dt in ((2e-4 * 20 / n, 1e-4 * 20 / n) if n <= 80 else (2e-4 * 20 / n,)):
                tips, wall, ok = pe.run(arm_spec(n, drive), drive, dt, SAMPLE, t_end)
                pe_runs.append(dict(code="PyElastica", n=n, dt=dt, ok=ok, err=tip_error(tips, ref) if ok else math.nan,
                                    wall=wall / t_end, tips=tips))
        stab = pe.largest_stable(arm_spec(20, drive), drive, min(t_end, 0.5),
                                 (1e-4, 2e-4, 3e-4, 4e-4, 5e-4, 6e-4, 8e-4, 1e-3, 2e-3))
        lines.append(f"PyElastica largest stable step (20 elements, {min(t_end, 0.5):g} s): {stab[0]:g} s "
                     f"(first unstable candidate: {stab[1]:g})")
        lines.append(richardson_line(pe_runs, ref))
    else:
        lines.append("PyElastica: not installed (pip install 'flexwarp[bench]'); its part is skipped")
    lines += ["", "| code | elements | dt [s] | max tip error [mm] | wall per simulated s [s] |",
              "|---|---|---|---|---|"]
    for r in fw_runs + pe_runs:
        lines.append(f"| {r['code']} | {r['n']} | {r['dt']:g} | {r['err'] * 1e3:.3f} | {r['wall']:.4g} |")
    best_fw, best_pe = cheapest(fw_runs, a.tol), cheapest(pe_runs, a.tol)
    lines.append("")
    for name, r in (("flexwarp", best_fw), ("PyElastica", best_pe)):
        lines.append(f"cheapest {name} run within {a.tol * 1e3:g} mm: " + (
            f"{r['n']} elements, dt {r['dt']:g} s, {r['wall']:.4g} s per simulated s" if r else "none in the grid"))
    if best_fw and not best_pe and pe_runs:
        lines.append(projection_line(pe_runs, a.tol, best_fw))
    if best_fw and best_pe:
        ratio = best_pe["wall"] / best_fw["wall"]
        lines.append(f"ratio PyElastica / flexwarp wall time at equal accuracy: {ratio:.1f}x (issue 13 goal: >= 100x)")
    return best_pe


# ---------------------------------------------------------------------------------------------------------------
# throughput on --device
def throughput(a, drive, lines):
    lines += ["", f"flexwarp step throughput on {device_name(a.device)}: 20 elements, dt {a.dt:g} s, rho_inf 0.9, "
              f"{a.steps} timed steps after 2 warm-up steps", "",
              "| batch | wall per step [ms] | instance-steps/s | simulated s per wall s (all instances) |",
              "|---|---|---|---|"]
    sim_rate = {}
    t_start = time.perf_counter()
    for b in a.batches:
        if time.perf_counter() - t_start > a.time_budget:
            lines.append(f"| {b} | (time budget spent) | | |")
            continue
        model, state, sim, _, rest = fw_build(20, drive, b, a.device, a.dt, 0.9)
        if rest is not None:  # the arm moves during the timed steps: its rest curvature steps to k0 at t = 0
            state.strain_input.fill_(drive["k0"])
        sim.initialize(state)
        for _ in range(2):
            sim.step(state)
        wp.synchronize_device(a.device)
        t0 = time.perf_counter()
        for _ in range(a.steps):
            sim.step(state)
        wp.synchronize_device(a.device)
        w = (time.perf_counter() - t0) / a.steps
        sim_rate[b] = b * a.dt / w
        lines.append(f"| {b} | {w * 1e3:.3f} | {b / w:.4g} | {sim_rate[b]:.4g} |")
    return sim_rate


def env_throughput(a, lines):
    try:
        import torch

        from flexwarp.envs.soft_arm_env import SoftArmEnv
    except ImportError as exc:
        lines.append(f"SoftArmEnv: skipped ({exc})")
        return
    lines += ["", f"SoftArmEnv ({a.env_actuation}) on {device_name(a.device)}: its defaults (dt 0.005 s, 2 substeps "
              f"per env step), random actions, {a.steps} timed env steps", "",
              "| batch | env steps/s (all instances) | simulated s per wall s |", "|---|---|---|"]
    for b in a.env_batches:
        try:
            env = SoftArmEnv(b, actuation=a.env_actuation, device=a.device, seed=0)
        except Exception as exc:  # noqa: BLE001 - report why the env could not be built (missing actuation)
            lines.append(f"| {b} | skipped: {exc} | |")
            return
        env.reset(seed=0)
        act = env.action_low + (env.action_high - env.action_low) * torch.rand(
            (b, env.num_act), dtype=torch.float64).to(env.device)
        env.step(act)
        wp.synchronize_device(a.device)
        t0 = time.perf_counter()
        for _ in range(a.steps):
            env.step(act)
        wp.synchronize_device(a.device)
        w = (time.perf_counter() - t0) / a.steps
        lines.append(f"| {b} | {b / w:.4g} | {b * env.control_dt / w:.4g} |")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu", help="Warp device of the throughput part (cpu, cuda:0)")
    p.add_argument("--elastica-device", default="cpu", help=argparse.SUPPRESS)
    p.add_argument("--drive", choices=("gravity", "curvature"), default="gravity")
    p.add_argument("--k0", type=float, default=2.0, help="final rest curvature of --drive curvature [1/m]")
    p.add_argument("--t-ramp", type=float, default=0.5, help="ramp time of --drive curvature [s]")
    p.add_argument("--t-end", type=float, default=1.0, help="simulated time of the comparison [s]")
    p.add_argument("--tol", type=float, default=1e-3, help="tip accuracy of the comparison [m]")
    p.add_argument("--dt", type=float, default=1e-2, help="flexwarp step of the throughput part [s]")
    p.add_argument("--steps", type=int, default=20, help="timed steps per throughput case")
    p.add_argument("--batches", default="1,16,256,512,1024,4096,16384")
    p.add_argument("--env-batches", default="1,16,256,512,1024")
    p.add_argument("--pe-elements", default="20,40,80,160,320",
                   help="PyElastica grid: elements (dt 2e-4 20/n s, and half that up to 80 elements)")
    p.add_argument("--env-actuation", choices=("tendon", "curvature"), default="tendon")
    p.add_argument("--time-budget", type=float, default=600.0, help="stop starting throughput cases after [s]")
    p.add_argument("--skip-peer", action="store_true", help="throughput only (no CPU comparison)")
    p.add_argument("--quick", action="store_true", help="toy sizes (a smoke test)")
    p.add_argument("--out", help="folder for soft_arm_vs_elastica_<device>.md (default bench/out)")
    p.add_argument("--record", help="append the table to this markdown file (bench/RESULTS.md)")
    a = p.parse_args(argv)
    a.batches = [int(x) for x in a.batches.split(",")]
    a.env_batches = [int(x) for x in a.env_batches.split(",")]
    a.pe_elements = [int(x) for x in a.pe_elements.split(",")]
    if a.quick:
        a.t_end, a.steps, a.batches, a.env_batches, a.pe_elements = 0.1, 3, [1, 4], [1, 4], [20, 40]
    out_dir = a.out or os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")
    out = os.path.join(out_dir, f"soft_arm_vs_elastica_{a.device.replace(':', '')}.md")
    check_writable(out)
    wp.init()
    drive = dict(kind=a.drive, g=(0.0, 0.0, -9.81), k0=a.k0, t_ramp=a.t_ramp)
    lines = [f"{HEADING} ({a.drive} drive): {device_name(a.device)}, commit {git_commit()}, warp {wp.__version__}, "
             f"{datetime.date.today()}", "",
             f"host: {platform.machine()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
             f"drive {drive}; t_end {a.t_end:g} s; tolerance {a.tol * 1e3:g} mm", ""]
    best_pe = None if a.skip_peer else compare(a, drive, lines)
    rates = throughput(a, drive, lines)
    env_throughput(a, lines)
    lines.append("")
    if best_pe is not None and rates:
        b = min(rates, key=lambda k: abs(k - 500))
        pe_rate = 1.0 / best_pe["wall"]
        lines.append(f"flexwarp at batch {b}: {rates[b]:.4g} simulated s per wall s against PyElastica's "
                     f"{pe_rate:.4g} per instance at 1 mm (serial): {rates[b] / pe_rate:.0f}x; {DISMECH}")
    else:
        lines.append(DISMECH)
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(out, text)
    if a.record:
        old = open(a.record).read() if os.path.exists(a.record) else ""
        write_text(a.record, old + "\n" + text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
