"""The measured runs behind `advise`: a candidate two-link model, its simulation, its error against the reference
trajectory, and the JSON cache that keeps every measurement.

Every candidate is simulated once (two-link arm of formulation Sec. 7, drive q1 = t - sin t, passive elbow, gravity)
over [0, t_end]; its error against the reference trajectory and its steady-state cost (wall seconds per simulated
second per instance, on the device it ran on) are stored in a JSON cache keyed by the settings, so later calls only
run what is missing. The reference trajectory itself is cached as .npz beside the JSON file.

Quantities (all maxima over the sample times t_k of the candidate, k h_s <= t_end with h_s = max(h, sample_dt)):
  tip    max_k |tip(t_k) - tip_ref(t_k)| [m]            (3D tip position)
  tip_z  max_k |z_tip(t_k) - z_tip_ref(t_k)| [m]        (the sag, the robust quantity of Sec. 7.3)
  elbow  max_k |q2(t_k) - q2_ref(t_k)| [rad]            (passive elbow angle; the RR arm has no sag)
The reference is interpolated linearly in time (it is stored at every step, 1e-4 s by default).
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.io.atomic import savez, write_text
from flexwarp.io.schema import check_option
from flexwarp.labels import LINK_KINDS, format_label, parse_label
from flexwarp.provenance import device_name, git_commit
from flexwarp.scenes import TwoLinkSpec, tip_positions, two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions
from flexwarp.solver.options import solver_field

QUANTITIES = {"tip": "m", "tip_z": "m", "elbow": "rad"}
INERTIAS = ("lumped", "consistent")
PHYSICS_MODULES = ("flexwarp.kernels", "flexwarp.solver", "flexwarp.builder", "flexwarp.scenes", "flexwarp.sections")


def _source_files(module: str) -> list[Path]:
    """The .py files of a module, or of every module of a package."""
    spec = importlib.util.find_spec(module)
    if spec.submodule_search_locations:
        return sorted(p for d in spec.submodule_search_locations for p in Path(d).rglob("*.py"))
    return [Path(spec.origin)]


def _physics_fingerprint() -> str:
    """Hash of the kernel, solver and scene sources: a cache made by other physics code is discarded, not reused."""
    h = hashlib.sha1()
    for mod in PHYSICS_MODULES:
        for path in _source_files(mod):
            h.update(path.read_bytes())
    return h.hexdigest()[:12]


CACHE_VERSION = f"2-{_physics_fingerprint()}"


@dataclass(frozen=True)
class Candidate:
    """One model choice of the two-link arm. model: RR, RF, FR, FF (link 1, link 2; R rigid, F flexible);
    elements: per flexible link; dt [s]; rho_inf; inertia of the beams ("lumped" or "consistent")."""

    model: str = "FF"
    elements: int = 1
    dt: float = 1e-2
    rho_inf: float = 0.5
    inertia: str = "lumped"

    def __post_init__(self):
        if self.model not in LINK_KINDS:
            raise InputError(f"candidate.model must be one of {LINK_KINDS}, got {self.model!r}")
        if not (isinstance(self.elements, (int, np.integer)) and self.elements >= 1):
            raise InputError(f"candidate.elements must be an integer >= 1, got {self.elements!r}")
        check_option(solver_field("dt"), self.dt, "candidate.dt")
        check_option(solver_field("rho_inf"), self.rho_inf, "candidate.rho_inf")
        if self.inertia not in INERTIAS:
            raise InputError(f"candidate.inertia must be one of {INERTIAS}, got {self.inertia!r}")
        if self.model == "RR":  # no beams: element count and beam inertia do not apply
            object.__setattr__(self, "elements", 1)
            object.__setattr__(self, "inertia", "lumped")

    @classmethod
    def of_label(cls, label: str, dt: float, rho_inf: float = 0.5, inertia: str = "lumped",
                 field: str = "model") -> Candidate:
        """Candidate of a model label (RR, RF5, ...)."""
        lab = parse_label(label, field)
        return cls(lab.kinds, lab.elements, float(dt), float(rho_inf), inertia)

    @property
    def label(self) -> str:
        return format_label(self.model, self.elements)

    def describe(self) -> str:
        links = {"RR": "both links rigid", "RF": "rigid link 1, flexible link 2", "FR": "flexible link 1, rigid link 2",
                 "FF": "both links flexible"}[self.model]
        el = "" if self.model == "RR" else (f", {self.elements} element{'s' if self.elements > 1 else ''} per "
                                            f"flexible link, {self.inertia} inertia")
        return f"{self.label} ({links}{el}), h = {self.dt:g} s, rho_inf = {self.rho_inf:g}"

    def key(self) -> str:
        return f"{self.label}|{self.inertia}|dt={self.dt:.6g}|rho={self.rho_inf:.6g}"

    def reference_text(self) -> str:
        """The LABEL:DT:INERTIA:RHO form that parse_reference reads."""
        return f"{self.label}:{self.dt:g}:{self.inertia}:{self.rho_inf:g}"


DEFAULT_REFERENCE = Candidate("FF", 40, 1e-4, 0.5, "consistent")


def parse_number(name, text) -> float:
    """float(text), or InputError naming the option."""
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {text!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name} must be finite, got {text!r}")
    return x


def parse_reference(text: str) -> Candidate:
    """'FF40:1e-4:consistent[:0.5]' -> Candidate."""
    parts = str(text).split(":")
    if not 2 <= len(parts) <= 4:
        raise InputError(f"--reference must be LABEL:DT[:INERTIA[:RHO]] (e.g. FF40:1e-4:consistent), got {text!r}")
    dt = parse_number("--reference dt", parts[1])
    inertia = parts[2] if len(parts) > 2 else "consistent"
    rho = parse_number("--reference rho", parts[3]) if len(parts) > 3 else 0.5
    return Candidate.of_label(parts[0], dt, rho, inertia, field="--reference")


def default_cache_path() -> str:
    root = os.environ.get("FLEXWARP_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "flexwarp")
    return os.path.join(root, "advise.json")


# ---------------------------------------------------------------------------------------------
# Measuring one candidate
# ---------------------------------------------------------------------------------------------


@dataclass
class Trajectory:
    t: np.ndarray  # (K,) sample times [s]
    tip: np.ndarray  # (K, 3) tip of instance 0 [m]
    elbow: np.ndarray  # (K,) passive elbow angle of instance 0 [rad]
    status: int
    fail_time: float
    per_step_s: float  # steady-state wall time per instance-step [s]
    newton_iters: float  # mean Newton iterations per step (at the sample steps)
    steps: int
    warmup_s: float


def simulate(c: Candidate, t_end: float, device: str = "cpu", batch: int = 1, sample_dt: float = 1e-2,
             every_step: bool = False, min_timed_s: float = 0.3, max_repeat: int = 5) -> Trajectory:
    """Runs `batch` copies of candidate c over [0, t_end] and samples instance 0 every max(1, floor(sample_dt/h))
    steps (every step with every_step). Timing: the first step (eager + graph capture) and a throwaway warm-up copy
    are excluded; per_step_s = steady wall time / (steps - 1) / batch, sampling read-backs included. Short runs are
    repeated from the start (up to max_repeat times, until min_timed_s of timed wall) and the fastest repeat counts."""
    n = int(round(t_end / c.dt))
    if n < 1:
        raise InputError(f"t_end = {t_end} is shorter than one step of dt = {c.dt}")
    builder, hd = two_link(TwoLinkSpec(model=c.model, elements=c.elements, inertia=c.inertia))
    opts = SolverOptions(dt=c.dt, rho_inf=c.rho_inf)
    t0 = time.perf_counter()
    _run_once(builder, hd, opts, 1, batch, device, 1, True)  # compiles/loads kernels
    wp.synchronize_device(device)
    warm = time.perf_counter() - t0
    stride = 1 if every_step else max(1, int(math.floor(sample_dt / c.dt + 1e-9)))
    first = _run_once(builder, hd, opts, n, batch, device, stride, True)
    walls, total = [first["wall"]], first["wall"]
    while first["status"] == 0 and len(walls) < max_repeat and total < min_timed_s:
        w = _run_once(builder, hd, opts, n, batch, device, stride, False)["wall"]
        walls.append(w)
        total += w
    timed_steps = max(first["k"] - 1, 1)
    return Trajectory(first["t"], first["tip"], first["elbow"], first["status"], first["fail_time"],
                      min(walls) / timed_steps / batch, first["iters"], first["k"], warm)


def _run_once(builder, hd, opts, n, batch, device, stride, record):
    model, state = builder.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, opts)
    sim.initialize(state)
    ts, tips, elbows, iters = [0.0], [tip_positions(state, hd)[0]], [0.0], []
    status, fail_time = 0, float("nan")
    sim.step(state)  # eager step + graph capture: not timed
    k = 1
    wp.synchronize_device(device)
    t_start = time.perf_counter()
    while True:
        if k % stride == 0 or k == n:
            st = int(state.status.numpy()[0])
            if st != 0:
                status, fail_time = st, float(state.fail_time.numpy()[0])
                break
            if record:
                ts.append(k * opts.dt)
                tips.append(tip_positions(state, hd)[0])
                elbows.append(float(state.q.numpy()[0, 0]) if model.n_jcoord else 0.0)
                iters.append(float(state.newton_iters.numpy()[0]))
        if k >= n:
            break
        sim.step(state)
        k += 1
    wp.synchronize_device(device)
    wall = time.perf_counter() - t_start
    return dict(t=np.array(ts), tip=np.array(tips), elbow=np.array(elbows), status=status, fail_time=fail_time,
                iters=float(np.mean(iters)) if iters else float("nan"), k=k, wall=wall)


def errors_against(traj: Trajectory, ref: Trajectory) -> dict:
    """Max over the candidate's sample times of the deviation from the (linearly interpolated) reference."""
    if traj.status != 0:
        return {q: float("nan") for q in QUANTITIES}
    t = traj.t
    if t[-1] > ref.t[-1] + 1e-9:
        raise InputError(f"reference ends at t = {ref.t[-1]:g} s, before the candidate ({t[-1]:g} s)")
    rtip = np.stack([np.interp(t, ref.t, ref.tip[:, i]) for i in range(3)], axis=1)
    relb = np.interp(t, ref.t, ref.elbow)
    d = traj.tip - rtip
    return dict(tip=float(np.max(np.linalg.norm(d, axis=1))), tip_z=float(np.max(np.abs(d[:, 2]))),
                elbow=float(np.max(np.abs(traj.elbow - relb))))


