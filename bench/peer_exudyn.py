"""Peer benchmark: the two-link FF10 arm (formulation Sec. 7) in Exudyn against flexwarp's two_link.run.

Exudyn model (same data as flexwarp's scene): two links of 1.5 m along +x, 10 ObjectBeamGeometricallyExact
elements each on NodeRigidBodyEP nodes (Euler parameters; peers.md: Lie-group nodes stall Exudyn's implicit
Newton), aluminium tube d_e = 0.030, d_i = 0.027 m, sectional stiffness diag(EA, kGA, kGA, GJ, EI, EI) with
k = 2(1+nu)/(4+3nu), G = E/(2(1+nu)), J = 2I. Joint 1: GenericJoint ground -> first node of link 1, all six
axes locked, rotation offset about z = t - sin t (Python offsetUserFunction + offsetUserFunction_t); joint 2:
GenericJoint link-1 end node -> link-2 start node, rotation about z free. Gravity (0, 0, -9.81) as nodal
forces (rho A L_e / 2 per element end, the same for both mass models). Integrator: generalized-alpha, index 3,
rho_inf = 0.5, fixed step (adaptive step off), Exudyn's default modified Newton, EigenSparse solver.

Two mass models, each compared with the matching flexwarp one:
  lumped      Exudyn beam with zero inertia, plus an ObjectRigidBody on every node carrying (L_e/2) rho A and
              (L_e/2) diag(rho J, rho I, rho I) per adjacent element  <->  two_link.run(inertia="lumped")
  consistent  Exudyn's own beam inertia (Exudyn 1.13.6 assembles a consistent mass matrix from linear shape
              functions, rho A L [1/3 1/6; 1/6 1/3])                <->  two_link.run(inertia="consistent")

Timings: Exudyn per step for one instance (its AVX2 'fast' module, and the default module), Exudyn throughput
with two processes in parallel (one instance each, started together by a barrier), flexwarp per step for one
instance (TwoLinkResult.wall_s, steady state). Each timing is the best of --repeats; the 1-min load average is
recorded next to it. Also a robustness probe at Exudyn relative Newton tolerance 1e-8 (flexwarp's rtol).

    python bench/peer_exudyn.py                    # full grid: prints the table, writes bench/out/peer_exudyn.md
    python bench/peer_exudyn.py --steps 1e-2 --t-end 1 --record bench/RESULTS.md   # also append it there
"""
from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "out")
# flexwarp is imported inside the functions of the main process only: the spawned Exudyn workers import this file
ELEMENTS = 10  # per link; both links flexible
HEADING = "### peer: Exudyn on the two-link FF10"


def model_label() -> str:
    from flexwarp.labels import format_label

    return format_label("FF", ELEMENTS)


# ---------------------------------------------------------------------------------------------------------------
# model data (kept identical to flexwarp.scenes.TwoLinkSpec / flexwarp.sections.Section.tube)
def arm_data(elements=ELEMENTS):
    E, nu, rho = 68.9e9, 0.33, 2700.0
    de, di = 0.030, 0.027
    A = math.pi * (de**2 - di**2) / 4
    Ib = math.pi * (de**4 - di**4) / 64  # second moment of area
    J = 2 * Ib
    G = E / (2 * (1 + nu))
    k = 2 * (1 + nu) / (4 + 3 * nu)
    return dict(E=E, nu=nu, rho=rho, A=A, I=Ib, J=J, G=G, k=k, L1=1.5, L2=1.5, elements=elements, g=9.81,
                stiffness=[E * A, k * G * A, k * G * A, G * J, E * Ib, E * Ib], rhoA=rho * A,
                rot_inertia=[rho * J, rho * Ib, rho * Ib])


def check_against_flexwarp(d):
    """Asserts that the section data above equals what flexwarp builds (imports flexwarp; main process only)."""
    from flexwarp.scenes import TwoLinkSpec
    from flexwarp.sections import Section

    spec = TwoLinkSpec(model="FF", elements=d["elements"])
    sec = Section.tube(spec.d_outer, spec.d_inner, spec.material.nu)
    kfw = np.diag(sec.stiffness(spec.material))
    mfw = np.diag(sec.mass(spec.material))
    np.testing.assert_allclose(kfw, d["stiffness"], rtol=1e-12)
    np.testing.assert_allclose(mfw, [d["rhoA"]] * 3 + d["rot_inertia"], rtol=1e-12)
    assert (spec.length1, spec.length2, tuple(spec.gravity)) == (d["L1"], d["L2"], (0.0, 0.0, -d["g"]))


