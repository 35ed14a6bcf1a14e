"""One task, every method: MPPI and adjoint MPC on the cheap mismatched model and on the plant's own model,
joint-space PD, and the open-loop trajectory optimised on the cheap model; the scores of each.
"""
from __future__ import annotations

import contextlib
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from flexwarp.control.arm import Arm, ArmConfig
from flexwarp.control.closed_loop import (
    AdjointController,
    MPPIController,
    OpenLoopController,
    PDController,
    _targets,
    run_closed_loop,
    scores,
)
from flexwarp.control.costs import CostWeights
from flexwarp.control.gradient_mpc import optimise_open_loop
from flexwarp.control.tasks import Task


@dataclass
class StudyConfig:
    """plant: the "real" arm; controller model: plant.mismatched(ctrl_elements, ctrl_h, mismatch). Control every
    hold ctrl_h seconds; horizons in control intervals."""

    plant: ArmConfig = field(default_factory=ArmConfig)
    plants: int = 1
    ctrl_elements: int = 2
    ctrl_h: float = 1.0e-2
    mismatch: float = 1.2
    hold: int = 5
    horizon: int = 16
    rollouts: int = 32
    mppi_mode: str = "target"
    mppi_init: str = "hold"
    sigma: tuple = (0.15, 0.15)  # [rad] in mode "target", [N m] in mode "force"
    u_limit: tuple = (40.0, 20.0)
    temperature: float = 0.1
    grad_iters: int = 1
    open_loop_iters: int = 60
    kp: tuple = (60.0, 30.0)
    kd: tuple = (20.0, 8.0)
    methods: tuple = ("mppi", "mppi_exact", "adjoint_mpc", "pd", "open_loop")
    weights: CostWeights = field(default_factory=CostWeights)
    device: str = "cpu"

    @property
    def control_dt(self) -> float:
        return self.hold * self.ctrl_h

    def ctrl_config(self, exact: bool) -> ArmConfig:
        if exact:  # the plant's own model at the controller's step
            return ArmConfig(self.plant.model, self.plant.elements, self.ctrl_h, self.plant.payload,
                             self.plant.joint_damping)
        return self.plant.mismatched(self.ctrl_elements, self.ctrl_h, self.mismatch)


def _controller(name: str, plant: Arm, task: Task, cfg: StudyConfig):
    w = cfg.weights
    if name in ("mppi", "mppi_exact"):
        return MPPIController(plant, task, cfg.ctrl_config(name == "mppi_exact"), cfg.rollouts, cfg.horizon,
                              cfg.hold, cfg.sigma, cfg.u_limit, w, cfg.temperature, mode=cfg.mppi_mode, kp=cfg.kp,
                              kd=cfg.kd, init=cfg.mppi_init)
    if name == "adjoint_mpc":
        return AdjointController(plant, task, cfg.ctrl_config(False), cfg.horizon, cfg.hold, cfg.u_limit, w,
                                 cfg.grad_iters)
    if name == "pd":
        return PDController(plant, task, cfg.kp, cfg.kd, cfg.u_limit)
    if name == "open_loop":
        n = int(round(task.duration / cfg.control_dt))
        tg = _targets(task, plant.batch, 0.0, n * cfg.hold, cfg.ctrl_h)
        u, _, y = optimise_open_loop(plant, cfg.ctrl_config(False), n, cfg.hold, cfg.u_limit, tg, w,
                                     cfg.open_loop_iters)
        ctl = OpenLoopController(u)
        ctl.model_final_error = float(np.linalg.norm(y[:, -1, :2] - tg[:, -1, :2], axis=1).mean())
        return ctl
    raise ValueError(name)


def torch_stream(device: str):
    """On CUDA, Warp launches go to torch's current stream (the controllers mix torch ops and Warp launches on
    the same arrays); on the CPU nothing."""
    if str(device).startswith("cuda"):
        import warp as wp

        return wp.ScopedStream(wp.stream_from_torch(device))
    return contextlib.nullcontext()


def run_study(task: Task, cfg: StudyConfig) -> dict:
    """{method: (trace, scores)} for cfg.methods."""
    with torch_stream(cfg.device):
        return _run_study(task, cfg)


def _run_study(task: Task, cfg: StudyConfig) -> dict:
    out = {}
    for name in cfg.methods:
        plant = Arm(cfg.plant, cfg.plants, cfg.device)
        task.check(plant.l1 + plant.l2)
        plant.static_start(task.q0)
        t0 = time.perf_counter()
        ctl = _controller(name, plant, task, cfg)
        setup = time.perf_counter() - t0
        tr = run_closed_loop(plant, ctl, task, cfg.control_dt)
        sc = scores(tr, task, plant.l1, plant.l2)
        sc["setup_s"] = setup  # controller construction (the open-loop optimisation, compile on first use)
        if hasattr(ctl, "model_final_error"):  # what the open-loop plan reaches on the model it was optimised on
            sc["final_error_on_own_model_m"] = ctl.model_final_error
        out[name] = (tr, sc)
    return out


def summary(task: Task, cfg: StudyConfig, results: dict) -> dict:
    c = asdict(cfg)
    return {"task": asdict(task), "config": {k: v for k, v in c.items() if k != "weights"},
            "weights": c["weights"], "methods": {k: v[1] for k, v in results.items()}}


def score_table(results: dict) -> str:
    """Markdown table of the scores."""
    cols = [("tracking_rms_m", "tracking RMS [m]"), ("final_error_m", "final error [m]"),
            ("error_last_window_m", "mean error last window [m]"),
            ("residual_vibration_m", "residual p-p [m]"), ("max_deflection_m", "max defl. [m]"),
            ("bound_violation_time_s", "over bound [s]"), ("control_steps_per_s", "ctrl steps/s"),
            ("rollouts_per_s", "rollouts/s"), ("real_time_factor", "RTF")]
    lines = ["| method | " + " | ".join(c[1] for c in cols) + " |", "|" + " --- |" * (len(cols) + 1)]
    for name, (_, s) in results.items():
        vals = [s[k] for k, _ in cols]
        lines.append(f"| {name} | " + " | ".join(f"{v:.4g}" if np.isfinite(v) else "-" for v in vals) + " |")
    return "\n".join(lines)