# ---------------------------------------------------------------------------------------------
# Cache
# ---------------------------------------------------------------------------------------------


class Cache:
    """JSON file {"version", "runs": {key: entry}, "reference_checks": {key: entry}}; reference trajectories in
    <stem>_ref_<hash>.npz beside it."""

    def __init__(self, path: str | None = None):
        self.path = path or default_cache_path()
        self.data = {"version": CACHE_VERSION, "runs": {}, "reference_checks": {}}
        if os.path.exists(self.path):
            try:
                with open(self.path) as f:
                    data = json.load(f)
                if data.get("version") == CACHE_VERSION:
                    self.data.update(data)
            except (OSError, ValueError):
                pass  # unreadable cache: start afresh (it is only a cache)

    def save(self):
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        write_text(self.path, json.dumps(self.data, indent=1, sort_keys=True))

    def ref_path(self, ref_key: str) -> str:
        h = hashlib.sha1(ref_key.encode()).hexdigest()[:12]
        stem = os.path.splitext(os.path.abspath(self.path))[0]
        return f"{stem}_ref_{h}.npz"


def run_key(c: Candidate, t_end, ref_key, device, batch, sample_dt) -> str:
    return f"{c.key()}|T={t_end:.6g}|ref=[{ref_key}]|dev={device}|batch={batch}|sample={sample_dt:.6g}"


