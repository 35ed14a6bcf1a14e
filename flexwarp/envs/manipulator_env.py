"""The batched manipulator environment: a gymnasium VectorEnv over a batched Model/State and the solver.

Every call to `step` applies one action per instance (see flexwarp.envs.control), advances all instances by
`substeps` solver steps and returns torch tensors with the batch first: `obs, reward, terminated, truncated,
info`. Episodes end per instance and are reset automatically in the same step (gymnasium AutoresetMode.SAME_STEP:
the returned observation of a finished instance is its first observation of the next episode; the last one is in
info["final_obs"]). An instance whose Newton solve fails or whose state becomes non-finite is truncated, flagged
in info["failure"] and reset; the others are not affected (every solver kernel works per instance, and the env
only touches the rows it resets).

The State arrays are shared with torch through `wp.to_torch` views (on the CPU they alias the same memory), so
the control law writes the applied torques straight into State.joint_force and observations are read from
State.pose / State.q / State.v without copies. The clipped action lives in a torch buffer that Warp sees through
`wp.from_torch` (`action_buffer` / `action_buffer_wp`).

Observation layout: flexwarp.envs.observation; rewards: flexwarp.envs.rewards; failure codes:
flexwarp.envs.failures. info of `step`: "failure" (B,) int (0 none, 1-3 solver Status, 4 non-finite
observation, 5 state bound exceeded), "_failure" mask, "failure_reason" (B strings), "fail_time", "distance",
"deflection" (norm), "newton_iters"; when an episode ended: "final_obs"/"_final_obs" and "episode" {"r", "l"}/
"_episode" (gymnasium RecordEpisodeStatistics style).
"""
from __future__ import annotations

import math
from dataclasses import fields
from typing import Callable

import numpy as np
import torch
import warp as wp
from gymnasium.vector import AutoresetMode, VectorEnv

from flexwarp.envs import control as ctl
from flexwarp.envs.failures import failure_codes, failure_reasons
from flexwarp.envs.observation import make_spaces, numpy_dtype, observation, observation_slices, tip_terms
from flexwarp.envs.rewards import default_reward, penalize_failures, user_reward
from flexwarp.envs.scene import as_scene
from flexwarp.envs.settle import StaticSettler
from flexwarp.errors import InputError
from flexwarp.solver import GeneralizedAlpha, SolverOptions


def _check_count(name: str, value) -> int:
    if not (isinstance(value, (int, np.integer)) and value >= 1):
        raise InputError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


