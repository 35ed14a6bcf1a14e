"""SoftArmEnv: the 3D tracking task of Elastica-RL case 1 on flexwarp's soft arm (flexwarp.scenes.soft_arm), a
batched gymnasium VectorEnv with torch tensors (the conventions of flexwarp.envs.manipulator_env: batch first,
autoreset in the same step, reset masks, failures per instance). docs/soft_arm.md.

Task (Naughton et al. 2021, case 1; GazzolaLab/Elastica-RL-control Case1): the tip of the clamped arm follows a
target moving at constant speed (0.5 m/s) in a box, which draws a new direction every 0.7 s (500 of their
control steps of 7 x 2e-4 s) and is reflected by the box walls (flexwarp.envs.moving_target); episodes of 10 s.
Reward as there: -|tip - target|^2, +0.5 within 0.1 m, +1.5 more within 0.05 m; a failed instance gets
-failure_penalty and is reset.

Actuation (the action, clipped to its Box):
  tendon     four tendon tensions [N] in [0, max_tension] (tendons at 0, 90, 180, 270 degrees about the axis,
             from the section's local y; they end at the tip) -> State.tendon_tension;
  curvature  two rest curvatures (kappa_y, kappa_z) [1/m] per segment of consecutive elements, in
             [-max_curvature, max_curvature] -> State.strain_input (the muscle-like drive of case 1, which uses
             splines of distributed couples).
Observation (B, 3 n_obs + 9): positions of n_obs arm nodes evenly spread from base to tip (case 1: 11), tip
velocity, target position, target velocity. info: "distance", "failure", "_failure", "failure_reason",
"newton_iters", "target"; when an episode ended "final_obs"/"_final_obs", "episode"/"_episode".
"""
from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import torch
import warp as wp
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from flexwarp.envs.failures import failure_codes, failure_reasons
from flexwarp.envs.moving_target import MovingTarget
from flexwarp.envs.observation import numpy_dtype
from flexwarp.errors import InputError
from flexwarp.scenes.soft_arm import SoftArmSpec, add_obstacle_contact, soft_arm
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

CASE1_BOX = (-0.6, 0.6, 0.3, 0.9, -0.6, 0.6)  # target box of case 1 [m] (arm along +y from the origin)


def _count(name, value, low=1) -> int:
    if isinstance(value, bool) or not (isinstance(value, (int, np.integer)) and value >= low):
        raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _positive(name, value) -> float:
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def reset_mask(options, num_envs, device):
    """Bool (B,) mask from options["reset_mask"] or options["env_ids"] (None: reset all)."""
    if not options:
        return None
    if options.get("reset_mask") is not None:
        m = options["reset_mask"]
        m = torch.as_tensor(m if torch.is_tensor(m) else np.asarray(m), device=device).to(torch.bool).reshape(-1)
        if m.numel() != num_envs:
            raise InputError(f"reset_mask must have {num_envs} entries, got {m.numel()}")
        return m
    if options.get("env_ids") is not None:
        ids = torch.as_tensor(options["env_ids"], dtype=torch.long, device=device).reshape(-1)
        if ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= num_envs):
            raise InputError(f"env_ids must lie in 0..{num_envs - 1}, got {options['env_ids']!r}")
        m = torch.zeros(num_envs, dtype=torch.bool, device=device)
        m[ids] = True
        return m
    return None


