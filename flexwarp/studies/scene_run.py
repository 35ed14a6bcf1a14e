"""Runs a loaded scene: ``run_scene(scene, batch=...) -> RunResult`` steps `batch` copies, records the chosen
frames, writes checkpoints and resumes from one bit for bit (the Newton workspace is rebuilt from the State at
the start of each step, and `initialize` is not called again on resume). With [solver] coordinates = "joint" a
resumed run agrees to the Newton tolerance, not bit for bit: JointCoordinates keeps its iteration matrix from step
to step (formulation Sec. 15.3) and that matrix is not in the checkpoint.

Ctrl-C during the stepping loop stops after the step in progress; with a checkpoint path the checkpoint is
written there first, and RunInterrupted (a KeyboardInterrupt) says where it stopped.
"""
from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from flexwarp.errors import InputError
from flexwarp.io import budget, readers
from flexwarp.io.run_files import read_checkpoint, scene_fingerprint, write_checkpoint, write_npz
from flexwarp.io.scene_loader import load_scene
from flexwarp.kernels.codes import status_text

MAX_RECORD_BYTES = 4 * 2**30  # recording arrays of one run


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run cleanly after `step` (time [s]); `checkpoint` is the file then written, or None."""

    def __init__(self, step: int, time: float, checkpoint=None):
        super().__init__(f"interrupted after step {step} (t = {time:g} s)")
        self.step, self.time, self.checkpoint = step, time, checkpoint


@dataclass
class RunResult:
    """Recorded run: t (T,) [s], step (T,), positions (B, T, F, 3) [m], rotations (B, T, F, 3, 3), status (B,),
    fail_time (B,) [s], newton_iters (B, T), frames (F,) names, pose0 (T, nn, 4, 4) node poses of instance 0 (for
    the animation), topology for drawing, wall time of the stepping loop [s] and the steps taken in this call."""

    t: np.ndarray
    step: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    status: np.ndarray
    fail_time: np.ndarray
    newton_iters: np.ndarray
    frames: list
    pose0: np.ndarray
    drawing: dict
    name: str = "scene"
    dt: float = 0.0
    wall_s: float = 0.0
    steps_run: int = 0
    batch: int = 1
    final_state: dict | None = None  # State.to_numpy() at the end

    @property
    def failed(self):
        """(instance, status code, time [s]) of every failed instance."""
        return [(int(i), int(self.status[i]), float(self.fail_time[i])) for i in np.flatnonzero(self.status != 0)]

    def failure_lines(self) -> list:
        return [f"  instance {i}: {status_text(st)} at t = {tf:.6g} s" for i, st, tf in self.failed]

    def arrays(self) -> dict:
        """The arrays of the run file (docs/scene_format.md, `flexwarp run` output)."""
        return dict(t=self.t, step=self.step, positions=self.positions, rotations=self.rotations, status=self.status,
                    fail_time=self.fail_time, newton_iters=self.newton_iters, frames=np.array(self.frames, dtype=str),
                    pose0=self.pose0, name=np.array(self.name), dt=np.array(self.dt), wall_s=np.array(self.wall_s),
                    batch=np.array(self.batch), **{f"draw_{k}": v for k, v in self.drawing.items()})

    def save(self, path):
        write_npz(path, self.arrays(), "--out")

    def summary(self) -> str:
        n = self.steps_run
        rate = n * self.batch / self.wall_s if self.wall_s > 0 else float("inf")
        return (f"{self.name}: {n} steps x {self.batch} instances in {self.wall_s:.3f} s "
                f"({rate:.0f} instance-steps/s), failed to converge: {len(self.failed)}")


def drawing(builder) -> dict:
    """Element and joint topology of a builder (what the animation draws), as arrays."""
    nj = len(builder.joints)
    return dict(
        elem_node=np.array([e.nodes for e in builder.elements], dtype=np.int64).reshape(-1, 2),
        joint_parent=np.array([j.parent for j in builder.joints], dtype=np.int64),
        joint_child=np.array([j.child for j in builder.joints], dtype=np.int64),
        joint_frame_parent=np.array([j.ca for j in builder.joints]).reshape(nj, 4, 4),
        joint_frame_child=np.array([j.cb for j in builder.joints]).reshape(nj, 4, 4),
        joint_type=np.array([j.kind for j in builder.joints], dtype=str),
        node_names=np.array(builder.node_names, dtype=str),
    )


class Recording:
    """Recorded steps (0, every, 2 every, ..., and the last): frame positions and rotations of every instance,
    Newton iterations, and every node pose of instance 0."""

    def __init__(self, batch, n_steps, every, nodes, n_node):
        self.nodes = np.array(nodes, dtype=np.int64)
        self.steps = sorted(set(range(0, n_steps + 1, every)) | {n_steps})
        self.slot = {s: i for i, s in enumerate(self.steps)}
        nt, nf = len(self.steps), len(self.nodes)
        self.pos = np.full((batch, nt, nf, 3), np.nan)
        self.rot = np.full((batch, nt, nf, 3, 3), np.nan)
        self.iters = np.zeros((batch, nt), dtype=np.int32)
        self.pose0 = np.full((nt, n_node, 4, 4), np.nan)

    def record(self, k, state):
        """Records step k if it is a recorded step."""
        if k not in self.slot:
            return
        i = self.slot[k]
        p = state.pose.numpy()
        sel = p[:, self.nodes]
        self.pos[:, i] = sel[:, :, :3, 3]
        self.rot[:, i] = sel[:, :, :3, :3]
        self.iters[:, i] = state.newton_iters.numpy()
        self.pose0[i] = p[0]

    def restore(self, rec: dict, k0: int, state):
        """Takes over a checkpoint's recording up to its step k0 (and records k0 if it holds no such entry)."""
        if rec:
            for j, s in enumerate(rec["step"].tolist()):
                if s in self.slot and s <= k0:
                    i = self.slot[s]
                    self.pos[:, i], self.rot[:, i] = rec["positions"][:, j], rec["rotations"][:, j]
                    self.iters[:, i], self.pose0[i] = rec["newton_iters"][:, j], rec["pose0"][j]
        if k0 in self.slot and np.isnan(self.pos[0, self.slot[k0], 0, 0] if len(self.nodes) else 0.0):
            self.record(k0, state)

    def so_far(self, k) -> dict:
        n = len([s for s in self.steps if s <= k])
        return dict(step=np.array(self.steps[:n]), positions=self.pos[:, :n], rotations=self.rot[:, :n],
                    newton_iters=self.iters[:, :n], pose0=self.pose0[:n])


