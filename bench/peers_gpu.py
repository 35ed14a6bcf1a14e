"""Peers on the same device (issue 16 item 4): flexwarp against Newton 1.8 and MuJoCo Warp at equal batch, speed
beside accuracy. Installs nothing; a peer that does not import is skipped with one printed line.

Case 1, rigid double pendulum (bench/peers_pendulum.py): the two links of flexwarp's RR model, both joints passive,
gravity in the plane, released from horizontal; flexwarp (generalized-alpha, float64) against Newton's
SolverFeatherstone and SolverXPBD and MuJoCo Warp (float32); world-steps/s and |tip - ODE| at t_end.
Case 2, clamped aluminium tube (bench/peers_rod.py): flexwarp's beam (the FF10 link: 10 elements) against Newton's
rod (capsules + rod joints, SolverVBD); world-steps/s and max |z_tip - z_ref| / static deflection over (0, t_end].

Compile/load/capture (first steps) is timed apart from the steady state; CUDA graphs where available (flexwarp's
own, Newton/MuJoCo Warp captured here). Prints a markdown table and writes it to DIR/peers_<device>.md.

  python bench/peers_gpu.py --device cpu --batches 64,1024
  python bench/peers_gpu.py --device cuda:0 --time-budget 200          # GPU: batches 1024,16384,65536
  python bench/peers_gpu.py --quick --device cpu --out /tmp/peers      # seconds: one small batch, short runs
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import sys
import time
import traceback

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import peers_pendulum as pend  # noqa: E402
import peers_rod as rod  # noqa: E402

OUT_DIR = os.path.join(HERE, "out")

# HOOK for more flexwarp solvers: name -> SolverOptions keyword arguments, picked with --flexwarp-variants. A variant
# whose keywords SolverOptions does not have is skipped with one line. 'joint' is the joint-coordinate solver for
# rigid trees being added on another branch (its option name is a guess: fix it here when it lands). Variants run
# on the rigid pendulum only.
FLEXWARP_VARIANTS = {
    "default": {},
    "dense": {"linear_solver": "dense"},
    "joint": {"coordinates": "joint"},
}

# (elements, dt) of flexwarp's tube and (segments, VBD iterations, dt) of Newton's rod
FLEXWARP_RODS = [(10, 1e-3), (5, 1e-3), (10, 1e-2)]
NEWTON_RODS = [(10, 10, 1e-3), (10, 10, 1e-4), (10, 50, 1e-3)]
ROD_REFERENCE = (64, 1e-4)  # flexwarp elements, dt: the converged reference (32 el. is 0.5 % of static off at 0.25 s)


class Bench:
    """Collects the table rows, prints each as it comes, keeps the time budget."""

    def __init__(self, a):
        self.a, self.rows, self.skips, self.start = a, [], [], time.perf_counter()
        self.deadline = self.start + a.time_budget

    def start_case(self, remaining_cases):
        """Each case gets an equal share of what is left of --time-budget."""
        now = time.perf_counter()
        self.deadline = now + (self.start + self.a.time_budget - now) / remaining_cases

    def over_budget(self, what):
        if time.perf_counter() > self.deadline:
            self.skip(f"{what}: skipped (time budget {self.a.time_budget:g} s spent)")
            return True
        return False

    def skip(self, line):
        print(f"- {line}", flush=True)
        self.skips.append(f"- {line}")

    def row(self, case, peer, settings, dt, batch, step_s, warm, err, note):
        rate, sim, us = ("-", "-", "-") if not step_s > 0 else (
            f"{batch / step_s:.4g}", f"{batch * dt / step_s:.4g}", f"{step_s * 1e6:.1f}")
        line = (f"| {case} | {peer} | {settings} | {dt:g} | {batch} | {rate} | {sim} | {us} | {warm:.2f} | {err} | "
                f"{note} |")
        print(line, flush=True)
        self.rows.append(line)

    def guarded(self, what, fn, *args):
        """Runs fn; a failure of one peer becomes one line in the report, not the end of the run."""
        try:
            return fn(*args)
        except Exception as e:  # noqa: BLE001 - a peer's failure is reported, the bench goes on
            msg = " ".join(str(e).split())[:300]
            self.skip(f"{what}: failed ({type(e).__name__}: {msg})")
            if self.a.verbose:
                traceback.print_exc()
            return None


ABSENT = set()  # --without: peers treated as not installed


def have(module):
    if module in ABSENT:
        return False
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def flexwarp_variants(a, bench):
    """(name, SolverOptions kwargs) of the variants asked for that this flexwarp has."""
    from flexwarp.solver import SolverOptions

    fields = {f.name for f in dataclasses.fields(SolverOptions)}
    out = []
    for name in a.flexwarp_variants.split(","):
        if name not in FLEXWARP_VARIANTS:
            bench.skip(f"flexwarp variant {name!r}: unknown (known: {', '.join(FLEXWARP_VARIANTS)}) - skipped")
            continue
        missing = set(FLEXWARP_VARIANTS[name]) - fields
        if missing:
            bench.skip(f"flexwarp variant {name!r}: SolverOptions has no {', '.join(sorted(missing))} - skipped")
            continue
        out.append((name, FLEXWARP_VARIANTS[name]))
    return out


def pendulum_case(a, bench):
    t_end = a.t_end
    ref = pend.reference_tip(t_end)
    peers = [(f"flexwarp {n}", "gen-alpha rho_inf 0.5, float64", lambda *x, o=o: pend.run_flexwarp(*x, o))
             for n, o in flexwarp_variants(a, bench)]
    if have("newton"):
        peers += [("Newton Featherstone", "angular damping 0", lambda *x: pend.run_newton("featherstone", *x)),
                  ("Newton XPBD", "2 iterations (default)", lambda *x: pend.run_newton("xpbd", *x))]
    else:
        bench.skip("Newton (pendulum): `import newton` not available - skipped")
    if have("mujoco") and have("mujoco_warp"):
        peers.append(("MuJoCo Warp", "RK4, contacts off", pend.run_mujoco_warp))
    else:
        bench.skip("MuJoCo Warp (pendulum): `import mujoco, mujoco_warp` not available - skipped")
    for peer, settings, fn in peers:
        for dt in a.pendulum_dt:
            n = int(round(t_end / dt))
            for batch in a.batches:
                if bench.over_budget(f"pendulum {peer} h {dt:g} batch {batch}"):
                    continue
                r = bench.guarded(f"pendulum {peer} h {dt:g} batch {batch}", fn, a.device, batch, dt, n)
                if r is not None:
                    err = np.linalg.norm(r["tip"] - ref, axis=1)
                    bench.row("pendulum", peer, settings, dt, batch, r["step_s"], r["warm"],
                              f"{err.max():.2e}", f"{r['note']}; spread {err.max() - err.min():.0e}")


def rod_case(a, bench):
    t_end, dev = a.rod_t_end, a.device
    if bench.over_budget("rod reference"):
        return
    ne, h = ROD_REFERENCE
    ref_t, ref_z = rod.flexwarp_trajectory(dev, ne, h, t_end)  # float64: equal to the CPU's to 1e-9
    w0 = rod.static_tip()
    eb = rod.max_error(ref_t, rod.euler_bernoulli_tip(ref_t), ref_t, ref_z) / w0
    print(f"rod reference: flexwarp {ne} el., h {h:g}, {dev}; tip z at {t_end:g} s {ref_z[-1] * 1e3:.4f} mm; linear "
          f"static {w0 * 1e3:.4f} mm; Euler-Bernoulli modal solution vs reference: {eb:.2e} of static", flush=True)
    bench.rod_note = (f"reference: flexwarp {ne} el. at h {h:g} s ({dev}); z_ref({t_end:g} s) = {ref_z[-1] * 1e3:.4f} "
                      f"mm; linear static deflection {w0 * 1e3:.4f} mm; Euler-Bernoulli modal solution (8 modes, "
                      f"no shear or rotary inertia) differs from the reference by {eb:.2e} of it")
    jobs = [("flexwarp", f"{ne_} el., gen-alpha rho_inf 0.5, float64", h_,
             lambda h_=h_, ne_=ne_: rod.flexwarp_trajectory(dev, ne_, h_, t_end),
             lambda b, h_=h_, ne_=ne_: rod.flexwarp_rate(dev, ne_, h_, b, a.steps)) for ne_, h_ in FLEXWARP_RODS]
    if have("newton"):
        jobs += [("Newton rod VBD", f"{s} seg., {it} it.", h_,
                  lambda s=s, it=it, h_=h_: rod.newton_trajectory(dev, s, it, h_, t_end),
                  lambda b, s=s, it=it, h_=h_: rod.newton_rate(dev, s, it, h_, b, a.steps))
                 for s, it, h_ in NEWTON_RODS]
    else:
        bench.skip("Newton (rod): `import newton` not available - skipped")
    for peer, settings, h_, traj, rate in jobs[: a.rod_jobs]:
        what = f"rod {peer} {settings} h {h_:g}"
        if bench.over_budget(what):
            continue
        tz = bench.guarded(what + " (trajectory)", traj)
        err = "-" if tz is None else f"{rod.max_error(*tz, ref_t, ref_z) / w0:.2e}"
        for batch in a.batches:
            if bench.over_budget(f"{what} batch {batch}"):
                continue
            r = bench.guarded(f"{what} batch {batch}", rate, batch)
            if r is not None:
                bench.row("tube", peer, settings, h_, batch, r[1], r[0], err, r[2])


def header(a, devname, load):
    import warp as wp

    from flexwarp.provenance import git_commit

    versions = [f"warp {wp.__version__}"]
    for mod in ("newton", "mujoco", "mujoco_warp"):
        if have(mod):
            versions.append(f"{mod} {getattr(__import__(mod), '__version__', '?')}")
    return (f"### peers_gpu: {devname}, commit {git_commit()}, {', '.join(versions)}, "
            f"{time.strftime('%Y-%m-%d %H:%M')}\n\n"
            f"batches {a.batches}; pendulum: h {a.pendulum_dt}, t_end {a.t_end:g} s, error |tip - ODE| [m] at "
            f"t_end (scipy DOP853, rtol 1e-12); tube: t_end {a.rod_t_end:g} s, {a.steps} timed steps per rate, error "
            f"max |z_tip - z_ref| / static deflection over (0, t_end] from a batch-1 run on this device; "
            f"warm-up = build (a Newton model: first use of its batch only) + compile/load + capture + first steps; "
            f"simulated s/s = batch h / (wall per step), "
            f"the cost to compare between rows of similar error; 1-min load at start {load:.2f}.\n\n"
            "| case | peer | settings | h [s] | batch | world-steps/s | simulated s/s (all worlds) | us/step | "
            "warm-up [s] | tip error | note |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n")


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu", help="Warp device (cpu, cuda:0)")
    p.add_argument("--batches", help="comma-separated batch sizes (default 64,1024 on the CPU, 1024,16384,65536 on "
                   "a GPU; --quick: 4)")
    p.add_argument("--pendulum-dt", help="comma-separated steps of the pendulum [s] (default 1e-3,1e-2; --quick 1e-3)")
    p.add_argument("--t-end", type=float, default=None, help="pendulum duration [s] (default 0.5; --quick 0.02)")
    p.add_argument("--rod-t-end", type=float, default=None, help="tube duration [s] (default 0.25; --quick 0.01)")
    p.add_argument("--steps", type=int, default=None, help="timed steps per tube rate (default 100; --quick 3)")
    p.add_argument("--cases", default="pendulum,tube", help="comma-separated: pendulum, tube")
    p.add_argument("--flexwarp-variants", default="default", help=f"comma-separated of {', '.join(FLEXWARP_VARIANTS)}"
                   " (the HOOK: FLEXWARP_VARIANTS in this file)")
    p.add_argument("--rod-jobs", type=int, default=100, help="run only the first N tube configurations")
    p.add_argument("--quick", action="store_true", help="small and short: a smoke run of every case in seconds")
    p.add_argument("--time-budget", type=float, default=200.0, help="start no new row after this many s (each "
                   "case gets an equal share of what is left)")
    p.add_argument("--out", default=OUT_DIR, help="folder of the table peers_<device>.md (default bench/out)")
    p.add_argument("--verbose", action="store_true", help="print the traceback of a failing peer")
    p.add_argument("--without", default="", help="comma-separated peer modules to treat as absent (newton, mujoco, "
                   "mujoco_warp): the skip path where they are installed")
    a = p.parse_args(argv)
    gpu = a.device.startswith("cuda")
    a.batches = [int(b) for b in (a.batches or ("4" if a.quick else "1024,16384,65536" if gpu else "64,1024"))
                 .split(",")]
    a.pendulum_dt = [float(h) for h in (a.pendulum_dt or ("1e-3" if a.quick else "1e-3,1e-2")).split(",")]
    bad = set(a.cases.split(",")) - {"pendulum", "tube"}
    if bad:
        p.error(f"--cases: unknown {', '.join(sorted(bad))} (known: pendulum, tube)")
    a.t_end = a.t_end or (0.02 if a.quick else 0.5)
    a.rod_t_end = a.rod_t_end or (0.01 if a.quick else 0.25)
    a.steps = a.steps or (3 if a.quick else 100)
    if a.quick:
        a.rod_jobs = min(a.rod_jobs, len(FLEXWARP_RODS) + 1)
    return a


def main(argv=None):
    a = parse_args(argv)
    ABSENT.update(m for m in a.without.split(",") if m)
    import warp as wp

    import flexwarp  # noqa: F401  (sets the Warp log level)
    from flexwarp.io.atomic import check_writable, write_text
    from flexwarp.provenance import device_name

    path = os.path.join(a.out, f"peers_{a.device.replace(':', '')}.md")
    check_writable(path, "--out")
    wp.init()
    head = header(a, device_name(a.device), os.getloadavg()[0])
    print(head, end="", flush=True)
    bench = Bench(a)
    bench.rod_note = ""
    cases = a.cases.split(",")
    for i, case in enumerate(cases):
        bench.start_case(len(cases) - i)
        {"pendulum": pendulum_case, "tube": rod_case}[case](a, bench)
    tail = (f"\n{bench.rod_note}\n" if bench.rod_note else "") + "\n".join(bench.skips)
    tail += f"\n\n1-min load at end {os.getloadavg()[0]:.2f}; wall {time.perf_counter() - bench.start:.0f} s\n"
    write_text(path, head + "\n".join(bench.rows) + "\n" + tail)
    print(tail + f"\ntable: {path}")
    return 0


if __name__ == "__main__":
    from flexwarp.errors import InputError

    try:
        sys.exit(main())
    except InputError as e:
        print(f"peers_gpu: {e}", file=sys.stderr)
        sys.exit(2)
