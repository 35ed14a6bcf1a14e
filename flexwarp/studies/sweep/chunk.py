"""One chunk of a sweep: its samples built as one heterogeneous batch (flexwarp.builder.finalize_batch), run to
t_end, and turned into one result row per sample. Each instance of the batch converges on its own, so a sample's
row does not depend on the chunk it runs in."""
from __future__ import annotations

import contextlib

import numpy as np

from flexwarp.drive_law import drive_law
from flexwarp.kernels.codes import status_text
from flexwarp.studies.sweep.config import SweepConfig
from flexwarp.studies.sweep.metrics import rigid_tip, series_metrics
from flexwarp.studies.sweep.sampling import sample_values
from flexwarp.studies.sweep.specs import sample_row, two_link_spec


class ChunkCancelled(Exception):
    """The sweep was stopped (Ctrl-C) while this chunk ran; its partial results are dropped."""


class Job:
    """Samples and chunking of one sweep (picklable: it is what Ray workers receive)."""

    def __init__(self, config: SweepConfig, chunk: int):
        self.config = config
        self.chunk = chunk
        self.values = sample_values(config)
        self.n = len(self.values)
        self.n_chunks = (self.n + chunk - 1) // chunk

    def ids(self, c) -> list:
        return list(range(c * self.chunk, min((c + 1) * self.chunk, self.n)))

    def run(self, c, device, fault_hook=None, attempt=0, lock=None, stop=None) -> list:
        if fault_hook is not None:
            fault_hook(c, attempt)
        ids = self.ids(c)
        return simulate_chunk(self.config, ids, self.values[ids], device=device, chunk_index=c, lock=lock, stop=stop)


class _Recorder:
    """Time series of a batch: tip (K, B, 3) [m], elbow angle (K, B) [rad], joint-1 torque (K, B) [N m]."""

    def __init__(self, n_steps, batch, handles):
        from flexwarp.scenes import tip_positions

        self._tip_positions = tip_positions
        self.handles = handles
        self.tip = np.empty((n_steps + 1, batch, 3))
        self.elbow = np.empty((n_steps + 1, batch))
        self.torque = np.empty((n_steps + 1, batch))
        self.row5 = 6 * handles.joint1 + 5  # tau_1 = -lam[6 j1 + 5]: moment about +z on link 1

    def __call__(self, k, state):
        self.tip[k] = self._tip_positions(state, self.handles)
        self.elbow[k] = state.q.numpy()[:, 0]
        self.torque[k] = -state.lam.numpy()[:, self.row5]


def _run_batch(config: SweepConfig, builders, rec: _Recorder, device, lock, stop):
    """Runs the batch to t_end, recording every step; returns the final State. lock: the local workers'
    set-up lock (set-up, initialisation and first step exclusive, later steps shared); stop: threading.Event."""
    from flexwarp.builder import finalize_batch
    from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

    exclusive = lock.exclusive if lock is not None else contextlib.nullcontext
    shared = lock.shared if lock is not None else contextlib.nullcontext
    with exclusive():
        model, state = finalize_batch(builders, device=device)
        if config.static_init:
            # static equilibrium under gravity with the elbow held at its initial angle (with vertical joint axes
            # the elbow needs no torque, so this is the true equilibrium; a free elbow makes statics singular)
            solve_static(model, state, load_steps=2, hold=[rec.handles.joint2])
        sim = GeneralizedAlpha(model, SolverOptions(dt=config.dt, rho_inf=config.rho_inf, max_iter=config.max_iter))
        sim.initialize(state)
        rec(0, state)
        sim.step(state)
        rec(1, state)
    for k in range(2, config.n_steps + 1):
        if stop is not None and stop.is_set():
            raise ChunkCancelled()
        with shared():
            sim.step(state)
            rec(k, state)
    return state


def simulate_chunk(config: SweepConfig, sample_ids, values, device="cpu", chunk_index=0, lock=None,
                   stop=None) -> list:
    """Runs samples as one heterogeneous batch on `device`; returns one result row (dict) per sample. lock: a
    backends.SetupLock shared by concurrent workers (None when running alone); stop: a threading.Event that
    cancels the chunk between steps (ChunkCancelled)."""
    from flexwarp.scenes import two_link

    values = np.asarray(values, dtype=np.float64).reshape(len(sample_ids), len(config.param_names))
    specs = [two_link_spec(config, v) for v in values]
    built = [two_link(s) for s in specs]
    builders = [b for b, _ in built]
    hd = built[0][1]
    ns = config.n_steps
    rec = _Recorder(ns, len(specs), hd)
    state = _run_batch(config, builders, rec, device, lock, stop)
    status = state.status.numpy()
    fail_time = state.fail_time.numpy()
    t = np.arange(ns + 1) * config.dt
    rows = []
    for i, (sid, s, b) in enumerate(zip(sample_ids, specs, builders, strict=True)):
        j1 = b.joints[hd.joint1]
        th1 = drive_law(j1.drive, j1.drive_params[0], t)[0]
        rigid = rigid_tip(s.length1, s.length2, th1, rec.elbow[:, i])
        keep = slice(None) if status[i] == 0 else t < fail_time[i] - 0.5 * config.dt  # steps before a failure
        kk = np.arange(ns + 1)[keep]
        m = series_metrics(t[kk], rec.tip[kk, i], rigid[kk], rec.torque[kk, i], config.settle_fraction,
                           config.settle_about)
        row = dict(chunk=int(chunk_index), **sample_row(config, sid, values[i]))
        row.update(m)
        row.update(status=int(status[i]), status_name=status_text(status[i]), fail_time=float(fail_time[i]))
        rows.append(row)
    return rows