@contextlib.contextmanager
def deferred_interrupt():
    """While active, a first Ctrl-C only sets `flag["stop"]` (the loop stops at the next step boundary); a second
    one interrupts at once. Off the main thread signals cannot be caught: nothing changes there."""
    flag = {"stop": False}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        if flag["stop"]:
            raise KeyboardInterrupt
        flag["stop"] = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def _check_override(flag, value, low_ok):
    if value is None:
        return None
    if not (readers.is_number(value) and math.isfinite(value) and (value >= 0 if low_ok else value > 0)):
        what = "a number >= 0" if low_ok else "a positive number"
        raise InputError(f"{flag}: expected {what} [s], got {value!r}")
    return float(value)


def _resumed_settings(spec, ck, resume, builder, dt, t_end, batch):
    """Solver spec and batch of a resumed run: the checkpoint's dt, t_end and batch unless given (a given dt or
    batch must equal the checkpoint's); every other setting of the scene must equal the checkpoint's."""
    stored = ck["solver"]
    batch = int(ck["batch"]) if batch is None else batch
    if int(ck["batch"]) != batch:
        raise InputError(f"--batch: expected the checkpoint's batch {int(ck['batch'])}, got {batch}")
    if str(ck["fingerprint"]) != scene_fingerprint(builder):
        raise InputError(f"--resume: checkpoint {str(resume)!r} was written for a different scene (parameters, "
                         "topology or initial state differ)")
    spec = spec.replace(dt=float(stored["dt"]) if dt is None else dt,
                        t_end=float(stored.get("t_end", spec.t_end)) if t_end is None else t_end)
    mine = spec.settings()
    for k, v in stored.items():
        if k != "t_end" and k in mine and mine[k] != v:
            flag = "--dt" if k == "dt" else f"solver.{k}"
            raise InputError(f"{flag}: expected the checkpoint's {k} = {v!r} (a resumed run keeps the solver "
                             f"settings), got {mine[k]!r}")
    return spec, batch


def _check_record_size(n_steps, rec_spec, batch, n_node):
    n_rec = n_steps // rec_spec.every + 2
    need = n_rec * (batch * (len(rec_spec.nodes) * 12 + 1) + 16 * n_node) * 8
    if need > MAX_RECORD_BYTES:
        raise InputError(f"record: {n_steps} steps recorded every {rec_spec.every} for {batch} instance(s) need "
                         f"{need / 2**30:.1f} GiB; expected at most {MAX_RECORD_BYTES / 2**30:.0f} GiB (raise "
                         "[record] every, or shorten t_end)")


class _Checkpointer:
    """Writes the checkpoint of a run (None path: nothing)."""

    def __init__(self, path, spec, builder, batch, device, rec_spec, frames, name):
        self.path, self.spec, self.batch, self.device, self.every = path, spec, batch, device, rec_spec.every
        self.fingerprint = scene_fingerprint(builder) if path else None
        self.described = dict(frames=np.array(frames, dtype=str), name=np.array(name),
                              **{f"draw_{k}": v for k, v in drawing(builder).items()}) if path else None

    def write(self, state, step, recording):
        if self.path:
            write_checkpoint(self.path, state.to_numpy(), step, self.spec.settings(), self.fingerprint, self.batch,
                             self.device, recording.so_far(step), self.every, self.described)


