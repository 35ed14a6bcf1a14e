"""A rollout that can be differentiated: the forward run on the existing solver (any device), with per-step inputs,
parameters and outputs, and a tape of the converged steps, stored or recomputed from checkpoints
(docs/derivatives_adjoint.md §3)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexwarp.builder import make_state
from flexwarp.derivatives.backend import make_backend
from flexwarp.derivatives.inputs import InputMap
from flexwarp.derivatives.outputs import output_size, output_values
from flexwarp.derivatives.parameters import ParamSet
from flexwarp.derivatives.step_jacobians import StepJacobians
from flexwarp.errors import InputError
from flexwarp.kernels.codes import Status, status_text
from flexwarp.model import Model, State
from flexwarp.solver import GeneralizedAlpha, SolverOptions

STATE_KEYS = ("pose", "q", "v", "vdot", "a", "lam")


@dataclass
class Tape:
    """What the backward pass needs: the initial state, checkpoints (full states before step n, every k steps)
    and, without checkpointing, every step's record."""

    inputs: np.ndarray
    theta: np.ndarray
    initial: dict
    init_record: dict | None
    every: int
    checkpoints: dict = field(default_factory=dict)
    records: list | None = None
    failed: np.ndarray | None = None  # (B,) bool: instances that failed or were frozen (on_failure="nan")


def identity_where(xp, a, mask):
    """a (B, n, n) with the matrices of the instances in mask (B,) bool replaced by the identity (in place)."""
    if mask is not None and np.any(mask):
        a[xp.index(np.nonzero(mask)[0])] = xp.eye(a.shape[-1], int(np.sum(mask)))
    return a