def reference_key(ref: Candidate, t_end) -> str:
    return f"{ref.key()}|T={t_end:.6g}"


def reference_trajectory(ref: Candidate, t_end: float, cache: Cache, device: str = "cpu", echo=None) -> Trajectory:
    """The reference at every step over [0, t_end] (cached .npz)."""
    key = reference_key(ref, t_end)
    path = cache.ref_path(key)
    if os.path.exists(path):
        z = np.load(path)
        if str(z["key"]) == key:
            return Trajectory(z["t"], z["tip"], z["elbow"], int(z["status"]), float(z["fail_time"]),
                              float(z["per_step_s"]), float(z["newton_iters"]), int(z["steps"]), 0.0)
    if echo:
        echo(f"reference {ref.describe()} over {t_end:g} s ...")
    tr = simulate(ref, t_end, device=device, every_step=True)
    _save_reference(ref, t_end, cache, tr)
    return tr


def _save_reference(ref, t_end, cache, tr):
    if tr.status != 0:
        raise RuntimeError(f"reference {ref.describe()} failed at t = {tr.fail_time:g} s")
    key = reference_key(ref, t_end)
    path = cache.ref_path(key)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    savez(path, key=key, t=tr.t, tip=tr.tip, elbow=tr.elbow, status=tr.status, fail_time=tr.fail_time,
          per_step_s=tr.per_step_s, newton_iters=tr.newton_iters, steps=tr.steps)


def measure(c: Candidate, t_end: float, ref: Candidate, cache: Cache, device: str = "cpu", batch: int = 1,
            sample_dt: float = 1e-2, refresh: bool = False, echo=None, save: bool = True) -> dict:
    """Cached entry of candidate c: errors (per quantity), cost (wall s per simulated s per instance), status."""
    rkey = reference_key(ref, t_end)
    key = run_key(c, t_end, rkey, device, batch, sample_dt)
    if not refresh and key in cache.data["runs"]:
        return cache.data["runs"][key]
    reft = reference_trajectory(ref, t_end, cache, device=device, echo=echo)
    tr = simulate(c, t_end, device=device, batch=batch, sample_dt=sample_dt)
    return _store(c, tr, reft, t_end, rkey, cache, device, batch, sample_dt, echo, save)


