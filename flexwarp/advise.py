"""Model no more than a scene needs: the cheapest two-link model (rigid or flexible per link, elements per link, step
size, rho_inf, inertia) whose error against a converged reference meets a tolerance, picked from measured runs.

Every candidate is simulated once (two-link arm of formulation Sec. 7, drive q1 = t - sin t, passive elbow, gravity)
over [0, t_end]; its error against the reference trajectory and its steady-state cost (wall seconds per simulated
second per instance, on the device it ran on) are stored in a JSON cache keyed by the settings, so later calls only
run what is missing. The reference trajectory itself is cached as .npz beside the JSON file.

Quantities (all maxima over the sample times t_k of the candidate, k h_s <= t_end with h_s = max(h, sample_dt)):
  tip    max_k |tip(t_k) - tip_ref(t_k)| [m]            (3D tip position)
  tip_z  max_k |z_tip(t_k) - z_tip_ref(t_k)| [m]        (the sag, the robust quantity of Sec. 7.3)
  elbow  max_k |q2(t_k) - q2_ref(t_k)| [rad]            (passive elbow angle; the RR arm has no sag)
The reference is interpolated linearly in time (it is stored at every step, 1e-4 s by default).

    from flexwarp.advise import advise
    a = advise(quantity="tip", tolerance=5e-3, t_end=1.0)
    print(a.explanation)

    flexwarp advise --tolerance 0.005 [--t-end 1] [--quantity tip] [--models RR,FF,FF2] [--steps 1e-2,1e-3]
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import os
import platform
import re
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from flexwarp.errors import InputError

QUANTITIES = {"tip": "m", "tip_z": "m", "elbow": "rad"}
MODELS = ("RR", "RF", "FR", "FF")
INERTIAS = ("lumped", "consistent")
def _physics_fingerprint() -> str:
    """Hash of the kernel and solver sources: a cache made by other physics code is discarded, not reused."""
    import hashlib

    import flexwarp.kernels as kern

    h = hashlib.sha1()
    kdir = os.path.dirname(kern.__file__)
    here = os.path.dirname(os.path.abspath(__file__))
    files = sorted(os.path.join(kdir, f) for f in os.listdir(kdir) if f.endswith(".py"))
    sdir = os.path.join(here, "solver")
    files += sorted(os.path.join(sdir, f) for f in os.listdir(sdir) if f.endswith(".py"))
    files += [os.path.join(here, f) for f in ("builder.py", "scenes.py", "sections.py")]
    for path in files:
        with open(path, "rb") as fh:
            h.update(fh.read())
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
        if self.model not in MODELS:
            raise InputError(f"candidate.model must be one of {MODELS}, got {self.model!r}")
        if not (isinstance(self.elements, (int, np.integer)) and self.elements >= 1):
            raise InputError(f"candidate.elements must be an integer >= 1, got {self.elements!r}")
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            raise InputError(f"candidate.dt must be a positive number, got {self.dt!r}")
        if not (isinstance(self.rho_inf, (int, float)) and 0.0 <= self.rho_inf <= 1.0):
            raise InputError(f"candidate.rho_inf must lie in [0, 1], got {self.rho_inf!r}")
        if self.inertia not in INERTIAS:
            raise InputError(f"candidate.inertia must be one of {INERTIAS}, got {self.inertia!r}")
        if self.model == "RR":  # no beams: element count and beam inertia do not apply
            object.__setattr__(self, "elements", 1)
            object.__setattr__(self, "inertia", "lumped")

    @property
    def label(self) -> str:
        return model_label(self.model, self.elements)

    def describe(self) -> str:
        links = {"RR": "both links rigid", "RF": "rigid link 1, flexible link 2", "FR": "flexible link 1, rigid link 2",
                 "FF": "both links flexible"}[self.model]
        el = "" if self.model == "RR" else f", {self.elements} element{'s' if self.elements > 1 else ''} per flexible link, {self.inertia} inertia"
        return f"{self.label} ({links}{el}), h = {self.dt:g} s, rho_inf = {self.rho_inf:g}"

    def key(self) -> str:
        return f"{self.label}|{self.inertia}|dt={self.dt:.6g}|rho={self.rho_inf:.6g}"


DEFAULT_REFERENCE = Candidate("FF", 40, 1e-4, 0.5, "consistent")


def model_label(model: str, elements: int) -> str:
    return model if model == "RR" or elements == 1 else f"{model}{elements}"


def parse_label(text: str) -> tuple[str, int]:
    """'RR', 'RF', 'FR5', 'FF10' -> (model, elements per flexible link)."""
    m = re.fullmatch(r"\s*(RR|RF|FR|FF)(\d*)\s*", str(text))
    if not m:
        raise InputError(f"model label must be RR, RF, FR or FF followed by an optional element count (e.g. FF5), got {text!r}")
    n = int(m.group(2) or 1)
    if n < 1:
        raise InputError(f"element count must be >= 1, got {text!r}")
    if m.group(1) == "RR" and n != 1:
        raise InputError(f"RR has no flexible link, got {text!r}")
    return m.group(1), n


def parse_reference(text: str) -> Candidate:
    """'FF40:1e-4:consistent[:0.5]' -> Candidate."""
    parts = str(text).split(":")
    if not 2 <= len(parts) <= 4:
        raise InputError(f"--reference must be LABEL:DT[:INERTIA[:RHO]] (e.g. FF40:1e-4:consistent), got {text!r}")
    model, ne = parse_label(parts[0])
    dt = _float("--reference dt", parts[1])
    inertia = parts[2] if len(parts) > 2 else "consistent"
    rho = _float("--reference rho", parts[3]) if len(parts) > 3 else 0.5
    return Candidate(model, ne, dt, rho, inertia)


def _float(name, text):
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {text!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name} must be finite, got {text!r}")
    return x


def default_candidates(models=("RR", "RF", "FR", "FF", "RF2", "FR2", "FF2", "RF5", "FR5", "FF5", "FF10"),
                       steps=(1e-1, 5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3), rhos=(0.5, 0.9), inertias=("lumped",)):
    out = []
    for lab, h, rho, inertia in itertools.product(models, steps, rhos, inertias):
        m, ne = parse_label(lab)
        c = Candidate(m, ne, float(h), float(rho), inertia)
        if c not in out:
            out.append(c)
    return out


def default_cache_path() -> str:
    root = os.environ.get("FLEXWARP_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "flexwarp")
    return os.path.join(root, "advise.json")


def git_commit() -> str:
    import subprocess

    try:
        here = os.path.dirname(os.path.abspath(__file__))
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=here,
                              timeout=5).stdout.strip() or "unknown"
    except Exception:
        return "unknown"


def device_name(device: str) -> str:
    import warp as wp

    d = wp.get_device(device)
    if d.is_cuda:
        return d.name
    return f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"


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
    import warp as wp

    from flexwarp.scenes import TwoLinkSpec, two_link
    from flexwarp.solver import SolverOptions

    n = int(round(t_end / c.dt))
    if n < 1:
        raise InputError(f"t_end = {t_end} is shorter than one step of dt = {c.dt}")
    spec = TwoLinkSpec(model=c.model, elements=c.elements, inertia=c.inertia)
    builder, hd = two_link(spec)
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
    import warp as wp

    from flexwarp.scenes import tip_positions
    from flexwarp.solver import GeneralizedAlpha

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
        d = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(d, exist_ok=True)
        tmp = f"{self.path}.{os.getpid()}.tmp"
        with open(tmp, "w") as f:
            json.dump(self.data, f, indent=1, sort_keys=True)
        os.replace(tmp, self.path)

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
    if tr.status != 0:
        raise RuntimeError(f"reference {ref.describe()} failed at t = {tr.fail_time:g} s")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez(path, key=key, t=tr.t, tip=tr.tip, elbow=tr.elbow, status=tr.status, fail_time=tr.fail_time,
             per_step_s=tr.per_step_s, newton_iters=tr.newton_iters, steps=tr.steps)
    return tr


def measure(c: Candidate, t_end: float, ref: Candidate, cache: Cache, device: str = "cpu", batch: int = 1,
            sample_dt: float = 1e-2, refresh: bool = False, echo=None, save: bool = True) -> dict:
    """Cached entry of candidate c: errors (per quantity), cost (wall s per simulated s per instance), status."""
    rkey = reference_key(ref, t_end)
    key = run_key(c, t_end, rkey, device, batch, sample_dt)
    if not refresh and key in cache.data["runs"]:
        return cache.data["runs"][key]
    reft = reference_trajectory(ref, t_end, cache, device=device, echo=echo)
    tr = simulate(c, t_end, device=device, batch=batch, sample_dt=sample_dt)
    err = errors_against(tr, reft)
    entry = dict(candidate=asdict(c), label=c.label, errors=err, status=tr.status,
                 fail_time=None if math.isnan(tr.fail_time) else tr.fail_time,
                 per_step_s=tr.per_step_s, cost_s=tr.per_step_s / c.dt, newton_iters=tr.newton_iters,
                 steps=tr.steps, t_end=t_end, reference=rkey, device=device, device_name=device_name(device),
                 batch=batch, sample_dt=sample_dt, commit=git_commit(), date=time.strftime("%Y-%m-%d %H:%M"))
    cache.data["runs"][key] = entry
    if save:
        cache.save()
    if echo:
        e = err["tip"]
        echo(f"  {c.describe()}: tip error {e * 1e3:.3g} mm, {entry['cost_s']:.3g} s per simulated s"
             + ("" if tr.status == 0 else f" (failed at t = {tr.fail_time:g} s)"))
    return entry


def check_reference(ref: Candidate, t_end: float, cache: Cache, device: str = "cpu", echo=None) -> dict:
    """Own convergence of the reference: the same model at 2 h, and half the elements at h (errors of the reference
    run against each, i.e. the difference between the two finest references in time and in space). Cached."""
    key = reference_key(ref, t_end)
    if key in cache.data["reference_checks"]:
        return cache.data["reference_checks"][key]
    out = {}
    for name, c in (("time", Candidate(ref.model, ref.elements, 2 * ref.dt, ref.rho_inf, ref.inertia)),
                    ("space", Candidate(ref.model, max(1, ref.elements // 2), ref.dt, ref.rho_inf, ref.inertia))):
        if name == "space" and ref.model == "RR":
            continue
        e = measure(c, t_end, ref, cache, device=device, sample_dt=ref.dt, echo=echo)
        out[name] = dict(candidate=c.describe(), errors=e["errors"])
    cache.data["reference_checks"][key] = out
    cache.save()
    return out


# ---------------------------------------------------------------------------------------------
# Advice
# ---------------------------------------------------------------------------------------------


@dataclass
class Advice:
    quantity: str
    tolerance: float
    t_end: float
    pick: dict | None  # cached entry of the cheapest candidate meeting the tolerance (None if none does)
    next_cheaper: dict | None  # the most expensive candidate still cheaper than the pick (it misses the tolerance)
    explanation: str
    rows: list = field(default_factory=list)  # every candidate's entry, cheapest first
    reference: str = ""

    @property
    def candidate(self) -> Candidate | None:
        return Candidate(**self.pick["candidate"]) if self.pick else None


def _fmt(q, x):
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x * 1e3:.3g} mm" if QUANTITIES[q] == "m" else f"{x:.3g} rad"


def _entry_text(q, e):
    c = Candidate(**e["candidate"])
    if e["status"] != 0:
        return f"{c.describe()}: failed at t = {e['fail_time']:g} s, {e['cost_s']:.3g} s per simulated second"
    return f"{c.describe()}: {q} error {_fmt(q, e['errors'][q])} at {e['cost_s']:.3g} s per simulated second"


def advise(quantity: str = "tip", tolerance: float = 5e-3, t_end: float = 1.0, candidates=None, reference=None,
           cache: str | Cache | None = None, device: str = "cpu", batch: int = 1, sample_dt: float = 1e-2,
           refresh: bool = False, echo=None) -> Advice:
    """Cheapest candidate (measured cost per simulated second) whose `quantity` error against the reference over
    [0, t_end] is <= tolerance. Candidates that are missing from the cache are run (and cached)."""
    if quantity not in QUANTITIES:
        raise InputError(f"quantity must be one of {sorted(QUANTITIES)}, got {quantity!r}")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"tolerance must be a positive number, got {tolerance!r}")
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0):
        raise InputError(f"t_end must be a positive number, got {t_end!r}")
    ref = reference or DEFAULT_REFERENCE
    if not isinstance(ref, Candidate):
        raise InputError(f"reference must be a Candidate, got {ref!r}")
    cands = default_candidates() if candidates is None else list(candidates)
    if not cands:
        raise InputError("candidates must not be empty")
    for c in cands:
        if not isinstance(c, Candidate):
            raise InputError(f"candidates must be Candidate objects, got {c!r}")
        if c.dt < ref.dt:
            raise InputError(f"candidate step {c.dt:g} s is finer than the reference step {ref.dt:g} s")
    store = cache if isinstance(cache, Cache) else Cache(cache)
    rows = [measure(c, t_end, ref, store, device=device, batch=batch, sample_dt=sample_dt, refresh=refresh, echo=echo,
                    save=False) for c in cands]
    store.save()
    rows.sort(key=lambda e: (e["cost_s"], e["label"]))
    ok = [e for e in rows if e["status"] == 0 and e["errors"][quantity] <= tolerance]
    pick = min(ok, key=lambda e: e["cost_s"]) if ok else None
    rkey = reference_key(ref, t_end)
    chk = store.data["reference_checks"].get(rkey)
    ref_txt = f"Reference: {ref.describe()} over [0, {t_end:g}] s"
    if chk:
        parts = [f"{k} {_fmt(quantity, v['errors'][quantity])} ({v['candidate'].split(' (')[0]})" for k, v in chk.items()]
        ref_txt += "; its own convergence (difference to the next coarser reference): " + ", ".join(parts)
    dev = rows[0]["device_name"] if rows else device
    cost_txt = f"Cost = measured steady-state wall time per simulated second per instance on {dev}, batch {batch}."
    if pick is None:
        best = min((e for e in rows if e["status"] == 0), key=lambda e: e["errors"][quantity], default=None)
        text = (f"No candidate meets {quantity} <= {_fmt(quantity, tolerance)} over [0, {t_end:g}] s."
                + (f" Most accurate: {_entry_text(quantity, best)}." if best else " Every candidate failed.")
                + f" {ref_txt}. {cost_txt}")
        return Advice(quantity, tolerance, t_end, None, None, text, rows, rkey)
    cheaper = [e for e in rows if e["cost_s"] < pick["cost_s"]]
    nxt = max(cheaper, key=lambda e: e["cost_s"]) if cheaper else None
    text = (f"Pick {_entry_text(quantity, pick)} (tolerance {_fmt(quantity, tolerance)} over [0, {t_end:g}] s, "
            f"{pick['newton_iters']:.2f} Newton iterations per step).")
    if nxt is not None:
        why = ("failed" if nxt["status"] != 0 else f"misses the tolerance")
        text += f" Next cheaper option: {_entry_text(quantity, nxt)} - {why}."
        n_cheaper = len(cheaper)
        if n_cheaper > 1:
            text += f" All {n_cheaper} cheaper candidates miss the tolerance or fail."
    else:
        text += " It is the cheapest candidate."
    # the pick's own cheaper neighbours: the next larger step, and fewer elements at the same step
    pc = pick["candidate"]
    coarser = [e for e in rows if e["candidate"]["model"] == pc["model"] and e["candidate"]["elements"] == pc["elements"]
               and e["candidate"]["inertia"] == pc["inertia"] and e["candidate"]["rho_inf"] == pc["rho_inf"]
               and e["candidate"]["dt"] > pc["dt"]]
    fewer = [e for e in rows if e["candidate"]["model"] == pc["model"] and e["candidate"]["elements"] < pc["elements"]
             and e["candidate"]["inertia"] == pc["inertia"] and e["candidate"]["rho_inf"] == pc["rho_inf"]
             and e["candidate"]["dt"] == pc["dt"]]
    neigh = []
    if coarser:
        neigh.append(_entry_text(quantity, min(coarser, key=lambda e: e["candidate"]["dt"])))
    if fewer:
        neigh.append(_entry_text(quantity, max(fewer, key=lambda e: e["candidate"]["elements"])))
    if neigh:
        text += " Same model, one notch cheaper: " + "; ".join(neigh) + "."
    text += f" {ref_txt}. {cost_txt}"
    if chk:
        own = max(v["errors"][quantity] for v in chk.values())
        if tolerance < 3 * own:
            text += (f" Warning: the tolerance is within 3x of the reference's own error estimate "
                     f"({_fmt(quantity, own)}); tighten the reference.")
    return Advice(quantity, tolerance, t_end, pick, nxt, text, rows, rkey)


def format_table(advice: Advice) -> str:
    q = advice.quantity
    lines = [f"| model | h [s] | rho_inf | inertia | {q} error | cost [s per simulated s] | meets |",
             "|---|---|---|---|---|---|---|"]
    for e in advice.rows:
        c = e["candidate"]
        meets = "pick" if e is advice.pick else ("yes" if e["status"] == 0 and e["errors"][q] <= advice.tolerance else "no")
        err = _fmt(q, e["errors"][q]) if e["status"] == 0 else f"failed at {e['fail_time']:g} s"
        lines.append(f"| {e['label']} | {c['dt']:g} | {c['rho_inf']:g} | {c['inertia']} | {err} | {e['cost_s']:.3g} | {meets} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# Command line: flexwarp advise ...
# ---------------------------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise InputError(f"advise: {message}")


def build_parser():
    p = _Parser(prog="flexwarp advise", description="Cheapest two-link model (links rigid/flexible, elements, step, "
                "rho_inf) whose error against a converged reference meets a tolerance, from measured, cached runs.")
    p.add_argument("--tolerance", required=True, help="allowed error (m for tip/tip_z, rad for elbow)")
    p.add_argument("--t-end", default="1", help="horizon [s] (default 1; the passive elbow is chaotic over long ones)")
    p.add_argument("--quantity", default="tip", help=f"one of {', '.join(QUANTITIES)} (default tip)")
    p.add_argument("--models", help="comma-separated labels, e.g. RR,RF,FR,FF,FF2,FF5 (default: RR ... FF10)")
    p.add_argument("--steps", help="comma-separated step sizes [s] (default 1e-1 ... 1e-3)")
    p.add_argument("--rho-inf", help="comma-separated rho_inf values (default 0.5,0.9)")
    p.add_argument("--inertia", help="comma-separated: lumped, consistent (default lumped)")
    p.add_argument("--reference", help="LABEL:DT[:INERTIA[:RHO]] (default FF40:1e-4:consistent:0.5)")
    p.add_argument("--check-reference", action="store_true", help="also measure the reference's own convergence")
    p.add_argument("--cache", help=f"JSON cache (default {default_cache_path()}, or $FLEXWARP_CACHE/advise.json)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--refresh", action="store_true", help="re-run candidates even if cached")
    p.add_argument("--table", action="store_true", help="print every candidate")
    p.add_argument("--quiet", action="store_true")
    return p


def _list(name, text, conv):
    items = [s for s in str(text).split(",") if s.strip()]
    if not items:
        raise InputError(f"{name} must be a non-empty comma-separated list, got {text!r}")
    return [conv(s.strip()) for s in items]


def main(argv=None) -> int:
    a = build_parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    tol = _float("--tolerance", a.tolerance)
    t_end = _float("--t-end", a.t_end)
    kw = {}
    if a.models:
        kw["models"] = _list("--models", a.models, lambda s: model_label(*parse_label(s)))
    if a.steps:
        kw["steps"] = _list("--steps", a.steps, lambda s: _float("--steps", s))
    if a.rho_inf:
        kw["rhos"] = _list("--rho-inf", a.rho_inf, lambda s: _float("--rho-inf", s))
    if a.inertia:
        kw["inertias"] = _list("--inertia", a.inertia, str)
    cands = default_candidates(**kw)
    ref = parse_reference(a.reference) if a.reference else DEFAULT_REFERENCE
    echo = None if a.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    cache = Cache(a.cache)
    if a.check_reference:
        check_reference(ref, t_end, cache, device=a.device, echo=echo)
    adv = advise(a.quantity, tol, t_end, cands, ref, cache, device=a.device, refresh=a.refresh, echo=echo)
    if a.table:
        print(format_table(adv))
    print(adv.explanation)
    return 0 if adv.pick is not None else 1


if __name__ == "__main__":
    sys.exit(main())