# ---------------------------------------------------------------------------------------------------------------
# Exudyn side (runs in spawned worker processes: exudyn's module choice is fixed at its first import)
def _exudyn_build(exu, cfg):
    from exudyn.itemInterface import (
        GenericJoint,
        LoadForceVector,
        MarkerBodyRigid,
        MarkerNodePosition,
        MarkerNodeRigid,
        NodeRigidBodyEP,
        ObjectBeamGeometricallyExact,
        ObjectGround,
        ObjectRigidBody,
        SensorNode,
    )

    d = cfg["data"]
    ne = d["elements"]
    lumped = cfg["mass"] == "lumped"
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    bs = exu.BeamSection()
    bs.stiffnessMatrix = np.diag(d["stiffness"])
    bs.massPerLength = 0.0 if lumped else d["rhoA"]
    bs.inertia = np.zeros((3, 3)) if lumped else np.diag(d["rot_inertia"])
    links = []
    for x0, length in ((0.0, d["L1"]), (d["L1"], d["L2"])):
        le = length / ne
        nodes = [mbs.AddNode(NodeRigidBodyEP(referenceCoordinates=[x0 + i * le, 0, 0, 1, 0, 0, 0]))
                 for i in range(ne + 1)]
        for i in range(ne):
            mbs.AddObject(ObjectBeamGeometricallyExact(nodeNumbers=[nodes[i], nodes[i + 1]], length=le, sectionData=bs))
        for i, n in enumerate(nodes):
            share = 0.5 if i in (0, ne) else 1.0  # node carries half of each adjacent element
            if lumped:
                mbs.AddObject(ObjectRigidBody(nodeNumber=n, mass=share * le * d["rhoA"],
                                              inertia=[share * le * v for v in d["rot_inertia"]] + [0, 0, 0]))
            m = mbs.AddMarker(MarkerNodePosition(nodeNumber=n))
            mbs.AddLoad(LoadForceVector(markerNumber=m, loadVector=[0, 0, -d["g"] * share * le * d["rhoA"]]))
        links.append(nodes)
    calls = [0]

    def offset(mbs_, t, itemNumber, p):
        calls[0] += 1
        return [0, 0, 0, 0, 0, t - math.sin(t)]

    def offset_t(mbs_, t, itemNumber, p):
        calls[0] += 1
        return [0, 0, 0, 0, 0, 1 - math.cos(t)]

    ground = mbs.AddObject(ObjectGround())
    m_g = mbs.AddMarker(MarkerBodyRigid(bodyNumber=ground, localPosition=[0, 0, 0]))
    m_10 = mbs.AddMarker(MarkerNodeRigid(nodeNumber=links[0][0]))
    mbs.AddObject(GenericJoint(markerNumbers=[m_g, m_10], constrainedAxes=[1] * 6, offsetUserFunction=offset,
                               offsetUserFunction_t=offset_t))
    m_1e = mbs.AddMarker(MarkerNodeRigid(nodeNumber=links[0][-1]))
    m_20 = mbs.AddMarker(MarkerNodeRigid(nodeNumber=links[1][0]))
    mbs.AddObject(GenericJoint(markerNumbers=[m_1e, m_20], constrainedAxes=[1, 1, 1, 1, 1, 0]))
    s_tip = mbs.AddSensor(SensorNode(nodeNumber=links[1][-1], outputVariableType=exu.OutputVariableType.Position,
                                     storeInternal=True, writeToFile=False))
    mbs.Assemble()

    h, t_end = cfg["h"], cfg["t_end"]
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    n_steps = int(round(t_end / h))
    # exactly h per step, the grid of flexwarp.studies.two_link.run (t_end = 2 pi ends at 6.283 s for h = 1e-3)
    ti.endTime = n_steps * h
    ti.numberOfSteps = n_steps
    ti.adaptiveStep = False  # fixed step h, like flexwarp; a Newton failure ends the run
    ti.generalizedAlpha.spectralRadius = cfg["rho_inf"]
    ti.generalizedAlpha.useIndex2Constraints = False  # index 3
    ti.generalizedAlpha.useNewmark = False
    ti.generalizedAlpha.computeInitialAccelerations = True
    ti.newton.relativeTolerance = cfg["rtol"]
    ti.newton.absoluteTolerance = cfg["atol"]
    ti.newton.maxIterations = 25
    ti.newton.useModifiedNewton = cfg["modified_newton"]
    ti.verboseMode = 0
    s.linearSolver.solverType = getattr(exu.LinearSolverType, cfg["linear_solver"])
    s.solution.file.write = False
    s.solution.sensors.writePeriod = h
    s.show.computationTime = False
    s.parallel.numberOfThreads = 1
    return mbs, s, s_tip, calls