def _store(c, tr, reft, t_end, rkey, cache, device, batch, sample_dt, echo, save, concurrent=1) -> dict:
    """The cache entry of candidate c from its trajectory; concurrent > 1: timed beside other runs."""
    err = errors_against(tr, reft)
    entry = dict(candidate=asdict(c), label=c.label, errors=err, status=tr.status,
                 fail_time=None if math.isnan(tr.fail_time) else tr.fail_time,
                 per_step_s=tr.per_step_s, cost_s=tr.per_step_s / c.dt, newton_iters=tr.newton_iters,
                 steps=tr.steps, t_end=t_end, reference=rkey, device=device, device_name=device_name(device),
                 batch=batch, sample_dt=sample_dt, commit=git_commit(), date=time.strftime("%Y-%m-%d %H:%M"))
    if concurrent > 1:
        entry["concurrent_runs"] = concurrent  # its cost was timed while other runs shared the machine
    cache.data["runs"][run_key(c, t_end, rkey, device, batch, sample_dt)] = entry
    if save:
        cache.save()
    if echo:
        e = err["tip"]
        echo(f"  {c.describe()}: tip error {e * 1e3:.3g} mm, {entry['cost_s']:.3g} s per simulated s"
             + ("" if tr.status == 0 else f" (failed at t = {tr.fail_time:g} s)"))
    return entry


def _reference_checks(ref: Candidate) -> dict:
    """The reference's own convergence runs: the same model at 2 h, and half the elements at h (not for RR)."""
    out = {"time": Candidate(ref.model, ref.elements, 2 * ref.dt, ref.rho_inf, ref.inertia)}
    if ref.model != "RR":
        out["space"] = Candidate(ref.model, max(1, ref.elements // 2), ref.dt, ref.rho_inf, ref.inertia)
    return out


def _simulate_job(args):
    """One simulate() call in a worker process (spawn): (candidate, t_end, device, every_step, sample_dt)."""
    from flexwarp.runtime import init_warp

    init_warp()
    c, t_end, device, every_step, sample_dt = args
    return simulate(c, t_end, device=device, every_step=every_step, sample_dt=sample_dt)


def _parallel_reference(ref, checks, t_end, cache, device, workers, echo):
    """The reference and its check runs at once in `workers` processes; stores the reference .npz and the entries."""
    import concurrent.futures
    import multiprocessing

    jobs = [(ref, t_end, device, True, ref.dt)] + [(c, t_end, device, False, ref.dt) for c in checks.values()]
    if echo:
        echo(f"reference {ref.describe()} and its {len(checks)} convergence runs over {t_end:g} s in "
             f"{min(workers, len(jobs))} worker processes ...")
    with concurrent.futures.ProcessPoolExecutor(min(workers, len(jobs)),
                                                mp_context=multiprocessing.get_context("spawn")) as pool:
        trs = list(pool.map(_simulate_job, jobs))
    _save_reference(ref, t_end, cache, trs[0])
    rkey = reference_key(ref, t_end)
    return {name: _store(c, tr, trs[0], t_end, rkey, cache, device, 1, ref.dt, echo, False, len(jobs))
            for (name, c), tr in zip(checks.items(), trs[1:], strict=True)}


def check_reference(ref: Candidate, t_end: float, cache: Cache, device: str = "cpu", echo=None,
                    workers: int = 1) -> dict:
    """Own convergence of the reference: the same model at 2 h, and half the elements at h (errors of the reference
    run against each, i.e. the difference between the two finest references in time and in space). Cached.
    workers > 1: the reference and the check runs that are not cached yet run at once in worker processes (spawn;
    their errors are the same, their costs are marked concurrent_runs)."""
    key = reference_key(ref, t_end)
    if key in cache.data["reference_checks"]:
        return cache.data["reference_checks"][key]
    checks = _reference_checks(ref)
    if workers > 1 and not os.path.exists(cache.ref_path(key)):
        entries = _parallel_reference(ref, checks, t_end, cache, device, workers, echo)
    else:
        entries = {name: measure(c, t_end, ref, cache, device=device, sample_dt=ref.dt, echo=echo)
                   for name, c in checks.items()}
    out = {name: dict(candidate=checks[name].describe(), errors=e["errors"]) for name, e in entries.items()}
    cache.data["reference_checks"][key] = out
    cache.save()
    return out