class SoftArmEnv(VectorEnv):
    """Batched 3D tracking with the soft arm (module doc).

    Args:
      num_envs: batch size B. actuation: "tendon" or "curvature". device: Warp device.
      spec: dict of SoftArmSpec fields (default: case 1's arm; e.g. tip_radius for a tapered arm, gravity).
      segments: curvature segments (curvature actuation). dt, substeps: solver step [s] and steps per action.
      max_tension [N], max_curvature [1/m]: action bounds; defaults: case 1's largest muscle couple (75 N m) as a
        tendon at 0.04 m (1875 N) or as a rest curvature of its arm (75 N m / EI = 1.5 1/m).
      episode_time [s]: time limit (case 1: 10 s).
      target_speed [m/s], target_interval [s], target_box, target_radius [m]: the moving target (case 1).
      failure_penalty: reward of a failed step. state_bound: |observation| above it counts as diverged.
      n_obs: arm nodes in the observation. obs_dtype; rho_inf, max_iter: solver options; seed.
      obstacle: None, or a static obstacle touching the arm: dict(kind="sphere" | "capsule" | "box", position,
        size, rotation=None, stiffness=1e6 [N/m^2 of arm], damping=0 [s/m], friction=0) (flexwarp.contact;
        soft_arm.add_obstacle_contact).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int, actuation: str = "tendon", device: str = "cpu", spec: dict | None = None,
                 segments: int = 4, dt: float = 0.005, substeps: int = 2, max_tension: float = 1875.0,
                 max_curvature: float = 1.5, episode_time: float = 10.0, target_speed: float = 0.5,
                 target_interval: float = 0.7, target_box=CASE1_BOX, target_radius: float = 0.05,
                 failure_penalty: float = 1000.0, state_bound: float = 1e3, n_obs: int = 11,
                 obstacle: dict | None = None, obs_dtype=torch.float32, rho_inf: float = 0.5, max_iter: int = 25,
                 seed: int | None = None):
        if actuation not in ("tendon", "curvature"):
            raise InputError(f"actuation must be 'tendon' or 'curvature', got {actuation!r}")
        self.num_envs = _count("num_envs", num_envs)
        self.substeps = _count("substeps", substeps)
        self.dt = _positive("dt", dt)
        self.actuation = actuation
        try:
            self.spec = SoftArmSpec(**{**(spec or {}), "actuation": actuation, "segments": segments})
        except TypeError as exc:
            raise InputError(f"spec: {exc} (fields: those of flexwarp.scenes.soft_arm.SoftArmSpec)") from None
        self.spec.check()
        self.max_tension, self.max_curvature = _positive("max_tension", max_tension), _positive(
            "max_curvature", max_curvature)
        self.control_dt = self.dt * self.substeps
        self.max_episode_steps = max(1, int(round(_positive("episode_time", episode_time) / self.control_dt)))
        self.failure_penalty, self.state_bound = float(failure_penalty), _positive("state_bound", state_bound)
        self.obs_dtype = obs_dtype
        self.wp_device = wp.get_device(device)
        self.device = wp.device_to_torch(self.wp_device)
        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(seed if seed is not None else int(torch.randint(0, 2**62, (1,)).item()))
        self.target = MovingTarget(self.num_envs, target_box, target_speed, target_interval, target_radius,
                                   self.device, self._gen)
        self._build(rho_inf, max_iter, obstacle)
        n_obs = _count("n_obs", n_obs, 2)
        arm = np.asarray(self.handles.beam.nodes)
        pick = np.unique(np.round(np.linspace(0, arm.size - 1, min(n_obs, arm.size))).astype(int))
        self.obs_nodes = torch.as_tensor(arm[pick], device=self.device)
        self._make_spaces()
        self.episode_return = torch.zeros(self.num_envs, dtype=torch.float64, device=self.device)
        self.episode_length = torch.zeros(self.num_envs, dtype=torch.int64, device=self.device)
        self._needs_reset = True

    # ------------------------------------------------------------------ construction
    def _build(self, rho_inf, max_iter, obstacle):
        builder, self.handles = soft_arm(self.spec)
        if obstacle is not None:
            if not isinstance(obstacle, dict) or "kind" not in obstacle:
                raise InputError(f"obstacle must be a dict with kind, position, size, ..., got {obstacle!r}")
            try:
                add_obstacle_contact(builder, self.handles, **obstacle)
            except TypeError as exc:
                raise InputError(f"obstacle: {exc}") from None
        self.num_act = len(self.handles.tendons) if self.actuation == "tendon" else 2 * self.spec.segments
        self.builder = builder
        self.model, self.state = builder.finalize(batch=self.num_envs, device=str(self.wp_device))
        if any(abs(g) > 0 for g in self.spec.gravity):
            solve_static(self.model, self.state, load_steps=4)  # episodes start at rest under gravity
        self.sim = GeneralizedAlpha(self.model, SolverOptions(dt=self.dt, rho_inf=rho_inf, max_iter=max_iter))
        self.sim.initialize(self.state)
        if self.state.status.numpy().any():
            raise RuntimeError("initial accelerations could not be computed (singular system)")
        self._views = {f.name: wp.to_torch(getattr(self.state, f.name)) for f in fields(self.state)}
        self._template = self.state.copy()
        self._tviews = {f.name: wp.to_torch(getattr(self._template, f.name)) for f in fields(self._template)}
        self._input = self._views["tendon_tension" if self.actuation == "tendon" else "strain_input"]
        self._tip = self.handles.tip_node

    def _make_spaces(self):
        lim = self.max_tension if self.actuation == "tendon" else self.max_curvature
        lo = 0.0 if self.actuation == "tendon" else -lim
        self.action_low = torch.full((self.num_act,), lo, dtype=torch.float64, device=self.device)
        self.action_high = torch.full((self.num_act,), lim, dtype=torch.float64, device=self.device)
        dt = numpy_dtype(self.obs_dtype)
        self.obs_dim = 3 * self.obs_nodes.numel() + 9
        self.single_observation_space = Box(-np.inf, np.inf, shape=(self.obs_dim,), dtype=dt)
        self.single_action_space = Box(np.float32(lo).astype(dt), np.float32(lim).astype(dt), shape=(self.num_act,),
                                       dtype=dt)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    # ------------------------------------------------------------------ physics views
    @property
    def tip(self) -> torch.Tensor:
        """Tip position [m], (B, 3) (a view of State.pose)."""
        return self._views["pose"][:, self._tip, :3, 3]

    @property
    def tip_velocity(self) -> torch.Tensor:
        """Tip velocity in the inertial frame [m/s], (B, 3)."""
        rot = self._views["pose"][:, self._tip, :3, :3]
        u = self._views["v"][:, 6 * self._tip : 6 * self._tip + 3]
        return (rot @ u.unsqueeze(-1)).squeeze(-1)

    @property
    def applied_action(self) -> torch.Tensor:
        """The clipped action acting now (B, num_act): tensions [N] or curvatures [1/m] (a view of the State)."""
        return self._input[:, : self.num_act]

    def distance(self) -> torch.Tensor:
        return torch.linalg.vector_norm(self.tip - self.target.position, dim=1)

    def _obs64(self) -> torch.Tensor:
        nodes = self._views["pose"][:, self.obs_nodes, :3, 3].reshape(self.num_envs, -1)
        return torch.cat([nodes, self.tip_velocity, self.target.position, self.target.velocity], dim=1)

    def observe(self) -> torch.Tensor:
        return self._obs64().to(self.obs_dtype)

    # ------------------------------------------------------------------ gymnasium API
    def _reset_rows(self, rows: torch.Tensor):
        if rows.numel() == 0:
            return
        for name, view in self._views.items():
            view[rows] = self._tviews[name][rows]
        self.target.reset(rows)
        self.episode_return[rows] = 0
        self.episode_length[rows] = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Resets all instances, or those of options["reset_mask"] / options["env_ids"] (the first reset covers
        all). Returns (obs, info)."""
        if seed is not None:
            super().reset(seed=int(seed))
            self._gen.manual_seed(int(seed))
        mask = reset_mask(options, self.num_envs, self.device)
        if mask is None or self._needs_reset:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        self._reset_rows(mask.nonzero().flatten())
        self._needs_reset = False
        return self.observe(), {"target": self.target.position.clone(), "_reset": mask}

    def _reward(self, dist: torch.Tensor) -> torch.Tensor:
        return -dist * dist + 0.5 * (dist <= 0.1) + 1.5 * (dist <= 0.05)

    def step(self, actions):
        """Applies `actions` (B, num_act) clipped to the action Box for substeps * dt; returns (obs, reward,
        terminated, truncated, info); finished instances are reset in the same step."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        a = torch.as_tensor(actions, device=self.device).to(torch.float64)
        if a.shape != (self.num_envs, self.num_act):
            raise InputError(f"action must have shape {(self.num_envs, self.num_act)}, got {tuple(a.shape)}")
        torch.clamp(torch.nan_to_num(a, nan=0.0), self.action_low, self.action_high, out=self._input[:, : self.num_act])
        for _ in range(self.substeps):
            self.sim.step(self.state)
        self.target.advance(self.control_dt)
        obs64 = self._obs64()
        failure = failure_codes(self._views["status"], obs64, self._views["v"], self.state_bound)
        failed = failure != 0
        dist = self.distance()
        reward = torch.where(failed, torch.full_like(dist, -self.failure_penalty), self._reward(dist))
        self.episode_return += reward
        self.episode_length += 1
        terminated = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        truncated = (self.episode_length >= self.max_episode_steps) | failed
        info = {"distance": dist.to(self.obs_dtype), "failure": failure, "_failure": failed,
                "failure_reason": failure_reasons(failure), "newton_iters": self._views["newton_iters"].clone(),
                "target": self.target.position.clone()}
        if bool(truncated.any()):
            info["final_obs"], info["_final_obs"] = obs64.to(self.obs_dtype), truncated.clone()
            info["episode"] = {"r": self.episode_return.to(self.obs_dtype, copy=True),
                               "l": self.episode_length.clone()}
            info["_episode"] = truncated.clone()
            self._reset_rows(truncated.nonzero().flatten())
            obs = self.observe()
        else:
            obs = obs64.to(self.obs_dtype)
        return obs, reward.to(self.obs_dtype), terminated, truncated, info