def _exudyn_solve(exu, cfg, keep_tip):
    mbs, s, s_tip, calls = _exudyn_build(exu, cfg)
    n_steps = int(round(cfg["t_end"] / cfg["h"]))
    load = os.getloadavg()[0]
    err = None
    t0_abs = time.time()
    t0 = time.perf_counter()
    try:
        ok = bool(mbs.SolveDynamic(s))
    except Exception as e:  # exudyn raises SolverError when Newton fails at a fixed step
        ok, err = False, f"{type(e).__name__}: {e}"
    wall = time.perf_counter() - t0
    t1_abs = time.time()
    tip = np.asarray(mbs.GetSensorStoredData(s_tip))
    it = None
    try:
        it = mbs.sys["dynamicSolver"].it
    except Exception:
        pass
    steps_done = int(it.currentStepIndex) if it is not None else len(tip) - 1
    t_reached = float(it.currentTime) if it is not None else float(tip[-1, 0])
    return dict(ok=ok and t_reached >= (n_steps - 0.5) * cfg["h"], err=err, wall=wall, t0_abs=t0_abs,
                t1_abs=t1_abs, load=load, n_steps=n_steps, steps_done=steps_done, t_reached=t_reached,
                newton=(it.newtonStepsCount if it is not None else float("nan")),
                jacobians=(it.newtonJacobiCount if it is not None else float("nan")),
                uf_calls=calls[0], tip=tip if keep_tip else None)


def _exudyn_worker(cfg, queue, barrier=None):
    sys.exudynFast = cfg["module"] == "fast"
    import exudyn as exu

    out = []
    for r in range(cfg["repeats"]):
        if barrier is not None:
            barrier.wait()
        out.append(_exudyn_solve(exu, cfg, keep_tip=(r == 0)))
    queue.put(dict(version=exu.GetVersionString(), runs=out))


