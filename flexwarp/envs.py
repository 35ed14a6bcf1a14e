"""Torch batched environments for RL-style rollouts (Gymnasium vector-env conventions).

`ManipulatorEnv` wraps a batched Model/State and the generalized-alpha solver: every call to `step` applies one
action per instance (joint torques, joint velocity targets or joint position targets, the last two through a PD
law evaluated at every solver substep), advances all instances by `substeps` solver steps and returns torch
tensors with the batch first: `obs, reward, terminated, truncated, info`. Episodes end per instance and are
reset automatically in the same step (Gymnasium "same-step" autoreset: the returned observation of a finished
instance is its first observation of the next episode; the last one is in info["final_obs"]). An instance whose
Newton solve fails or whose state becomes non-finite is truncated, flagged in info["failure"] and reset; the
others are not affected (every solver kernel works per instance, and the env only touches the rows it resets).

The State arrays are shared with torch through `wp.to_torch` views (on the CPU they alias the same memory), so
the control law writes the applied torques straight into State.joint_force and observations are read from
State.pose / State.q / State.v without copies. The clipped action lives in a torch buffer that Warp sees through
`wp.from_torch` (`action_buffer` / `action_buffer_wp`).

Observation of an instance (float32 by default), with n = passive joint coordinates:
  [q (n), qdot (n), tip position (3), tip velocity (3), tip deflection (3), target (3)]   (see `obs_slices`)
The deflection is the tip position minus the tip of the rigid mechanism at the same joint angles.

Default reward: -|tip - target| - deflection_weight |deflection| - action_weight mean((action / limit)^2);
failed instances get -failure_penalty. A user `reward_fn(terms, action) -> (B,) tensor` replaces it; `terms`
holds torch tensors "q", "qd", "tip", "tip_vel", "deflection", "target", "distance", "torque" (batch first).

info of `step`: "failure" (B,) int (0 none, 1-3 solver status as in solver.STATUS_NAMES, 4 non-finite
observation, 5 state bound exceeded), "_failure" mask, "failure_reason" (B strings), "fail_time", "distance",
"deflection" (norm), "newton_iters"; when an episode ended: "final_obs"/"_final_obs" and "episode" {"r", "l"}/
"_episode" (Gymnasium RecordEpisodeStatistics style).

PD modes: the damping part of the law is implicit (added to Model.joint_damping, i.e. solved at the end of
each substep) because an explicit rate feedback on a joint carrying a flexible link is unstable; see
ManipulatorEnv. With `settle` (TwoLinkEnv default) episodes start in static equilibrium under gravity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Callable, Sequence

import numpy as np
import torch
import warp as wp

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.kernels.codes import DriveKind
from flexwarp.errors import InputError
from flexwarp.scenes import TWO_LINK_MODELS, TwoLinkSpec, rigid_tube_link
from flexwarp.sections import Section
from flexwarp.kernels.codes import STATUS_TEXT as STATUS_NAMES
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

try:  # Gymnasium is optional: the spaces are declared with it when it is installed
    from gymnasium.spaces import Box
except ImportError:  # pragma: no cover - depends on the environment

    class Box:
        """Minimal stand-in for gymnasium.spaces.Box: low, high, shape, dtype, sample(), contains()."""

        def __init__(self, low, high, shape=None, dtype=np.float32, seed=None):
            self.dtype = np.dtype(dtype)
            shape = tuple(shape) if shape is not None else np.shape(low)
            self.shape = shape
            self.low = np.broadcast_to(np.asarray(low, dtype=self.dtype), shape).copy()
            self.high = np.broadcast_to(np.asarray(high, dtype=self.dtype), shape).copy()
            self._rng = np.random.default_rng(seed)

        def seed(self, seed=None):
            self._rng = np.random.default_rng(seed)

        def sample(self):
            lo = np.where(np.isfinite(self.low), self.low, -1.0)
            hi = np.where(np.isfinite(self.high), self.high, 1.0)
            return self._rng.uniform(lo, hi).astype(self.dtype)

        def contains(self, x) -> bool:
            x = np.asarray(x)
            return x.shape == self.shape and bool(np.all(x >= self.low) and np.all(x <= self.high))

        def __repr__(self):
            return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"


CONTROL_MODES = ("torque", "velocity", "position")
# failure codes in info["failure"]: solver status 1..3, then the env's own checks
FAILURE_NONFINITE = 4
FAILURE_BOUND = 5
FAILURE_NAMES = {0: "", **{k: v for k, v in STATUS_NAMES.items() if k}, FAILURE_NONFINITE: "non-finite observation",
                 FAILURE_BOUND: "state bound exceeded"}


@dataclass
class ManipulatorScene:
    """What an environment needs besides the builder.

    Attributes:
      builder: the instance; the coordinates to control must be passive (no Drive) joints.
      tip_node, tip_offset: node carrying the end effector and the tip in its frame [m].
      actuated: passive coordinates that take the action (default: all).
      rigid_tip: q (B, njc) tensor -> (B, 3) tip of the rigid mechanism (for the deflection; None: zero).
      pose_fn: q (k, njc) tensor -> (k, nn, 4, 4) undeformed node poses at joint coordinates q (needed for
        random initial joint angles, `init_noise`); None: initial joint angles are not randomized.
      static_builder: the same scene with every passive coordinate of `builder` driven by Drive.target; with
        `settle`, each episode starts from the static equilibrium under gravity at its initial joint angles
        (solve_static of this twin, started from pose_fn(q)), so that it starts at rest without a transient.
      target_radius, target_z: the default target sampler draws targets uniformly in radius and angle in the
        annulus [target_radius[0], target_radius[1]] about the z axis, in the plane z = target_z.
      position_limit: default limit of position targets [rad or m].
    """

    builder: SceneBuilder
    tip_node: int
    tip_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    actuated: Sequence[int] | None = None
    rigid_tip: Callable | None = None
    pose_fn: Callable | None = None
    static_builder: SceneBuilder | None = None
    target_radius: tuple = (0.5, 2.5)
    target_z: float = 0.0
    position_limit: float = math.pi


def _as_scene(scene) -> ManipulatorScene:
    if callable(scene) and not isinstance(scene, (ManipulatorScene, SceneBuilder)):
        scene = scene()
    if isinstance(scene, ManipulatorScene):
        return scene
    if isinstance(scene, SceneBuilder):
        return ManipulatorScene(scene, tip_node=len(scene.node_pose) - 1)
    if isinstance(scene, tuple) and len(scene) == 2 and isinstance(scene[0], SceneBuilder):
        b, hd = scene
        return ManipulatorScene(b, tip_node=int(hd.tip_node), tip_offset=np.asarray(getattr(hd, "tip_offset", np.zeros(3))))
    raise InputError("scene must be a ManipulatorScene, a SceneBuilder, a (SceneBuilder, handles) pair or a "
                     f"callable returning one, got {type(scene).__name__}")


def _per_coord(name, value, n):
    t = torch.as_tensor(value, dtype=torch.float64).reshape(-1)
    if t.numel() == 1:
        t = t.expand(n)
    if t.numel() != n or not torch.all(torch.isfinite(t)) or torch.any(t < 0):
        raise InputError(f"{name} must be one non-negative number or {n} of them, got {value!r}")
    return t.clone()


class ManipulatorEnv:
    """Batched manipulator environment with torch tensors (batch first).

    Args:
      scene: ManipulatorScene, SceneBuilder, (builder, handles) or a callable returning one (a builder_fn).
      num_envs: batch size B.
      device: Warp device ("cpu" or "cuda:0"); torch tensors live on the matching torch device.
      control: "torque" (action = joint torques), "velocity" (action = joint rate targets,
        tau = clip(kd (qd* - qd))) or "position" (action = joint angle targets, tau = clip(kp (q* - q) - kd qd)).
        The PD law is evaluated at every substep; its damping part -kd qd is made implicit (added to
        Model.joint_damping, i.e. evaluated at the end of the substep inside the Newton solve, with the
        explicit value kd qd_n added back to the applied force), since an explicit rate feedback on a joint that
        carries a flexible link is unstable at any useful gain (the joint node's own inertia is tiny).
      dt: solver step [s]; substeps: solver steps per env step (control interval dt * substeps).
      action_limit: symmetric action bound (scalar or per actuated coordinate); default: torque_limit for
        torque control, velocity_limit for velocity control, the scene's position_limit for position control.
      torque_limit: bound of the commanded torque of the PD modes [N m or N]; kp, kd: PD gains.
      reward_fn: callable(terms, action) -> (B,) tensor (see the module doc), or None for the default reward.
      max_episode_steps: time limit (truncation) in env steps.
      init_noise: initial joint angles drawn uniformly in [-init_noise, init_noise] (needs scene.pose_fn).
      settle: start episodes from static equilibrium under gravity (needs scene.static_builder).
      success_radius: terminate an episode once the tip is this close to the target (None: never).
      state_bound: an instance whose |observation| exceeds it is treated as diverged.
      obs_dtype: torch dtype of observations and rewards.
      rho_inf, max_iter: solver options.
      seed: seed of the torch generator (targets, initial angles); reset(seed=...) reseeds it.
    """

    metadata = {"autoreset_mode": "SameStep", "render_modes": []}

    def __init__(self, scene, num_envs: int, device: str = "cpu", control: str = "torque", dt: float = 0.01,
                 substeps: int = 2, action_limit=None, torque_limit=10.0, velocity_limit=2.0, kp=10.0, kd=2.0,
                 reward_fn: Callable | None = None, max_episode_steps: int = 200, init_noise: float = 0.0,
                 settle: bool = True, success_radius: float | None = None, state_bound: float = 1e4,
                 deflection_weight: float = 5.0, action_weight: float = 0.01, failure_penalty: float = 10.0,
                 obs_dtype=torch.float32, rho_inf: float = 0.5, max_iter: int = 25, seed: int | None = None):
        if control not in CONTROL_MODES:
            raise InputError(f"control must be one of {CONTROL_MODES}, got {control!r}")
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise InputError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
            raise InputError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not (isinstance(max_episode_steps, (int, np.integer)) and max_episode_steps >= 1):
            raise InputError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps!r}")
        if not (math.isfinite(init_noise) and init_noise >= 0):
            raise InputError(f"init_noise must be >= 0, got {init_noise!r}")
        self.scene = sc = _as_scene(scene)
        self.num_envs = int(num_envs)
        self.control = control
        self.substeps = int(substeps)
        self.max_episode_steps = int(max_episode_steps)
        self.reward_fn = reward_fn
        self.init_noise = float(init_noise)
        self.success_radius = success_radius
        self.state_bound = float(state_bound)
        self.deflection_weight, self.action_weight = float(deflection_weight), float(action_weight)
        self.failure_penalty = float(failure_penalty)
        self.obs_dtype = obs_dtype
        self.wp_device = wp.get_device(device)
        self.device = wp.device_to_torch(self.wp_device)
        if self.init_noise > 0 and sc.pose_fn is None:
            raise InputError("init_noise > 0 needs a scene with a pose_fn")

        self.model, self.state = sc.builder.finalize(batch=self.num_envs, device=str(self.wp_device))
        m = self.model
        self.njc = m.n_jcoord
        if self.njc == 0:
            raise InputError("the scene has no passive joint coordinate to control")
        self.actuated = list(range(self.njc)) if sc.actuated is None else [int(i) for i in sc.actuated]
        if (not self.actuated or any(not 0 <= i < self.njc for i in self.actuated)
                or len(set(self.actuated)) != len(self.actuated)):
            raise InputError(f"actuated must list distinct passive coordinates in 0..{self.njc - 1}, got {sc.actuated!r}")
        na = self.num_act = len(self.actuated)
        adr, ncoord = m.joint_coord_adr.numpy(), m.joint_ncoord.numpy()
        self._coord_joint = {int(adr[j]) + c: (j, c) for j in range(m.n_joint) if adr[j] >= 0 for c in range(ncoord[j])}
        self.sim = GeneralizedAlpha(m, SolverOptions(dt=dt, rho_inf=rho_inf, max_iter=max_iter))
        self.dt = float(dt)

        # ---- zero-copy torch views of the State (the hot path works on these only) ----
        st = self.state
        self._views = {f.name: wp.to_torch(getattr(st, f.name)) for f in fields(st)}
        v = self._views
        nn = m.n_node
        self._pose = v["pose"]  # (B, nn, 4, 4)
        self._q = v["q"][:, : self.njc]
        self._v = v["v"]
        self._qd = self._v[:, 6 * nn : 6 * nn + self.njc]
        self._force = v["joint_force"]
        lo, hi = min(self.actuated), max(self.actuated) + 1
        self._act = slice(lo, hi) if self.actuated == list(range(lo, hi)) else torch.as_tensor(self.actuated, device=self.device)
        self._tip_v = self._v[:, 6 * sc.tip_node : 6 * sc.tip_node + 6]
        self._tip_off = torch.as_tensor(np.asarray(sc.tip_offset, dtype=np.float64), device=self.device)
        # clipped action, shared with Warp; commanded torque of the last substep
        self.action_buffer = torch.zeros((self.num_envs, na), dtype=torch.float64, device=self.device)
        self.action_buffer_wp = wp.from_torch(self.action_buffer, dtype=wp.float64)
        self.torque_command = torch.zeros((self.num_envs, na), dtype=torch.float64, device=self.device)

        # ---- limits, gains, spaces ----
        self.torque_limit = _per_coord("torque_limit", torque_limit, na).to(self.device)
        self.kp = _per_coord("kp", kp, na).to(self.device)
        self.kd = _per_coord("kd", kd, na).to(self.device)
        if action_limit is None:
            action_limit = {"torque": torque_limit, "velocity": velocity_limit, "position": sc.position_limit}[control]
        self.action_limit = _per_coord("action_limit", action_limit, na).to(self.device)
        if control != "torque":  # implicit damping part of the PD law
            damp = wp.to_torch(m.joint_damping)
            for k, i in enumerate(self.actuated):
                j, c = self._coord_joint[i]
                damp[:, j, c] += self.kd[k].to(damp.device)
        np_dtype = torch.empty((), dtype=obs_dtype).numpy().dtype
        self.obs_slices = {}
        off = 0
        for name, size in (("q", self.njc), ("qd", self.njc), ("tip", 3), ("tip_vel", 3), ("deflection", 3), ("target", 3)):
            self.obs_slices[name] = slice(off, off + size)
            off += size
        self.obs_dim = off
        lim = self.action_limit.cpu().numpy()
        self.single_action_space = Box(-lim, lim, shape=(na,), dtype=np_dtype)
        self.action_space = Box(np.tile(-lim, (self.num_envs, 1)), np.tile(lim, (self.num_envs, 1)),
                                shape=(self.num_envs, na), dtype=np_dtype)
        self.single_observation_space = Box(-np.inf, np.inf, shape=(self.obs_dim,), dtype=np_dtype)
        self.observation_space = Box(-np.inf, np.inf, shape=(self.num_envs, self.obs_dim), dtype=np_dtype)

        # ---- initial state (static under gravity if settle, consistent accelerations) = reset template ----
        self._twins = {}
        self.settle = bool(settle and sc.static_builder is not None)
        if self.settle:
            sb = sc.static_builder
            if len(sb.node_pose) != nn or len(sb.joints) != m.n_joint:
                raise InputError("scene.static_builder must have the nodes and joints of scene.builder")
            for i, (j, c) in self._coord_joint.items():
                if sb.joints[j].drive != DriveKind.TARGET:
                    raise InputError(f"scene.static_builder: joint {j} must be driven by Drive.target")
            q_zero = torch.zeros((1, self.njc), dtype=torch.float64, device=self.device)
            self._pose.copy_(self._static_poses(q_zero).expand_as(self._pose))
        self.sim.initialize(self.state)
        if self.state.status.numpy().any():
            raise RuntimeError("initial accelerations could not be computed (singular system)")
        self._template = self.state.copy()
        self._tviews = {f.name: wp.to_torch(getattr(self._template, f.name)) for f in fields(self._template)}

        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(seed if seed is not None else int(torch.randint(0, 2**62, (1,)).item()))
        self.target = torch.zeros((self.num_envs, 3), dtype=torch.float64, device=self.device)
        self.episode_return = torch.zeros(self.num_envs, dtype=torch.float64, device=self.device)
        self.episode_length = torch.zeros(self.num_envs, dtype=torch.int64, device=self.device)
        self._needs_reset = True

    # ------------------------------------------------------------------ helpers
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
    def unwrapped(self):
        return self

    def _rand(self, shape):
        return torch.rand(shape, generator=self._gen, dtype=torch.float64).to(self.device)

    def sample_targets(self, k: int) -> torch.Tensor:
        r0, r1 = self.scene.target_radius
        r = r0 + (r1 - r0) * self._rand(k)
        phi = (2 * self._rand(k) - 1) * math.pi
        return torch.stack([r * torch.cos(phi), r * torch.sin(phi), torch.full_like(r, self.scene.target_z)], dim=1)

    def _static_poses(self, q0: torch.Tensor) -> torch.Tensor:
        """Static equilibrium node poses (k, nn, 4, 4) at joint coordinates q0 (k, njc): solve_static of the
        scene's static twin (joints held by target drives), one twin per batch size k (cached)."""
        k = q0.shape[0]
        if k not in self._twins:
            tm, ts = self.scene.static_builder.finalize(batch=k, device=str(self.wp_device))
            self._twins[k] = (tm, ts, ts.copy())
        tm, ts, fresh = self._twins[k]
        ts.assign(fresh)
        target = wp.to_torch(ts.drive_target)
        for i, (j, c) in self._coord_joint.items():
            target[:, 3 * j + c, 0] = q0[:, i]
        pose = wp.to_torch(ts.pose)
        if self.scene.pose_fn is not None:
            pose.copy_(self.scene.pose_fn(q0).to(pose))
        try:
            solve_static(tm, ts, load_steps=1)
        except RuntimeError:  # keep the rigidly posed guess
            self.settle_failures = getattr(self, "settle_failures", 0) + 1
            return self.scene.pose_fn(q0).to(pose) if self.scene.pose_fn is not None else wp.to_torch(fresh.pose).clone()
        return pose.clone()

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
            pose = self._static_poses(q0) if self.settle else self.scene.pose_fn(q0)
            self._pose[rows] = pose.to(self._pose)
            self._q[rows] = q0
            self._masked_initialize(rows)
        self.torque_command[rows] = 0
        self.episode_return[rows] = 0
        self.episode_length[rows] = 0

    def _terms(self):
        pose = self._pose[:, self.scene.tip_node]
        rot, pos = pose[:, :3, :3], pose[:, :3, 3]
        tip = pos + rot @ self._tip_off
        u, w = self._tip_v[:, :3], self._tip_v[:, 3:]
        tip_vel = (rot @ (u + torch.cross(w, self._tip_off.expand_as(w), dim=1)).unsqueeze(-1)).squeeze(-1)
        q, qd = self._q, self._qd
        defl = tip - self.scene.rigid_tip(q) if self.scene.rigid_tip is not None else torch.zeros_like(tip)
        return dict(q=q, qd=qd, tip=tip, tip_vel=tip_vel, deflection=defl, target=self.target,
                    distance=torch.linalg.vector_norm(tip - self.target, dim=1), torque=self.torque_command)

    @staticmethod
    def _obs(t):
        return torch.cat([t["q"], t["qd"], t["tip"], t["tip_vel"], t["deflection"], t["target"]], dim=1)

    def observe(self) -> torch.Tensor:
        """Current observation (B, obs_dim) (a new tensor)."""
        return self._obs(self._terms()).to(self.obs_dtype)

    def default_reward(self, terms, action):
        a = action / self.action_limit.clamp_min(1e-12)
        return (-terms["distance"] - self.deflection_weight * torch.linalg.vector_norm(terms["deflection"], dim=1)
                - self.action_weight * (a * a).mean(dim=1))

    def _mask_from(self, options):
        if not options:
            return None
        if options.get("reset_mask") is not None:
            m = options["reset_mask"]
            m = torch.as_tensor(m if torch.is_tensor(m) else np.asarray(m), device=self.device).to(torch.bool).reshape(-1)
            if m.numel() != self.num_envs:
                raise InputError(f"reset_mask must have {self.num_envs} entries, got {m.numel()}")
            return m
        if options.get("env_ids") is not None:
            m = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
            m[torch.as_tensor(options["env_ids"], dtype=torch.long, device=self.device)] = True
            return m
        return None

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Resets all instances, or only those in options["reset_mask"] (bool, (B,)) / options["env_ids"]
        (the first reset always covers all). Returns (obs, info)."""
        if seed is not None:
            self._gen.manual_seed(int(seed))
        mask = self._mask_from(options)
        if mask is None or self._needs_reset:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        self._reset_rows(mask.nonzero().flatten())
        self._needs_reset = False
        return self.observe(), {"target": self.target.clone(), "_reset": mask}

    def _apply_control(self, a):
        idx = self._act
        if self.control == "torque":
            self.torque_command.copy_(a)
            self._force[:, idx] = a
            return
        qd = self._qd[:, idx]
        if self.control == "velocity":
            raw = self.kd * (a - qd)
        else:
            raw = self.kp * (a - self._q[:, idx]) - self.kd * qd
        torch.clamp(raw, -self.torque_limit, self.torque_limit, out=self.torque_command)
        # the solver adds -kd qd_{n+1} (Model.joint_damping): put back the explicit kd qd_n
        self._force[:, idx] = self.torque_command + self.kd * qd

    def step(self, action):
        """Applies `action` (B, num_act), clipped to the action limits, for substeps * dt and returns
        (obs, reward, terminated, truncated, info); finished instances are reset (same step)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        a = torch.as_tensor(action, device=self.device).to(torch.float64)
        if a.shape != (self.num_envs, self.num_act):
            raise InputError(f"action must have shape {(self.num_envs, self.num_act)}, got {tuple(a.shape)}")
        torch.clamp(a, -self.action_limit, self.action_limit, out=self.action_buffer)
        a = self.action_buffer
        for _ in range(self.substeps):
            self._apply_control(a)
            self.sim.step(self.state)

        terms = self._terms()
        obs64 = self._obs(terms)
        status = self._views["status"].to(torch.int64)
        finite = torch.isfinite(obs64).all(dim=1) & torch.isfinite(self._v).all(dim=1)
        bounded = (obs64.abs() <= self.state_bound).all(dim=1)
        failure = torch.where(status != 0, status,
                              torch.where(~finite, FAILURE_NONFINITE, torch.where(~bounded, FAILURE_BOUND, 0)))
        failed = failure != 0
        if self.reward_fn is None:
            reward = self.default_reward(terms, a)
        else:
            reward = torch.as_tensor(self.reward_fn(terms, a), device=self.device).to(torch.float64).reshape(self.num_envs)
        reward = torch.where(failed, torch.full_like(reward, -self.failure_penalty), reward)
        self.episode_return += reward
        self.episode_length += 1
        terminated = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        if self.success_radius is not None:
            terminated = (terms["distance"] < self.success_radius) & ~failed
        truncated = ((self.episode_length >= self.max_episode_steps) | failed) & ~terminated
        done = terminated | truncated

        any_failed = bool(failed.any())
        info = {
            "failure": failure, "_failure": failed,
            "failure_reason": [FAILURE_NAMES[int(c)] for c in failure.tolist()] if any_failed else [""] * self.num_envs,
            "fail_time": torch.where(failed, self._views["fail_time"], torch.full_like(self._views["fail_time"], math.nan)),
            "distance": terms["distance"].to(self.obs_dtype),
            "deflection": torch.linalg.vector_norm(terms["deflection"], dim=1).to(self.obs_dtype),
            "newton_iters": self._views["newton_iters"].clone(),
        }
        if bool(done.any()):
            info["final_obs"] = obs64.to(self.obs_dtype)
            info["_final_obs"] = done
            info["episode"] = {"r": self.episode_return.to(self.obs_dtype), "l": self.episode_length.clone()}
            info["_episode"] = done
            self._reset_rows(done.nonzero().flatten())
            obs = self.observe()
        else:
            obs = obs64.to(self.obs_dtype)
        return obs, reward.to(self.obs_dtype), terminated, truncated, info

    def close(self):
        self._twins.clear()


# ---------------------------------------------------------------------- two-link arm with torque-controlled joints
def _two_link_builder(spec: TwoLinkSpec, held: bool):
    """Geometry of flexwarp.scenes.two_link; both joints passive (held: both driven by Drive.target)."""
    sec = Section.tube(spec.d_outer, spec.d_inner, spec.material.nu)
    b = SceneBuilder(gravity=spec.gravity, inertia=spec.inertia)
    l1, l2 = spec.length1, spec.length2
    if spec.model[0] == "R":
        link1 = rigid_tube_link(b, 0.0, l1, sec, spec.material, "link1")
        n1 = [link1]
    else:
        n1 = list(b.add_beam((0, 0, 0), (l1, 0, 0), spec.elements, sec, spec.material, name="link1").nodes)
    if spec.model[1] == "R":
        link2 = rigid_tube_link(b, l1, l2, sec, spec.material, "link2")
        n2, tip, off = [link2], link2, np.array([l2 / 2, 0, 0])
    else:
        n2 = list(b.add_beam((l1, 0, 0), (l1 + l2, 0, 0), spec.elements, sec, spec.material, name="link2").nodes)
        tip, off = n2[-1], np.zeros(3)
    if spec.payload > 0:
        b.add_mass(tip, spec.payload, offset=off)
    drive = Drive.target(0.0) if held else None
    damp = 0.0 if held else spec.joint_damping
    b.add_joint("revolute", None, n1[0], position=(0, 0, 0), axis=(0, 0, 1), drive=drive, damping=damp, name="joint1")
    b.add_joint("revolute", n1[-1], n2[0], position=(l1, 0, 0), axis=(0, 0, 1), drive=drive, damping=damp, name="joint2")
    return b, n1, n2, tip, off


def two_link_scene(spec: TwoLinkSpec | None = None, **kw) -> ManipulatorScene:
    """The seed two-link arm (geometry of flexwarp.scenes.two_link: links along +x, joint axes z, gravity -z)
    with BOTH joints passive, so that State.joint_force drives them (spec.joint_damping acts on both; the
    drive fields of the spec are ignored). Includes the held twin for settling and the rigid kinematics."""
    spec = spec or TwoLinkSpec(**kw)
    if spec.model not in TWO_LINK_MODELS:
        raise InputError(f"model must be one of {TWO_LINK_MODELS}, got {spec.model!r}")
    if not (isinstance(spec.elements, int) and spec.elements >= 1):
        raise InputError(f"elements must be an integer >= 1, got {spec.elements!r}")
    b, n1, n2, tip, off = _two_link_builder(spec, held=False)
    held = _two_link_builder(spec, held=True)[0]
    l1, l2 = spec.length1, spec.length2
    base = torch.as_tensor(np.array(b.node_pose))
    idx1, idx2 = torch.as_tensor(n1), torch.as_tensor(n2)

    def rz(angle, x0):
        """Rotations about the world z axis through (x0, 0, 0), (..., 4, 4)."""
        c, s = torch.cos(angle), torch.sin(angle)
        r = torch.zeros(angle.shape + (4, 4), dtype=angle.dtype, device=angle.device)
        r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1] = c, -s, s, c
        r[..., 2, 2] = r[..., 3, 3] = 1
        r[..., 0, 3], r[..., 1, 3] = x0 * (1 - c), -x0 * s
        return r

    def pose_fn(q):
        """Undeformed node poses at joint angles q (k, 2): link 1 turned by q1, link 2 by q2 about joint 2."""
        q = q.to(torch.float64)
        p0 = base.to(q)
        r1 = rz(q[:, 0], 0.0)
        poses = p0.expand(q.shape[0], -1, -1, -1).clone()
        poses[:, idx1] = r1[:, None] @ p0[idx1]
        poses[:, idx2] = (r1 @ rz(q[:, 1], l1))[:, None] @ p0[idx2]
        return poses

    def rigid_tip(q):
        q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
        return torch.stack([l1 * torch.cos(q1) + l2 * torch.cos(q12), l1 * torch.sin(q1) + l2 * torch.sin(q12),
                            torch.zeros_like(q1)], dim=1)

    reach = l1 + l2
    return ManipulatorScene(b, tip_node=tip, tip_offset=off, rigid_tip=rigid_tip, pose_fn=pose_fn, static_builder=held,
                            target_radius=(max(abs(l1 - l2), 0.15 * reach) + 0.05 * reach, 0.9 * reach))


class TwoLinkEnv(ManipulatorEnv):
    """Reaching with the seed two-link arm (horizontal plane, gravity along -z), both joints actuated.

    Args: num_envs, model ("RR", "RF", "FR", "FF"), elements per flexible link, device, spec (dict of further
    TwoLinkSpec fields, e.g. payload, joint_damping, d_outer) and any ManipulatorEnv keyword (control, dt,
    substeps, action_limit, torque_limit, kp, kd, reward_fn, init_noise, settle, ...).
    Defaults here: torque limits (20, 5) N m, rate limits 2 rad/s, PD gains kp (30, 8) N m/rad, kd (12, 2.5) N m s/rad."""

    def __init__(self, num_envs: int, model: str = "FF", elements: int = 2, device: str = "cpu", spec: dict | None = None,
                 **kw):
        kw.setdefault("torque_limit", (20.0, 5.0))
        kw.setdefault("kp", (30.0, 8.0))
        kw.setdefault("kd", (12.0, 2.5))
        scene = two_link_scene(TwoLinkSpec(model=model, elements=elements, **(spec or {})))
        super().__init__(scene, num_envs, device=device, **kw)
