"""Controller rate of flexwarp.control (issue 15 item 3): P plants (FF10 at h = 1e-3 s), each with its own
controller in one batch, on the payload task. MPPI: K rollouts per plant of the cheap model (FF2 at h = 1e-2 s,
payload and damping +20 %) over the horizon, i.e. one batch of P K rollouts; adjoint MPC: one gradient of the
horizon per control step (batch P). Compile time is excluded (one warm-up control step before timing).
Prints and writes (--out DIR: control_rate.md, control_rate.json) one table: device, commit, plants, rollouts,
control steps per second, rollouts per second, rollout steps per second, real-time factor of the closed loop.

    python bench/control_rate.py [--device cuda:0] [--plants 1 2 4] [--rollouts 32] [--steps 3] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from flexwarp.control import AdjointController, Arm, ArmConfig, CostWeights, MPPIController, StudyConfig, Task
from flexwarp.control.study import torch_stream
from flexwarp.io import atomic
from flexwarp.provenance import device_name, git_commit
from flexwarp.runtime import init_warp


def _time_loop(plant: Arm, ctl, cfg: StudyConfig, steps: int):
    """Wall time of `steps` control steps in the controller and in the plant's substeps (after one warm-up)."""
    sub = int(round(cfg.control_dt / plant.cfg.h))
    t_ctrl = t_plant = 0.0
    for i in range(steps + 1):
        t0 = time.perf_counter()
        u = ctl.act(i * cfg.control_dt)
        t1 = time.perf_counter()
        for _ in range(sub):
            f = ctl.substep_force() if hasattr(ctl, "substep_force") else u
            plant.views["joint_force"][:, :2] = torch.as_tensor(f, device=plant.views["q"].device)
            plant.sim.step(plant.state)
        plant.views["q"].sum().item()  # synchronise
        t2 = time.perf_counter()
        if i:  # the first control step compiles
            t_ctrl, t_plant = t_ctrl + t1 - t0, t_plant + t2 - t1
    return t_ctrl / steps, t_plant / steps


def bench_one(method: str, plants: int, k: int, cfg: StudyConfig, steps: int, device: str) -> dict:
    task = Task("payload")
    plant = Arm(cfg.plant, plants, device)
    plant.static_start(task.q0)
    if method == "mppi":
        ctl = MPPIController(plant, task, cfg.ctrl_config(False), k, cfg.horizon, cfg.hold, cfg.sigma, cfg.u_limit,
                             cfg.weights, mode=cfg.mppi_mode, kp=cfg.kp, kd=cfg.kd, init=cfg.mppi_init)
        per_step = plants * k
    else:
        ctl = AdjointController(plant, task, cfg.ctrl_config(False), cfg.horizon, cfg.hold, cfg.u_limit, cfg.weights,
                                cfg.grad_iters)
        per_step, k = plants * cfg.grad_iters, 1
    tc, tp = _time_loop(plant, ctl, cfg, steps)
    h_steps = cfg.horizon * cfg.hold
    return {"method": method, "plants": plants, "rollouts_per_plant": k, "horizon_steps": h_steps,
            "control_s": tc, "plant_s": tp, "control_steps_per_s": 1 / tc, "rollouts_per_s": per_step / tc,
            "rollout_steps_per_s": per_step * h_steps / tc, "real_time_factor": cfg.control_dt / (tc + tp)}


def table(rows, device: str) -> str:
    head = (f"device: {device_name(device)}; commit {git_commit()}; plant FF10 h = 1e-3 s, controller model FF2 "
            f"h = 1e-2 s (+20 % payload and damping), control every 0.05 s\n\n")
    lines = ["| method | plants | rollouts/plant | horizon steps | control steps/s | rollouts/s | rollout steps/s "
             "| plant s/ctrl step | RTF |", "|" + " --- |" * 9]
    for r in rows:
        lines.append(f"| {r['method']} | {r['plants']} | {r['rollouts_per_plant']} | {r['horizon_steps']} | "
                     f"{r['control_steps_per_s']:.3g} | {r['rollouts_per_s']:.3g} | {r['rollout_steps_per_s']:.3g} | "
                     f"{r['plant_s']:.3g} | {r['real_time_factor']:.3g} |")
    return head + "\n".join(lines)


def _bench_all(args, cfg) -> list:
    rows = []
    for p in args.plants:
        rows.append(bench_one("mppi", p, args.rollouts, cfg, args.steps, args.device))
        if p <= args.adjoint_max_plants:
            rows.append(bench_one("adjoint_mpc", p, 1, cfg, args.steps, args.device))
        print(table(rows[-2:] if p <= args.adjoint_max_plants else rows[-1:], args.device).split("\n\n")[1],
              flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--plants", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--rollouts", type=int, default=32, help="MPPI rollouts per plant")
    ap.add_argument("--adjoint-max-plants", type=int, default=4, help="adjoint MPC only up to this many plants")
    ap.add_argument("--steps", type=int, default=3, help="timed control steps")
    ap.add_argument("--out", default=None, help="folder for control_rate.md / control_rate.json")
    args = ap.parse_args(argv)
    init_warp()
    cfg = StudyConfig(plant=ArmConfig(elements=10, h=1e-3), weights=CostWeights(), device=args.device)
    with torch_stream(args.device):
        rows = _bench_all(args, cfg)
    text = table(rows, args.device)
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        atomic.write_text(out / "control_rate.md", text + "\n")
        atomic.write_text(out / "control_rate.json", json.dumps({"device": device_name(args.device),
                                                                 "commit": git_commit(), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
