"""Rigid double pendulum: flexwarp's nodal (RR-style) and joint-coordinate solvers against Newton 1.8's Featherstone
and XPBD solvers, world-steps per second at equal batch on one device, and the tip error of each against a scipy
reference at t_end.

The pendulum is bench/peers_pendulum.py's (the same as bench/peers_gpu.py's case 1): flexwarp's two RR links (rigid
aluminium tubes, 1.5 m), joints about z, gravity (0, -9.81, 0), released at rest from the horizontal; reference its
ODE by scipy's DOP853 at rtol 1e-12. Newton's part skips itself with a line when `newton` is not installed (nothing is
installed at run time). On the CPU every Warp launch runs on one thread, so the CPU rows are one-core numbers for
every code. Compile/capture time (the warm-up steps) is reported apart from the steady state; the steady state is
timed by wall clock and by process CPU time (the machine may be shared: the 1-minute load average is printed).

  python bench/rigid_vs_featherstone.py --device cpu --batches 64,1024
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import warp as wp

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp.provenance import device_name, git_commit
from flexwarp.solver import SolverOptions
from flexwarp.solver.rigid_tree import make_solver

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peers_pendulum as pend  # noqa: E402  (the pendulum, its Newton model and its scipy reference)


def timed(step, n_warm, n_steps, device):
    """(warm-up wall [s], steady wall [s], steady process CPU [s]) of n_warm then n_steps calls of step()."""
    t0 = time.perf_counter()
    for _ in range(n_warm):
        step()
    wp.synchronize_device(device)
    warm = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n_steps):
        step()
    wp.synchronize_device(device)
    return warm, time.perf_counter() - t0, time.process_time() - c0


def run_flexwarp(coordinates, batch, a):
    builder, tip_node, tip_off = pend.flexwarp_builder()
    model, state = builder.finalize(batch=batch, device=a.device)
    sim = make_solver(model, SolverOptions(dt=a.dt, rho_inf=a.rho_inf), coordinates=coordinates)
    n_total = int(round(a.t_end / a.dt))
    t0 = time.perf_counter()
    sim.initialize(state)
    init = time.perf_counter() - t0
    warm, wall, cpu = timed(lambda: sim.step(state), a.warm, n_total - a.warm, a.device)
    pose = state.pose.numpy()[:, tip_node]
    tip = pose[:, :3, 3] + pose[:, :3, :3] @ tip_off
    ok = int((state.status.numpy() == 0).sum())
    label = "flexwarp RR nodal (SE(3) nodes + multipliers)" if coordinates == "nodal" else \
        "flexwarp RR joint coordinates"
    return dict(code=label, settings=f"gen-alpha rho {a.rho_inf}, float64, iters "
                f"{state.newton_iters.numpy().mean():.2f}, ok {ok}/{batch}", warm=init + warm, wall=wall, cpu=cpu,
                steps=n_total - a.warm, tip=tip)


def run_newton(newton, kind, batch, a):
    model, length = pend.cached_newton_model(newton, wp, batch, a.device)
    if kind == "featherstone":
        solver = newton.solvers.SolverFeatherstone(model, angular_damping=0.0)
        settings = "semi-implicit, float32, angular_damping 0"
    else:
        solver = newton.solvers.SolverXPBD(model, iterations=a.xpbd_iterations)
        settings = f"XPBD, {a.xpbd_iterations} iterations, float32"
    s = [model.state(), model.state()]
    ctl = model.control()
    newton.eval_fk(model, model.joint_q, model.joint_qd, s[0])

    def two_steps():  # s0 -> s1 -> s0 keeps the buffers in place (a graph can replay it)
        for i in (0, 1):
            s[i].clear_forces()
            solver.step(s[i], s[1 - i], ctl, None, a.dt)

    n_total = int(round(a.t_end / a.dt)) // 2
    t0 = time.perf_counter()
    step = two_steps
    two_steps()
    if wp.get_device(a.device).is_cuda:
        with wp.ScopedCapture(device=a.device) as cap:
            two_steps()
        step = lambda: wp.capture_launch(cap.graph)  # noqa: E731
        settings += ", CUDA graph"
    first = time.perf_counter() - t0
    warm, wall, cpu = timed(step, max(a.warm // 2 - 2, 0), n_total - max(a.warm // 2, 2), a.device)
    bq = s[0].body_q.numpy().reshape(batch, 2, 7)[:, 1]
    tip = pend._transform_point(bq.astype(np.float64), (length / 2, 0.0, 0.0))
    name = "Newton 1.8 SolverFeatherstone" if kind == "featherstone" else "Newton 1.8 SolverXPBD"
    return dict(code=name, settings=settings, warm=first + warm, wall=wall, cpu=cpu,
                steps=2 * (n_total - max(a.warm // 2, 2)), tip=tip)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0")
    p.add_argument("--batches", default="1,64,1024", help="comma-separated batch sizes (worlds)")
    p.add_argument("--dt", type=float, default=1e-3, help="time step of every code [s]")
    p.add_argument("--t-end", type=float, default=1.0, help="simulated time; the tip error is taken there [s]")
    p.add_argument("--warm", type=int, default=10, help="warm-up steps (compile, capture) not timed")
    p.add_argument("--rho-inf", type=float, default=0.5, help="flexwarp's generalized-alpha rho_inf")
    p.add_argument("--xpbd-iterations", type=int, default=2, help="Newton XPBD iterations per step")
    p.add_argument("--codes", default="nodal,joint,featherstone,xpbd", help="comma-separated subset to run")
    return p.parse_args(argv)


def main(argv=None):
    a = parse_args(argv)
    wp.init()
    ref = pend.reference_tip(a.t_end)
    try:
        import newton
    except ImportError:
        newton = None
    print(f"### rigid double pendulum: {device_name(a.device)}, commit {git_commit()}, warp {wp.__version__}, "
          f"newton {getattr(newton, '__version__', 'absent')}, {time.strftime('%Y-%m-%d %H:%M')}, "
          f"1-min load {os.getloadavg()[0]:.2f}\n")
    print(f"h = {a.dt:g} s for every code, t_end = {a.t_end:g} s, {a.warm} warm-up steps (compile/capture) apart; "
          "one CPU thread per Warp launch on the CPU. Tip error: max over instances of |tip - scipy| at t_end.\n")
    print("| code | settings | batch | world-steps/s (wall) | world-steps/s (CPU time) | warm-up [s] | "
          "|tip - ref| [m] |")
    print("|---|---|---|---|---|---|---|")
    codes = a.codes.split(",")
    if newton is None and ({"featherstone", "xpbd"} & set(codes)):
        print("(newton is not installed: its rows are skipped)")
    for batch in (int(x) for x in a.batches.split(",")):
        for code in codes:
            if code in ("nodal", "joint"):
                r = run_flexwarp(code, batch, a)
            elif newton is not None:
                r = run_newton(newton, code, batch, a)
            else:
                continue
            err = np.abs(r["tip"] - ref).max()
            print(f"| {r['code']} | {r['settings']} | {batch} | {batch * r['steps'] / r['wall']:.4g} | "
                  f"{batch * r['steps'] / max(r['cpu'], 1e-9):.4g} | {r['warm']:.2f} | {err:.2e} |", flush=True)
    print(f"\nreference tip at t_end: {ref} m; load after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