def _step_loop(sim, state, k0, n_steps, recording, checkpointer, checkpoint_every, bar):
    """Steps k0 -> n_steps; Ctrl-C stops after the step in progress (checkpoint written, RunInterrupted)."""
    with deferred_interrupt() as flag:
        for k in range(k0, n_steps):
            sim.step(state)
            recording.record(k + 1, state)
            if bar is not None:
                bar.update()
            if flag["stop"]:
                checkpointer.write(state, k + 1, recording)
                raise RunInterrupted(k + 1, (k + 1) * sim.options.dt, checkpointer.path)
            if checkpoint_every and (k + 1) % checkpoint_every == 0 and k + 1 < n_steps:
                checkpointer.write(state, k + 1, recording)


def _progress_bar(progress, n_steps, k0, name):
    if not (progress and n_steps > k0):
        return None
    from tqdm import tqdm

    return tqdm(total=n_steps, initial=k0, unit="step", desc=name, delay=1.0, file=sys.stderr, leave=False)


def run_scene(scene, batch=1, device="cpu", dt=None, t_end=None, progress=False, checkpoint=None,
              checkpoint_every=0, resume=None, base_dir=None) -> RunResult:
    """Simulates `batch` copies of a scene and records its frames.

    scene: (builder, record_spec, solver_spec) from load_scene, or anything load_scene reads. dt, t_end override
    [solver]. checkpoint: path written at the end (and every `checkpoint_every` steps, and on Ctrl-C); resume: a
    checkpoint path to continue from (same scene and solver settings; dt, t_end and batch default to the
    checkpoint's; the result matches the uninterrupted run bit for bit (joint coordinates: to the Newton tolerance,
    module docstring) and holds the whole recording from t = 0)."""
    import warp as wp

    from flexwarp.solver import make_solver

    builder, rec_spec, spec = scene if isinstance(scene, tuple) else load_scene(scene, base_dir=base_dir)
    dt, t_end = _check_override("--dt", dt, False), _check_override("--t-end", t_end, True)
    ck = read_checkpoint(resume) if resume is not None else None
    if ck is not None:
        spec, batch = _resumed_settings(spec, ck, resume, builder, dt, t_end, batch)
    else:
        spec = spec.replace(**{k: v for k, v in (("dt", dt), ("t_end", t_end)) if v is not None})
        batch = 1 if batch is None else batch
    if not (isinstance(batch, int) and not isinstance(batch, bool) and batch >= 1):
        raise InputError(f"--batch: expected an integer >= 1, got {batch!r}")
    n_steps = budget.check_steps(spec.t_end, spec.dt, "--dt/--t-end")
    _check_record_size(n_steps, rec_spec, batch, len(builder.node_pose))
    info = getattr(builder, "scene_info", None)
    name = getattr(info, "name", "scene")
    model, state = builder.finalize(batch=batch, device=device)
    sim = make_solver(model, spec.options)
    recording = Recording(batch, n_steps, rec_spec.every, rec_spec.nodes, model.n_node)
    checkpointer = _Checkpointer(checkpoint, spec, builder, batch, device, rec_spec, rec_spec.frames, name)
    if ck is not None:
        k0 = int(ck["step"])
        if k0 > n_steps:
            raise InputError(f"--t-end: expected a time >= the checkpoint's {k0 * spec.dt:g} s, got {spec.t_end:g}")
        try:
            state.from_numpy(ck["state"])
        except (KeyError, ValueError) as e:
            raise InputError(f"--resume: checkpoint state does not fit this scene ({e})") from None
        recording.restore(ck["rec"], k0, state)
    else:
        k0 = 0
        sim.initialize(state)
        recording.record(0, state)
    bar = _progress_bar(progress, n_steps, k0, name)
    t0 = time.perf_counter()
    try:
        _step_loop(sim, state, k0, n_steps, recording, checkpointer, checkpoint_every, bar)
    finally:
        wp.synchronize()
        wall = time.perf_counter() - t0
        if bar is not None:
            bar.close()
    checkpointer.write(state, n_steps, recording)
    steps = np.array(recording.steps)
    return RunResult(t=steps * spec.dt, step=steps, positions=recording.pos, rotations=recording.rot,
                     status=state.status.numpy().copy(), fail_time=state.fail_time.numpy().copy(),
                     newton_iters=recording.iters, frames=list(rec_spec.frames), pose0=recording.pose0,
                     drawing=drawing(builder), name=name, dt=spec.dt, wall_s=wall, steps_run=n_steps - k0,
                     batch=batch, final_state=state.to_numpy())
