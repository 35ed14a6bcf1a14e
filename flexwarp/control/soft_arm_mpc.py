"""MPPI on the tendon tensions of the soft arm (flexwarp.scenes.soft_arm, issue 15 item 3c): the plant and the
controller's cheaper model (fewer elements, a longer step, other damping), rollouts from the plants' state through
the Replicator (node i of the model's beam is node i e_p / e_c of the plant's), the tip-tracking stage cost on the
device, and a closed-loop run.

    c = h [ w_track |p - g|^2 + w_vel |u_tip|^2 + w_effort |T / T_max|^2 ]   (last step of a horizon: h + terminal)
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import torch
import warp as wp

from flexwarp.control.costs import FAIL_COST
from flexwarp.control.mppi import MPPI
from flexwarp.control.replicate import NodeMap, Replicator
from flexwarp.errors import InputError
from flexwarp.scenes.soft_arm import SoftArmSpec, soft_arm
from flexwarp.solver import GeneralizedAlpha, SolverOptions


@wp.kernel
def soft_tip_cost(
    # Model:
    tip_node: int,
    h: wp.float64,
    w_track: wp.float64,
    w_vel: wp.float64,
    w_effort: wp.float64,
    t_max: wp.float64,
    n_tendon: int,
    k_rep: int,
    # Data in:
    pose_in: wp.array2d(dtype=wp.mat44d),
    v_in: wp.array2d(dtype=wp.float64),
    tension_in: wp.array2d(dtype=wp.float64),
    status_in: wp.array(dtype=wp.int32),
    target_in: wp.array(dtype=wp.vec3d),
    # Data out:
    cost_out: wp.array(dtype=wp.float64),
):
    r = wp.tid()
    hm = pose_in[r, tip_node]
    g = target_in[r // k_rep]
    ex = hm[0, 3] - g[0]
    ey = hm[1, 3] - g[1]
    ez = hm[2, 3] - g[2]
    b = 6 * tip_node
    sp = v_in[r, b] * v_in[r, b] + v_in[r, b + 1] * v_in[r, b + 1] + v_in[r, b + 2] * v_in[r, b + 2]
    eff = wp.float64(0.0)
    for i in range(n_tendon):
        x = tension_in[r, i] / t_max
        eff = eff + x * x
    c = w_track * (ex * ex + ey * ey + ez * ez) + w_vel * sp + w_effort * eff
    if status_in[r] != 0:
        c = c + wp.float64(FAIL_COST)
    cost_out[r] = cost_out[r] + h * c


@dataclass
class SoftConfig:
    elements: int = 20
    h: float = 5.0e-3
    damping: float = 0.0  # Rayleigh-free: the arm's own material has none; rho_inf damps numerically
    rho_inf: float = 0.5


class SoftArm:
    """Batched soft arm with four tendons (no gravity); State.tendon_tension is the input [N]."""

    def __init__(self, cfg: SoftConfig, batch: int, device: str = "cpu"):
        self.cfg = cfg
        self.spec = SoftArmSpec(elements=cfg.elements, actuation="tendon", segments=1)  # segments: curvature only
        b, self.handles = soft_arm(self.spec)
        self.model, self.state = b.finalize(batch=batch, device=device)
        self.sim = GeneralizedAlpha(self.model, SolverOptions(dt=cfg.h, rho_inf=cfg.rho_inf))
        self.sim.initialize(self.state)
        self.batch, self.device, self.tip_node = batch, device, self.handles.tip_node
        self.n_tendon = len(self.handles.tendons)
        self.tension = wp.to_torch(self.state.tendon_tension)

    def tip(self) -> np.ndarray:
        return self.state.pose.numpy()[:, self.tip_node, :3, 3].copy()


class SoftRollouts:
    """K rollouts per plant of the controller's soft-arm model (same interface as flexwarp.control.Rollouts)."""

    def __init__(self, plant: SoftArm, ctrl_cfg: SoftConfig, k: int, t_max: float, w=(100.0, 0.1, 1.0),
                 terminal: float = 0.2):
        ep, ec = plant.cfg.elements, ctrl_cfg.elements
        if ep % ec:
            raise InputError(f"plant elements ({ep}) must be a multiple of the controller's ({ec})")
        self.plant, self.p, self.k, self.t_max, self.w, self.terminal = plant, plant.batch, int(k), t_max, w, terminal
        self.arm = SoftArm(ctrl_cfg, self.p * self.k, plant.device)
        self.n_inputs = plant.n_tendon
        node_of = np.arange(ec + 1) * (ep // ec)
        nmap = NodeMap.nodes(plant.state, self.arm.state, node_of, 0)
        self.replicate = Replicator(plant.state, self.arm.state, self.k, nmap)
        self.cost = wp.zeros(self.p * self.k, dtype=wp.float64, device=plant.device)
        self.cost_t = wp.to_torch(self.cost)

    def evaluate(self, u, targets, hold: int) -> torch.Tensor:
        p, k, a = self.p, self.k, self.arm
        n = u.shape[2] * hold
        if u.shape[:2] != (p, k) or targets.shape != (p, n, 3):
            raise InputError("soft-arm rollouts: control sequences (P, K, H, tendons), targets (P, H hold, 3)")
        self.replicate(self.plant.state, a.state)
        self.cost.zero_()
        flat = u.reshape(p * k, u.shape[2], self.n_inputs)
        for i in range(n):
            a.tension.copy_(flat[:, i // hold])
            a.sim.step(a.state)
            tg = wp.from_torch(targets[:, i].contiguous(), dtype=wp.vec3d)
            wt = a.cfg.h + (self.terminal if i == n - 1 else 0.0)
            st = a.state
            wp.launch(soft_tip_cost, dim=p * k,
                      inputs=[a.tip_node, wt, *map(float, self.w), float(self.t_max), self.n_inputs, k, st.pose,
                              st.v, st.tendon_tension, st.status, tg], outputs=[self.cost], device=a.device)
        return self.cost_t.view(p, k)


def circle_target(t, center=(0.0, 0.8, 0.0), radius=0.25, omega=2 * math.pi / 4.0) -> np.ndarray:
    """Target on a circle in the x-z plane in front of the arm (the arm lies along +y), (len(t), 3)."""
    t = np.atleast_1d(t)
    return np.stack([center[0] + radius * np.cos(omega * t), np.full_like(t, center[1]),
                     center[2] + radius * np.sin(omega * t)], axis=1)


def run_soft_tracking(plant_cfg: SoftConfig, ctrl_cfg: SoftConfig | None, duration: float, hold: int = 5,
                      horizon: int = 8, k: int = 32, t_max: float = 400.0, sigma: float = 60.0, batch: int = 1,
                      device: str = "cpu", seed: int = 0):
    """Closed loop: MPPI on the tendon tensions (ctrl_cfg None: zero tensions, the do-nothing reference). Returns
    (t (T,), tip (T, P, 3), target (T, 3), tension (T, P, 4), stats)."""
    plant = SoftArm(plant_cfg, batch, device)
    control_dt = hold * (ctrl_cfg.h if ctrl_cfg else plant_cfg.h)
    sub = int(round(control_dt / plant_cfg.h))
    mp = None
    if ctrl_cfg is not None:
        ro = SoftRollouts(plant, ctrl_cfg, k, t_max)
        mp = MPPI(ro, horizon, hold, sigma, t_max, seed=seed, u_min=0.0)
        dev = mp.u_nom.device
    ts, tips, tens = [0.0], [plant.tip()], [np.zeros((batch, plant.n_tendon))]
    t_ctrl = t_plant = 0.0
    for i in range(int(round(duration / control_dt))):
        t = i * control_dt
        w0 = time.perf_counter()
        if mp is not None:
            tg = circle_target(t + ctrl_cfg.h * np.arange(1, horizon * hold + 1))
            plant.tension.copy_(mp(torch.as_tensor(np.repeat(tg[None], batch, axis=0), device=dev)))
        w1 = time.perf_counter()
        for s in range(sub):
            plant.sim.step(plant.state)
            ts.append(t + (s + 1) * plant_cfg.h)
            tips.append(plant.tip())
            tens.append(plant.tension.cpu().numpy().copy())
        t_ctrl, t_plant = t_ctrl + w1 - w0, t_plant + time.perf_counter() - w1
    t = np.asarray(ts)
    tip, target = np.asarray(tips), circle_target(t)
    err = np.linalg.norm(tip - target[:, None], axis=-1)
    n_ctrl = int(round(duration / control_dt))
    stats = {"tracking_rms_m": float(np.sqrt((err**2).mean(axis=0)).mean()),
             "tracking_rms_last_3_quarters_m": float(np.sqrt((err[t >= duration / 4] ** 2).mean(axis=0)).mean()),
             "final_error_m": float(err[-1].mean()),
             "control_steps_per_s": n_ctrl / max(t_ctrl, 1e-12) if mp else float("nan"),
             "rollouts_per_s": n_ctrl * batch * k / max(t_ctrl, 1e-12) if mp else float("nan"),
             "real_time_factor": duration / max(t_ctrl + t_plant, 1e-12),
             "failed_plants": int((plant.state.status.numpy() != 0).sum())}
    return t, tip, target, np.asarray(tens), stats


def coarse(cfg: SoftConfig, elements: int, h: float) -> SoftConfig:
    return replace(cfg, elements=elements, h=h)