def exudyn_runs(cfg, processes=1):
    """Runs cfg['repeats'] solves in each of `processes` fresh spawned processes (started together)."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    barrier = ctx.Barrier(processes) if processes > 1 else None
    procs = [ctx.Process(target=_exudyn_worker, args=(cfg, queue, barrier)) for _ in range(processes)]
    for p in procs:
        p.start()
    res = [queue.get() for _ in procs]
    for p in procs:
        p.join()
    return res


# ---------------------------------------------------------------------------------------------------------------
# flexwarp side (main process)
def flexwarp_runs(h, t_end, mass, repeats, rho_inf):
    from flexwarp.studies import two_link

    best = None
    for _ in range(repeats):
        load = os.getloadavg()[0]
        res = two_link.run(model_label(), dt=h, t_end=t_end, inertia=mass, rho_inf=rho_inf)
        if best is None or res.wall_s < best[0].wall_s:
            best = (res, load)
    return best


# ---------------------------------------------------------------------------------------------------------------
def tip_difference(t_fw, tip_fw, tip_ex, t_max=None):
    """max |tip_exudyn - tip_flexwarp| [m] over the common time grid (Exudyn interpolated onto flexwarp's t)."""
    t_ex = tip_ex[:, 0]
    n = len(t_fw) if t_max is None else int(np.searchsorted(t_fw, t_max + 1e-12))
    n = min(n, int(np.searchsorted(t_fw, t_ex[-1] + 1e-12)))
    ex = np.stack([np.interp(t_fw[:n], t_ex, tip_ex[:, 1 + k]) for k in range(3)], axis=1)
    return float(np.linalg.norm(ex - tip_fw[:n], axis=1).max()) if n else float("nan")


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def best_run(runs):
    ok = [r for r in runs if r["ok"]]
    return min(ok, key=lambda r: r["wall"]) if ok else runs[0]


def fmt_status(r):
    if r["ok"]:
        return "ok"
    return f"failed at t = {r['t_reached']:.4g} s (step {r['steps_done']})"


def measure(cfg, args, fw_cache, default_module=True):
    """Exudyn (fast, default module, 2 processes) and flexwarp timings plus the tip comparison for one setting."""
    h, t_end, mass = cfg["h"], cfg["t_end"], cfg["mass"]
    tag = f"h={h:g} t_end={t_end:.4g} {mass} rtol={cfg['rtol']:g}"
    print(f"[{tag}] Exudyn (fast module), 1 process ...", flush=True)
    fast = exudyn_runs(dict(cfg, module="fast"))[0]
    ex = best_run(fast["runs"])
    tip_ex = fast["runs"][0]["tip"]
    dflt = None
    if default_module and not args.no_default_module:
        print(f"[{tag}] Exudyn (default module), 1 process ...", flush=True)
        dflt = best_run(exudyn_runs(dict(cfg, module="default"))[0]["runs"])
    thr = None
    if not args.no_throughput:
        print(f"[{tag}] Exudyn (fast module), 2 processes in parallel ...", flush=True)
        pair = exudyn_runs(dict(cfg, module="fast"), processes=2)
        for r in range(cfg["repeats"]):
            rr = [p["runs"][r] for p in pair]
            span = max(x["t1_abs"] for x in rr) - min(x["t0_abs"] for x in rr)
            val = dict(rate=sum(x["steps_done"] for x in rr) / span, ok=all(x["ok"] for x in rr),
                       load=max(x["load"] for x in rr), walls=[x["wall"] for x in rr])
            if thr is None or val["rate"] > thr["rate"]:
                thr = val
    key = (h, t_end, mass)
    if key not in fw_cache:
        print(f"[{tag}] flexwarp two_link.run({model_label()!r}, inertia={mass!r}) ...", flush=True)
        fw_cache[key] = flexwarp_runs(h, t_end, mass, cfg["repeats"], cfg["rho_inf"])
    fw, fw_load = fw_cache[key]
    n = int(round(t_end / h))
    row = dict(h=h, t_end=t_end, mass=mass, rtol=cfg["rtol"], ex=ex, dflt=dflt, thr=thr, fw=fw, fw_load=fw_load,
               fw_us=fw.wall_s / n * 1e6, fw_ok=not fw.failures(),
               d1=tip_difference(fw.t, fw.tip[0], tip_ex, 1.0), dall=tip_difference(fw.t, fw.tip[0], tip_ex),
               zex=float(tip_ex[:, 3].min()), zfw=float(fw.tip[0, :, 2].min()), retry=False, tip_ex=tip_ex)
    if args.save:
        from flexwarp.io.atomic import savez

        os.makedirs(args.save, exist_ok=True)
        savez(os.path.join(args.save, f"twolink_{model_label()}_{mass}_h{h:g}_T{t_end:.4g}_rtol{cfg['rtol']:g}.npz"),
              t_flexwarp=fw.t, tip_flexwarp=fw.tip[0], q_flexwarp=fw.q[0], tip_exudyn=tip_ex)
    print(format_row(row), flush=True)
    return row, fast["version"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=float, nargs="+", default=[1e-3, 1e-2])
    ap.add_argument("--t-end", type=float, nargs="+", default=[1.0, 2 * math.pi])
    ap.add_argument("--mass", nargs="+", default=["lumped", "consistent"], choices=["lumped", "consistent"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rho-inf", type=float, default=0.5)
    ap.add_argument("--rtol", type=float, default=1e-7,
                    help="Exudyn relative Newton (residual) tolerance for the timed runs; 1e-8 is probed separately")
    ap.add_argument("--atol", type=float, default=1e-10)
    ap.add_argument("--full-newton", action="store_true", help="Exudyn full Newton instead of its modified Newton")
    ap.add_argument("--linear-solver", default="EigenSparse", choices=["EigenSparse", "EXUdense"])
    ap.add_argument("--no-default-module", action="store_true", help="skip timing Exudyn's default (checked) module")
    ap.add_argument("--no-throughput", action="store_true")
    ap.add_argument("--no-probe", action="store_true", help="skip the rtol = 1e-8 robustness probe")
    ap.add_argument("--out", default=os.path.join(OUT, "peer_exudyn.md"),
                    help="markdown file the table is written to (default bench/out/peer_exudyn.md)")
    ap.add_argument("--record", default="", help="markdown file to append the table to as well (default: none)")
    ap.add_argument("--retry-rtol", type=float, default=1e-6,
                    help="when an Exudyn timed run fails, repeat that setting at this tolerance (0: no retry)")
    ap.add_argument("--save", default=None, help="folder for npz files of both tip trajectories")
    args = ap.parse_args(argv)
    from flexwarp.io.atomic import check_writable, write_text
    from flexwarp.runtime import init_warp

    init_warp()
    check_writable(args.out, "--out")

    data = arm_data(ELEMENTS)
    check_against_flexwarp(data)
    base = dict(data=data, rho_inf=args.rho_inf, rtol=args.rtol, atol=args.atol,
                modified_newton=not args.full_newton, linear_solver=args.linear_solver, repeats=args.repeats)
    rows, probes, version = [], [], "?"
    fw_cache = {}
    for h in args.steps:
        for t_end in args.t_end:
            for mass in args.mass:
                cfg = dict(base, h=h, t_end=t_end, mass=mass)
                row, version = measure(cfg, args, fw_cache)
                rows.append(row)
                if not row["ex"]["ok"] and args.retry_rtol:
                    # a failed Exudyn run is a finding; the retry at a looser tolerance gives the setting a timing
                    row2, _ = measure(dict(cfg, rtol=args.retry_rtol), args, fw_cache, default_module=False)
                    row2["retry"] = True
                    rows.append(row2)
                if not args.no_probe:
                    pr = exudyn_runs(dict(cfg, module="fast", rtol=1e-8, repeats=1))[0]["runs"][0]
                    probes.append((h, t_end, mass, pr))
                    print(f"[h={h:g} t_end={t_end:.4g} {mass}] probe rtol=1e-8: {fmt_status(pr)}", flush=True)
    table = format_table(rows, probes, version, args)
    print()
    print(table)
    write_text(args.out, table)
    print(f"wrote {args.out}")
    if args.record:
        with open(args.record, "a") as f:
            f.write("\n" + table)
        print(f"appended to {args.record}")
    return rows


HEADER = ("| h [s] | t_end [s] | mass | Exudyn rtol | Exudyn fast [us/step] (load) "
          "| Exudyn default module [us/step] (load) | Exudyn Newton it / Jacobians / drive-UF calls per step "
          "| Exudyn 2 procs [inst-steps/s] (load) | flexwarp [us/step] (load) "
          "| flexwarp Newton it/step | Exudyn/flexwarp time | max abs tip diff, t in [0,1] [mm] "
          "| max abs tip diff, whole run [mm] | min tip z Exudyn [m] | min tip z flexwarp [m] | status |")


def format_row(r):
    ex = r["ex"]
    ex_us = ex["wall"] / max(ex["steps_done"], 1) * 1e6
    dflt = (f"{r['dflt']['wall'] / max(r['dflt']['steps_done'], 1) * 1e6:.0f} ({r['dflt']['load']:.2f})"
            if r["dflt"] else "-")
    thr = (f"{r['thr']['rate']:.4g} ({r['thr']['load']:.2f})" + ("" if r["thr"]["ok"] else " failed")
           if r["thr"] else "-")
    status = []
    if not ex["ok"]:
        status.append("Exudyn " + fmt_status(ex))
    if not r["fw_ok"]:
        status.append(f"flexwarp {r['fw'].failures()[0][1]} at t = {r['fw'].failures()[0][2]:.4g} s")
    sd = max(ex["steps_done"], 1)
    its = f"{ex['newton'] / sd:.2f} / {ex['jacobians'] / sd:.2f} / {ex['uf_calls'] / sd:.1f}"
    return (f"| {r['h']:g} | {r['t_end']:.4g} | {r['mass']} | {r['rtol']:g}{' (retry)' if r['retry'] else ''} "
            f"| {ex_us:.0f} ({ex['load']:.2f}) | {dflt} | {its} | {thr} "
            f"| {r['fw_us']:.0f} ({r['fw_load']:.2f}) | {float(r['fw'].newton_iters.mean()):.2f} "
            f"| {ex_us / r['fw_us']:.2f} | {r['d1'] * 1e3:.3g} | {r['dall'] * 1e3:.3g} | {r['zex']:.5f} "
            f"| {r['zfw']:.5f} | {'; '.join(status) or 'ok'} |")


def self_convergence(rows):
    """Each code's own time-step error: max |tip(h) - tip(h_min)| for every coarser h, same mass and t_end."""
    lines = []
    for mass in dict.fromkeys(r["mass"] for r in rows):
        for t_end in dict.fromkeys(r["t_end"] for r in rows):
            rs = {}
            for r in rows:  # first row per h (the one at the main tolerance, or its retry if that one failed)
                if r["mass"] == mass and r["t_end"] == t_end and (r["h"] not in rs or not rs[r["h"]]["ex"]["ok"]):
                    rs[r["h"]] = r
            if len(rs) < 2:
                continue
            hmin = min(rs)
            ref = rs[hmin]
            t_ex_ref = ref["tip_ex"][:, 0]
            for h in sorted(rs)[1:]:
                r = rs[h]
                d_ex = tip_difference(t_ex_ref, ref["tip_ex"][:, 1:], r["tip_ex"])
                d_fw = tip_difference(ref["fw"].t, ref["fw"].tip[0], np.c_[r["fw"].t, r["fw"].tip[0]])
                upto = min(r["tip_ex"][-1, 0], ref["tip_ex"][-1, 0])
                cut = "" if (r["ex"]["ok"] and ref["ex"]["ok"]) else f" (up to t = {upto:.4g} s)"
                retry = (" (rtol " + "/".join(f"{x['rtol']:g}" for x in (r, ref)) + ")"
                         if r["retry"] or ref["retry"] else "")
                lines.append(f"{mass}, t_end = {t_end:.4g}: h = {h:g} vs {hmin:g}: Exudyn {d_ex * 1e3:.3g} mm"
                             f"{cut}{retry}, flexwarp {d_fw * 1e3:.3g} mm")
    if not lines:
        return ""
    return ("\nTime-step error of each code (max abs difference of its own tip trajectories between step sizes, "
            "whole run): " + "; ".join(lines) + ".\n")


def format_table(rows, probes, version, args):
    from flexwarp.provenance import git_commit

    model = model_label()
    sep = "|" + "|".join(["---"] * (HEADER.count("|") - 1)) + "|"
    head = (
        f"{HEADING}\n\n"
        f"Device {cpu_model()} ({os.cpu_count()} cores, shared), commit {git_commit()}, Exudyn {version}, "
        f"{time.strftime('%Y-%m-%d')}. Generated by `bench/peer_exudyn.py`.\n\n"
        f"Settings: two-link {model} ({ELEMENTS} elements per link), drive q1 = t - sin t, joint 2 passive, "
        f"gravity -9.81 z; "
        f"one instance; generalized-alpha rho_inf = {args.rho_inf} in both codes, index 3, fixed step. Exudyn: "
        f"ObjectBeamGeometricallyExact on NodeRigidBodyEP nodes, GenericJoint drive via a Python offsetUserFunction, "
        f"{'full' if args.full_newton else 'modified (default)'} Newton, relative residual tolerance {args.rtol:g} "
        f"(rows marked retry: {args.retry_rtol:g}, run after a failure at {args.rtol:g}), "
        f"absolute {args.atol:g}, max 25 iterations, {args.linear_solver}, 1 thread; time = wall of "
        f"`mbs.SolveDynamic` / steps ('fast' = exudynCPPfast, the AVX2 module without range checks). flexwarp: "
        f"`two_link.run({model!r}, dt=h, t_end=T, inertia=mass)` on the Warp CPU backend, steady-state wall_s / steps, "
        f"weighted-increment Newton test atol 1e-10, rtol 1e-8, full Newton. Times are the best of {args.repeats}; "
        f"(load) = 1-min load average when that run started. mass 'lumped': Exudyn beams with zero inertia plus an "
        f"ObjectRigidBody per node with (L_e/2)(rho A, rho J, rho I, rho I) per adjacent element vs flexwarp's "
        f"default lumped inertia; 'consistent': Exudyn's own beam inertia (consistent, linear shape functions) vs "
        f"flexwarp's consistent inertia. 2 procs = two Exudyn processes in parallel, one instance each, started by "
        f"a barrier; instance-steps / wall of both.\n\n")
    body = HEADER + "\n" + sep + "\n" + "\n".join(format_row(r) for r in rows) + "\n"
    tail = self_convergence(rows)
    if probes:
        tail += "\nRobustness probe, Exudyn relative Newton tolerance 1e-8 (flexwarp's rtol), fixed step, fast module: "
        tail += "; ".join(f"h = {h:g}, t_end = {t:.4g}, {m}: {fmt_status(p)}" for h, t, m, p in probes) + ".\n"
    return head + body + tail


if __name__ == "__main__":
    main()