class Rollout:
    """Differentiable rollout of a batched model.

    rollout = Rollout(model, options, outputs=[NodePoint(tip, offset)], params=[Param.scale("elem_stiffness")],
                      forces="all", targets="all", initialize=False, checkpoint=None, tendons="all",
                      strains="all", backend="numpy")
    y, tape = rollout.run(state, u, theta)      # u (B, N, nu), theta (B, P) -> y (B, N, m) after steps 1..N

    state is the initial State (not modified; consistent accelerations unless initialize=True, which calls
    GeneralizedAlpha.initialize at theta and differentiates it). checkpoint=k keeps a full state every k steps and
    recomputes the k steps of a segment in the backward pass (memory O(N/k + k) states instead of O(N)).
    backend "torch" keeps the per-step dense matrices on the model's device and solves them there (backend.py).
    on_failure "raise" (default) refuses a rollout in which any instance fails or is frozen; "nan" carries on: the
    failed instances are flagged (rollout.failed, tape.failed, (B,) bool), their outputs from the failing step on
    and their derivatives come back NaN, and their steps are linearised at the initial state (a regular matrix) so
    that no other instance's solve sees them (docs/derivatives_adjoint.md §2).
    The model is shallow-copied with per-instance parameter arrays (ParamSet); the caller's model is untouched.
    """

    def __init__(self, model: Model, options: SolverOptions, outputs=(), params=(), forces="all", targets="all",
                 initialize: bool = False, checkpoint: int | None = None, tendons="all", strains="all",
                 backend: str = "numpy", on_failure: str = "raise"):
        if on_failure not in ("raise", "nan"):
            raise InputError(f"on_failure must be 'raise' or 'nan', got {on_failure!r}")
        self.on_failure = on_failure
        self.failed = np.zeros(model.batch, bool)
        self._safe = None
        if checkpoint is not None and not (isinstance(checkpoint, int) and checkpoint >= 1):
            raise InputError(f"checkpoint must be None or an integer >= 1, got {checkpoint!r}")
        self.pset = ParamSet(model, params)
        self.model = self.pset.model
        self.options = options
        self.outputs = list(outputs)
        self.inputs = InputMap(self.model, forces, targets, tendons, strains)
        self.initialize = initialize
        self.checkpoint = checkpoint
        self.sim = GeneralizedAlpha(self.model, options)
        if self.sim._has_charts:
            raise InputError("derivatives do not cover re-charted (planar, spherical) passive joints yet")
        self.work = make_state(self.model)
        self.jac = StepJacobians(self.model, options, self.pset, self.inputs, make_backend(backend, model.device))

    @property
    def n_inputs(self) -> int:
        return self.inputs.size

    @property
    def n_params(self) -> int:
        return self.pset.count

    @property
    def n_outputs(self) -> int:
        return output_size(self.model, self.outputs)

    def default_inputs(self, state: State, steps: int) -> np.ndarray:
        """u (B, steps, nu) holding the state's current joint forces and targets."""
        return np.repeat(self.inputs.current(state)[:, None, :], steps, axis=1)

    def _check(self, n):
        # a frozen instance does not move (its status may read OK, e.g. a state whose status was reset): its
        # derivatives would come out as silent zeros, so it is refused like a failed one
        st, frozen = self.work.status.numpy(), self.work.frozen.numpy()
        bad_mask = (st != Status.OK) | (frozen != 0)
        bad = np.nonzero(bad_mask)[0]
        if self.on_failure == "nan":
            self.failed |= bad_mask
            return
        if bad.size:
            why = status_text(st[bad[0]]) if st[bad[0]] != Status.OK else "frozen"
            raise RuntimeError(f"rollout step {n}: instance(s) {bad.tolist()} failed (instance {bad[0]}: {why}); "
                               "derivatives need converged steps")

    def _record(self, time_before, base) -> dict:
        w = self.work
        rec = {k: getattr(w, k).numpy().copy() for k in STATE_KEYS}
        rec["time"] = time_before
        rec["xi"] = self.options.dt * self.sim.ws.dq.numpy()
        rec["joint_force"] = w.joint_force.numpy().copy()
        rec["drive_target"] = w.drive_target.numpy().copy()
        rec["load_factor"] = base["load_factor"]
        for k in ("tendon_tension", "strain_input"):
            rec[k] = getattr(w, k).numpy().copy()
        if self.failed.any():
            self._sanitize(rec)
        return rec

    def _sanitize(self, rec):
        """A failed instance's record becomes the initial state with a zero increment (its derivatives are NaN
        in the end; this only keeps its step matrix regular and finite)."""
        f = self.failed
        for k in STATE_KEYS:
            rec[k][f] = self._safe[k][f]
        rec["xi"][f] = 0.0

    def _start(self, state: State, theta):
        b, p = self.model.batch, self.n_params
        theta = np.zeros((b, p)) if theta is None else np.broadcast_to(np.asarray(theta, float), (b, p)).copy()
        self.pset.set(theta)
        self.jac.invalidate()
        self.work.assign(state)
        self.failed = self.jac.skip = np.zeros(b, bool)
        self._safe = {k: getattr(self.work, k).numpy().copy() for k in STATE_KEYS}
        init_rec = None
        if self.initialize:
            init_rec = self._init_record()
            self.sim.initialize(self.work)
            self._check(0)
            init_rec["vdot"] = self.work.vdot.numpy().copy()
            init_rec["lam"] = self.work.lam.numpy().copy()
            for k in ("vdot", "lam"):
                init_rec[k][self.failed] = self._safe[k][self.failed]
        base = self.work.to_numpy()
        self._safe = {k: base[k] for k in STATE_KEYS}
        return theta, base, init_rec

    def _init_record(self):
        w = self.work
        rec = {k: getattr(w, k).numpy().copy() for k in STATE_KEYS}
        for k in ("time", "joint_force", "drive_target", "load_factor", "tendon_tension", "strain_input"):
            rec[k] = getattr(w, k).numpy().copy()
        return rec

    def step(self, n, u_n, base) -> dict:
        """Applies u_n (B, nu), advances one step and returns its record."""
        self.inputs.apply(self.work, u_n, base["joint_force"], base["drive_target"], base)
        t = self.work.time.numpy().copy()
        self.sim.step(self.work)
        self._check(n)
        return self._record(t, base)

    def run(self, state: State, u=None, theta=None, steps: int | None = None, record: bool = True):
        """Forward run: returns (y (B, N, m), Tape). u None holds the state's inputs for `steps` steps."""
        if u is None:
            if steps is None:
                raise InputError("run needs inputs u (B, N, nu) or a number of steps")
            u = self.default_inputs(state, steps)
        u = np.asarray(u, float)
        b = self.model.batch
        if u.ndim != 3 or u.shape[0] != b or u.shape[2] != self.n_inputs:
            raise InputError(f"inputs must have shape (batch {b}, steps, nu {self.n_inputs}), got {u.shape}")
        theta, base, init_rec = self._start(state, theta)
        every = self.checkpoint or max(u.shape[1], 1)
        tape = Tape(u, theta, base, init_rec, every, records=[] if self.checkpoint is None else None,
                    failed=self.failed)
        y = np.zeros((b, u.shape[1], self.n_outputs))
        for n in range(u.shape[1]):
            if record and self.checkpoint is not None and n % every == 0:
                tape.checkpoints[n] = self.work.to_numpy()
            rec = self.step(n, u[:, n], base)
            if record and tape.records is not None:
                tape.records.append(rec)
            y[:, n] = output_values(self.model, self.outputs, rec)
            y[self.failed, n] = np.nan
        tape.failed = self.failed.copy()
        return y, tape

    def segment(self, tape: Tape, start: int) -> list:
        """Records of steps start .. start + every - 1, recomputed from the checkpoint at `start`."""
        if tape.records is not None:
            return tape.records[start : start + tape.every]
        self.pset.set(tape.theta)
        self.jac.invalidate()
        self.work.from_numpy(tape.checkpoints[start])
        if tape.failed is not None:
            self.failed = self.jac.skip = tape.failed.copy()
        base = tape.initial
        self._safe = {k: base[k] for k in STATE_KEYS}
        stop = min(start + tape.every, tape.inputs.shape[1])
        return [self.step(n, tape.inputs[:, n], base) for n in range(start, stop)]