class ManipulatorEnv(VectorEnv):
    """Batched manipulator environment with torch tensors (batch first), a gymnasium VectorEnv.

    Args:
      scene: ManipulatorScene, SceneBuilder, (builder, handles) or a callable returning one (a builder_fn).
      num_envs: batch size B.
      device: Warp device ("cpu" or "cuda:0"); torch tensors live on the matching torch device.
      control: "torque", "velocity" or "position" (flexwarp.envs.control; the PD law is evaluated at every
        substep, its damping part implicitly).
      dt: solver step [s]; substeps: solver steps per env step (control interval dt * substeps).
      action_limit: symmetric action bound (scalar or per actuated coordinate); default: torque_limit for
        torque control, velocity_limit for velocity control, the scene's position_limit for position control.
      torque_limit: bound of the commanded torque of the PD modes [N m or N]; kp, kd: PD gains.
      reward_fn: callable(terms, action) -> (B,) tensor (flexwarp.envs.rewards), or None for the default reward.
      max_episode_steps: time limit (truncation) in env steps.
      init_noise: initial joint angles drawn uniformly in [-init_noise, init_noise] (needs scene.pose_fn).
      settle: start episodes from static equilibrium under gravity (for scenes with scene.settle).
      success_radius: terminate an episode once the tip is this close to the target (None: never).
      state_bound: an instance whose |observation| exceeds it is treated as diverged.
      deflection_weight, action_weight, failure_penalty: weights of the default reward.
      obs_dtype: torch dtype of observations, rewards and of the spaces.
      rho_inf, max_iter: solver options.
      seed: seed of the torch generator (targets, initial angles); reset(seed=...) reseeds it.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, scene, num_envs: int, device: str = "cpu", control: str = "torque", dt: float = 0.01,
                 substeps: int = 2, action_limit=None, torque_limit=10.0, velocity_limit=2.0, kp=10.0, kd=2.0,
                 reward_fn: Callable | None = None, max_episode_steps: int = 200, init_noise: float = 0.0,
                 settle: bool = True, success_radius: float | None = None, state_bound: float = 1e4,
                 deflection_weight: float = 5.0, action_weight: float = 0.01, failure_penalty: float = 10.0,
                 obs_dtype=torch.float32, rho_inf: float = 0.5, max_iter: int = 25, seed: int | None = None):
        ctl.check_control_mode(control)
        self.num_envs = _check_count("num_envs", num_envs)
        self.substeps = _check_count("substeps", substeps)
        self.max_episode_steps = _check_count("max_episode_steps", max_episode_steps)
        if not (math.isfinite(init_noise) and init_noise >= 0):
            raise InputError(f"init_noise must be >= 0, got {init_noise!r}")
        self.scene = as_scene(scene)
        self.control = control
        self.reward_fn = reward_fn
        self.init_noise = float(init_noise)
        self.success_radius = success_radius
        self.state_bound = float(state_bound)
        self.deflection_weight, self.action_weight = float(deflection_weight), float(action_weight)
        self.failure_penalty = float(failure_penalty)
        self.obs_dtype = obs_dtype
        self.wp_device = wp.get_device(device)
        self.device = wp.device_to_torch(self.wp_device)
        if self.init_noise > 0 and self.scene.pose_fn is None:
            raise InputError("init_noise > 0 needs a scene with a pose_fn")

        self._build_simulation(dt, rho_inf, max_iter)
        self._share_state()
        self._set_control(action_limit, torque_limit, velocity_limit, kp, kd)
        self.obs_slices = observation_slices(self.njc)
        self.obs_dim = sum(s.stop - s.start for s in self.obs_slices.values())
        (self.single_observation_space, self.observation_space, self.single_action_space,
         self.action_space) = make_spaces(self.num_envs, self.obs_dim, self.action_limit.cpu().numpy(),
                                          numpy_dtype(obs_dtype))
        self._make_template(settle)
        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(seed if seed is not None else int(torch.randint(0, 2**62, (1,)).item()))
        self.target = torch.zeros((self.num_envs, 3), dtype=torch.float64, device=self.device)
        self.episode_return = torch.zeros(self.num_envs, dtype=torch.float64, device=self.device)
        self.episode_length = torch.zeros(self.num_envs, dtype=torch.int64, device=self.device)
        self._needs_reset = True

    # ------------------------------------------------------------------ construction
    def _build_simulation(self, dt, rho_inf, max_iter):
        """Batched Model/State, the actuated coordinates and the solver."""
        sc = self.scene
        self.model, self.state = sc.builder.finalize(batch=self.num_envs, device=str(self.wp_device))
        m = self.model
        self.njc = m.n_jcoord
        if self.njc == 0:
            raise InputError("the scene has no passive joint coordinate to control")
        self.actuated = list(range(self.njc)) if sc.actuated is None else [int(i) for i in sc.actuated]
        if (not self.actuated or any(not 0 <= i < self.njc for i in self.actuated)
                or len(set(self.actuated)) != len(self.actuated)):
            raise InputError(f"actuated must list distinct passive coordinates in 0..{self.njc - 1}, "
                             f"got {sc.actuated!r}")
        self.num_act = len(self.actuated)
        adr, ncoord = m.joint_coord_adr.numpy(), m.joint_ncoord.numpy()
        self._coord_joint = {int(adr[j]) + c: (j, c) for j in range(m.n_joint) if adr[j] >= 0
                             for c in range(ncoord[j])}
        self.sim = GeneralizedAlpha(m, SolverOptions(dt=dt, rho_inf=rho_inf, max_iter=max_iter))
        self.dt = float(dt)

    def _share_state(self):
        """Zero-copy torch views of the State (the hot path works on these only) and the action buffers."""
        st, nn, tip = self.state, self.model.n_node, self.scene.tip_node
        self._views = v = {f.name: wp.to_torch(getattr(st, f.name)) for f in fields(st)}
        self._pose = v["pose"]  # (B, nn, 4, 4)
        self._q = v["q"][:, : self.njc]
        self._v = v["v"]
        self._qd = self._v[:, 6 * nn : 6 * nn + self.njc]
        self._force = v["joint_force"]
        lo, hi = min(self.actuated), max(self.actuated) + 1
        self._act = (slice(lo, hi) if self.actuated == list(range(lo, hi))
                     else torch.as_tensor(self.actuated, device=self.device))
        self._tip_v = self._v[:, 6 * tip : 6 * tip + 6]
        self._tip_off = torch.as_tensor(np.asarray(self.scene.tip_offset, dtype=np.float64), device=self.device)
        # clipped action, shared with Warp; commanded torque of the last substep
        shape = (self.num_envs, self.num_act)
        self.action_buffer = torch.zeros(shape, dtype=torch.float64, device=self.device)
        self.action_buffer_wp = wp.from_torch(self.action_buffer, dtype=wp.float64)
        self.torque_command = torch.zeros(shape, dtype=torch.float64, device=self.device)

    def _set_control(self, action_limit, torque_limit, velocity_limit, kp, kd):
        """Limits and gains per actuated coordinate; the implicit damping of the PD modes."""
        na = self.num_act
        self.torque_limit = ctl.per_coord("torque_limit", torque_limit, na).to(self.device)
        self.kp = ctl.per_coord("kp", kp, na).to(self.device)
        self.kd = ctl.per_coord("kd", kd, na).to(self.device)
        if action_limit is None:
            action_limit = ctl.default_action_limit(self.control, torque_limit, velocity_limit,
                                                    self.scene.position_limit)
        self.action_limit = ctl.per_coord("action_limit", action_limit, na).to(self.device)
        if self.control != "torque":
            ctl.add_implicit_damping(self.model, self._coord_joint, self.actuated, self.kd)

    def _make_template(self, settle):
        """The initial state (static under gravity if settle, consistent accelerations): the reset template."""
        sc = self.scene
        self.settle = bool(settle and sc.settle)
        self._settler = None
        if self.settle:
            self._settler = StaticSettler(sc.builder, self.njc, sc.pose_fn, self.wp_device)
            q_zero = torch.zeros((1, self.njc), dtype=torch.float64, device=self.device)
            self._pose.copy_(self._settler.poses(q_zero).expand_as(self._pose))
        self.sim.initialize(self.state)
        if self.state.status.numpy().any():
            raise RuntimeError("initial accelerations could not be computed (singular system)")
        self._template = self.state.copy()
        self._tviews = {f.name: wp.to_torch(getattr(self._template, f.name)) for f in fields(self._template)}

    # ------------------------------------------------------------------ public helpers
    @property
    def applied_torque(self) -> torch.Tensor:
        """Commanded (clipped) torque of the actuated coordinates at the last substep, (B, num_act). In the PD
        modes the torque acting over the substep is this plus kd (qd_start - qd_end) (implicit damping)."""
        return self.torque_command

    @property
    def joint_force(self) -> torch.Tensor:
        """torch view of State.joint_force (B, njc) (what the solver reads)."""
        return self._force

    @property
    def settle_failures(self) -> int:
        """Static solves of `settle` that did not converge (their episodes started rigidly posed)."""
        return self._settler.failures if self._settler is not None else 0

    def sample_targets(self, k: int) -> torch.Tensor:
        """k targets drawn uniformly in radius and angle in the scene's annulus (the env's generator)."""
        r0, r1 = self.scene.target_radius
        r = r0 + (r1 - r0) * self._rand(k)
        phi = (2 * self._rand(k) - 1) * math.pi
        return torch.stack([r * torch.cos(phi), r * torch.sin(phi), torch.full_like(r, self.scene.target_z)], dim=1)

    def observe(self) -> torch.Tensor:
        """Current observation (B, obs_dim) (a new tensor)."""
        return observation(self._terms()).to(self.obs_dtype)

    def default_reward(self, terms, action):
        return default_reward(terms, action, self.action_limit, self.deflection_weight, self.action_weight)

    # ------------------------------------------------------------------ internals
    def _rand(self, shape):
        return torch.rand(shape, generator=self._gen, dtype=torch.float64).to(self.device)

    def _terms(self):
        return tip_terms(self._pose[:, self.scene.tip_node], self._tip_v, self._tip_off, self._q, self._qd,
                         self.scene.rigid_tip, self.target, self.torque_command)

    def _masked_initialize(self, rows: torch.Tensor):
        """sim.initialize() for `rows` only: the other instances are frozen during the call and their
        accelerations/multipliers (which initialize() clears for all) are restored."""
        v = self._views
        keep = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        keep[rows] = False
        saved = {k: v[k][keep].clone() for k in ("vdot", "a", "lam")}
        frozen = v["frozen"].clone()
        v["frozen"][keep] = 1
        self.sim.initialize(self.state)
        v["frozen"].copy_(torch.where(keep, frozen, v["frozen"]))
        for k, t in saved.items():
            v[k][keep] = t

    def _reset_rows(self, rows: torch.Tensor):
        """Puts instances `rows` (index tensor) into a new initial state; the others are untouched."""
        if rows.numel() == 0:
            return
        for name, view in self._views.items():
            view[rows] = self._tviews[name][rows]
        k = rows.numel()
        self.target[rows] = self.sample_targets(k)
        if self.init_noise > 0:
            q0 = (2 * self._rand((k, self.njc)) - 1) * self.init_noise
            pose = self._settler.poses(q0) if self.settle else self.scene.pose_fn(q0)
            self._pose[rows] = pose.to(self._pose)
            self._q[rows] = q0
            self._masked_initialize(rows)
        self.torque_command[rows] = 0
        self.episode_return[rows] = 0
        self.episode_length[rows] = 0

    def _mask_from(self, options):
        if not options:
            return None
        if options.get("reset_mask") is not None:
            m = options["reset_mask"]
            m = torch.as_tensor(m if torch.is_tensor(m) else np.asarray(m), device=self.device).to(torch.bool)
            m = m.reshape(-1)
            if m.numel() != self.num_envs:
                raise InputError(f"reset_mask must have {self.num_envs} entries, got {m.numel()}")
            return m
        if options.get("env_ids") is not None:
            m = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
            m[torch.as_tensor(options["env_ids"], dtype=torch.long, device=self.device)] = True
            return m
        return None

    def _advance(self, action) -> torch.Tensor:
        """Clips `action` into action_buffer and runs the substeps; returns the clipped action."""
        a = torch.as_tensor(action, device=self.device).to(torch.float64).detach()  # step() is not differentiated
        if a.shape != (self.num_envs, self.num_act):
            raise InputError(f"action must have shape {(self.num_envs, self.num_act)}, got {tuple(a.shape)}")
        torch.clamp(a, -self.action_limit, self.action_limit, out=self.action_buffer)
        a, idx = self.action_buffer, self._act
        for _ in range(self.substeps):
            self._force[:, idx] = ctl.control_force(self.control, a, self._q[:, idx], self._qd[:, idx], self.kp,
                                                    self.kd, self.torque_limit, self.torque_command)
            self.sim.step(self.state)
        return a

    def _step_info(self, failure, terms):
        failed = failure != 0
        fail_time = self._views["fail_time"]
        return {
            "failure": failure, "_failure": failed, "failure_reason": failure_reasons(failure),
            "fail_time": torch.where(failed, fail_time, torch.full_like(fail_time, math.nan)),
            "distance": terms["distance"].to(self.obs_dtype),
            "deflection": torch.linalg.vector_norm(terms["deflection"], dim=1).to(self.obs_dtype),
            "newton_iters": self._views["newton_iters"].clone(),
        }

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Resets all instances, or only those in options["reset_mask"] (bool, (B,)) / options["env_ids"]
        (the first reset always covers all). Returns (obs, info)."""
        if seed is not None:
            super().reset(seed=int(seed))  # gymnasium's np_random; the env draws from its own torch generator
            self._gen.manual_seed(int(seed))
        mask = self._mask_from(options)
        if mask is None or self._needs_reset:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        self._reset_rows(mask.nonzero().flatten())
        self._needs_reset = False
        return self.observe(), {"target": self.target.clone(), "_reset": mask}

    def step(self, actions):
        """Applies `actions` (B, num_act), clipped to the action limits, for substeps * dt and returns
        (obs, reward, terminated, truncated, info); finished instances are reset (same step)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        a = self._advance(actions)
        terms = self._terms()
        obs64 = observation(terms)
        failure = failure_codes(self._views["status"], obs64, self._v, self.state_bound)
        failed = failure != 0
        if self.reward_fn is None:
            reward = self.default_reward(terms, a)
        else:
            reward = user_reward(self.reward_fn, terms, a, self.num_envs, self.device)
        reward = penalize_failures(reward, failed, self.failure_penalty)
        self.episode_return += reward
        self.episode_length += 1
        terminated = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        if self.success_radius is not None:
            terminated = (terms["distance"] < self.success_radius) & ~failed
        truncated = ((self.episode_length >= self.max_episode_steps) | failed) & ~terminated
        done = terminated | truncated
        info = self._step_info(failure, terms)
        if bool(done.any()):
            info["final_obs"], info["_final_obs"] = obs64.to(self.obs_dtype), done
            info["episode"] = {"r": self.episode_return.to(self.obs_dtype, copy=True), "l": self.episode_length.clone()}
            info["_episode"] = done
            self._reset_rows(done.nonzero().flatten())
            obs = self.observe()
        else:
            obs = obs64.to(self.obs_dtype)
        return obs, reward.to(self.obs_dtype), terminated, truncated, info

    # ------------------------------------------------------------------ gradients (issue 14, flexwarp.derivatives)
    def differentiable_rollout(self, actions: torch.Tensor, checkpoint: int | None = None,
                               options: SolverOptions | None = None) -> torch.Tensor:
        """Open-loop rollout of torque actions (B, T, num_act) (they may require grad) from the current state, each
        held for `substeps` solver steps; returns the tip positions (B, T, 3) after each env step as a float64
        tensor whose gradient comes from the discrete adjoint (docs/derivatives_adjoint.md). The env's own state,
        episode counters and targets are untouched. Torque control only (the PD modes feed the state back); the
        actions are clipped to the action limits (zero gradient outside) as in step(). options: the rollout's solver
        options (default: the env's dt, rho_inf, max_iter with Newton tolerances 1e-12, so that the gradient is that
        of the converged step)."""
        from flexwarp.derivatives import NodePoint, Rollout
        from flexwarp.derivatives.torch_rollout import rollout_torch

        if self.control != "torque":
            raise InputError("differentiable_rollout needs control 'torque'")
        a = torch.as_tensor(actions, device=self.device)
        if a.ndim != 3 or a.shape[0] != self.num_envs or a.shape[2] != self.num_act:
            raise InputError(f"actions must have shape ({self.num_envs}, T, {self.num_act}), got {tuple(a.shape)}")
        key = ("rollout", checkpoint, options)
        if getattr(self, "_grad_rollout", (None,))[0] != key:
            opts = options or SolverOptions(dt=self.dt, rho_inf=self.sim.options.rho_inf,
                                            max_iter=self.sim.options.max_iter, atol=1e-12, rtol=1e-12)
            tip = NodePoint(self.scene.tip_node, tuple(np.asarray(self.scene.tip_offset, dtype=float)))
            self._grad_rollout = (key, Rollout(self.model, opts, [tip], forces=self.actuated, targets=None,
                                               checkpoint=checkpoint))
        clipped = torch.maximum(torch.minimum(a.to(torch.float64), self.action_limit), -self.action_limit)
        u = clipped.repeat_interleave(self.substeps, dim=1)
        y = rollout_torch(self._grad_rollout[1], self.state, u)
        return y[:, self.substeps - 1 :: self.substeps]

    def close_extras(self, **kwargs):
        if self._settler is not None:
            self._settler.clear()
