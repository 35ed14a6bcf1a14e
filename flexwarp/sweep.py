"""Monte-Carlo design sweeps of the two-link arm (issue 6): ``flexwarp sweep CONFIG.toml --out DIR``.

A sweep draws N parameter samples of :class:`flexwarp.scenes.TwoLinkSpec` fields, cuts them into chunks, runs
each chunk as one heterogeneous batch (:func:`flexwarp.builder.finalize_batch`) to ``t_end``, and writes one CSV
row per sample with its parameters, metrics and final solver status.

Configuration (TOML; every key is checked, unknown keys are an error)::

    samples = 64            # number of samples (for sampler = "grid": the grid size, may be left out)
    seed = 1                # same seed -> same samples -> same table
    sampler = "lhs"         # "random" | "lhs" | "sobol" (scipy.stats.qmc, scrambled) | "grid" (Cartesian product)
    dt = 0.01               # time step [s]
    t_end = 2.0             # simulated time [s]
    rho_inf = 0.5           # generalized-alpha spectral radius
    chunk = 32              # samples per batch (--chunk overrides)
    retries = 2             # re-runs of a chunk that raised before it is reported failed (--retries overrides)
    static_init = false     # start from static equilibrium under gravity (elbow held; rest-to-rest drives)
                            # instead of undeformed with gravity suddenly applied
    settle_fraction = 0.1   # settling threshold, fraction of the peak deflection
    settle_about = "zero"   # "zero": |deflection|; "final": |deflection - mean deflection of the last 10 %|
    max_iter = 25           # Newton iterations per step

    [base]                  # fixed TwoLinkSpec fields: model, elements, length (both links), length1, length2,
    model = "FF"            # d_outer, d_inner or wall (d_inner = d_outer - 2 wall), material ("aluminium_6061",
    elements = 2            # "steel") and/or E, nu, rho, G, drive, payload, joint_damping, drive_amplitude,
    wall = 0.0015           # drive_duration, inertia, gravity

    [params]                # sampled fields (any numeric field above except model/elements/inertia/drive/gravity)
    d_outer = { dist = "uniform", low = 0.02, high = 0.04 }        # grid: add num = K
    E = { dist = "normal", mean = 68.9e9, std = 2e9, low = 60e9 }  # optional truncation low/high
    payload = { dist = "lognormal", median = 0.5, sigma = 0.3 }    # or mu = ln(median); optional low/high
    joint_damping = { dist = "choice", values = [0.0, 0.05], weights = [3, 1] }

Invalid samples (d_inner >= d_outer, negative payload, ...) are rejected *before* any simulation with an
InputError naming the sample ids: a sweep is never silently altered by resampling. Sample ``wall`` instead of
``d_inner`` (or tighten the bounds) to keep every tube valid.

Metrics per sample (time series at t_k = k dt, k = 0..round(t_end/dt), up to the failing step if one failed):
  deflection d(t) = tip - rigid tip, where the rigid tip is where rigid links of the same lengths put it for the
    same joint angles: R_z(th1) [L1, 0, 0] + R_z(th1 + th2) [L2, 0, 0], th1 the joint-1 drive angle (NumPy mirror of
    the drive law), th2 = State.q[:, 0] the passive elbow angle (relative to the end frame of link 1).
  peak_deflection [m] = max |d|; rms_deviation [m] = sqrt(mean |d|^2) (RMS tip deviation from the rigid path);
  settling_time [s]: time after which |d| (or, with settle_about = "final", |d - mean of d over the last 10 % of
    the run|) stays below settle_fraction * its peak, linearly
    interpolated; NaN when still above at t_end (not settled). The gravity sag is part of d: under gravity with
    settle_about = "zero" a sample whose static sag exceeds settle_fraction of its peak never settles (NaN).
  peak_torque [N m] = max |tau_1|, the joint-1 drive torque on link 1 about +z, tau_1 = -lam[:, 6 j1 + 5]
    (sign checked: a body of inertia J_O about the axis driven with qddot gives lam_5 = -J_O qddot; an arm along
    +x held against gravity -y gives lam_5 = -m g r).
  peak_tip_sag [m] = max |z_tip| (the joints are vertical at the origin: the rigid tip stays at z = 0).
  link_mass [kg] = rho A (L1 + L2) of the two tubes (payload excluded) - a parameter-derived column.
  status, status_name, fail_time: final State.status (0 ok, see flexwarp.solver.STATUS_NAMES) and the time of the
    failing step (NaN if none); the metrics of a failed instance cover only the steps before its failure. -1 = the
    whole chunk failed (its error is in status_name and failures.json; metrics NaN; --resume runs it again).

Output directory: manifest.json (config fingerprint, chunk size), samples.csv (parameter table),
chunks/chunk_NNNNN.csv (one file per finished chunk, written to a temporary file, fsynced, renamed),
results.csv (merged, one row per sample, sorted by sample id), failures.json (failed/retried chunks),
report/ (histograms.png, scatter.png, influence.png, influence.csv). ``--resume`` keeps every valid chunk file
and computes only the others.

Backends: "local" runs chunks on a list of Warp devices, one worker thread per device (default: every CUDA
device, else ["cpu"]; ``--device cuda:0,cuda:1`` or ``cpu,cpu`` picks them. CPU graph capture being global to
the process, each chunk's set-up and first step run under an exclusive lock, see _SetupLock. Several CPU workers
give no speed-up with the current solver: its many short launches hold the GIL (two threads: CPU time = wall
time); for CPU parallelism use the ray backend, whose tasks are processes); "ray" runs each chunk as a Ray task
(ray is imported lazily; ``--ray-address`` joins a cluster, else a local instance is started; ``--ray-gpus 1``
gives each task a GPU, used as cuda:0 inside the task). Results do not depend on the backend, the devices
or the chunk size (each instance of a heterogeneous batch converges on its own). In both,
a chunk that raises is retried up to ``retries`` times (in the local backend possibly on another device) and, if
it still fails, is reported (stderr, failures.json, status -1 rows, exit code 2) - never dropped.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import io
import json
import math
import os
import queue
import sys
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexwarp.errors import InputError

METRICS = ("peak_deflection", "rms_deviation", "settling_time", "peak_torque", "peak_tip_sag")
SAMPLERS = ("random", "lhs", "sobol", "grid")
DISTRIBUTIONS = ("uniform", "normal", "lognormal", "choice")
# sampleable TwoLinkSpec fields (and pseudo-fields: length = both links, wall = tube wall thickness, E/nu/rho/G)
PARAM_FIELDS = ("length", "length1", "length2", "d_outer", "d_inner", "wall", "E", "nu", "rho", "G", "payload",
                "joint_damping", "drive_amplitude", "drive_duration")
BASE_FIELDS = PARAM_FIELDS + ("model", "elements", "material", "drive", "inertia", "gravity")
TOP_KEYS = ("samples", "seed", "sampler", "dt", "t_end", "rho_inf", "chunk", "retries", "static_init",
            "settle_fraction", "settle_about", "max_iter", "base", "params")
DEFAULT_CHUNK = 32
DEFAULT_RETRIES = 2
STATUS_CHUNK_FAILED = -1


# ---------------------------------------------------------------------------------------------
# distributions and samplers
# ---------------------------------------------------------------------------------------------


def _num(where, value, positive=False, integer=False):
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if integer:
        ok = ok and float(value).is_integer()
    if not ok or (positive and value <= 0):
        kind = "a positive " if positive else "a finite "
        raise InputError(f"{where} must be {kind}{'integer' if integer else 'number'}, got {value!r}")
    return int(value) if integer else float(value)


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution; ``ppf`` maps uniform [0, 1) numbers to values (inverse CDF)."""

    kind: str
    args: tuple  # sorted (key, value) pairs, values hashable (lists -> tuples)

    @property
    def a(self) -> dict:
        return dict(self.args)

    @staticmethod
    def parse(name: str, spec) -> "Distribution":
        where = f"params.{name}"
        if not isinstance(spec, dict) or "dist" not in spec:
            raise InputError(f"{where} must be a table with a 'dist' key ({', '.join(DISTRIBUTIONS)}), got {spec!r}")
        kind = spec["dist"]
        allowed = {"uniform": {"low", "high", "num"}, "normal": {"mean", "std", "low", "high"},
                   "lognormal": {"mu", "median", "sigma", "low", "high"}, "choice": {"values", "weights"}}
        if kind not in allowed:
            raise InputError(f"{where}.dist must be one of {DISTRIBUTIONS}, got {kind!r}")
        extra = set(spec) - allowed[kind] - {"dist"}
        if extra:
            raise InputError(f"{where}: unknown key(s) {sorted(extra)} for dist {kind!r} (allowed {sorted(allowed[kind])})")
        a = {}
        if kind == "uniform":
            for k in ("low", "high"):
                if k not in spec:
                    raise InputError(f"{where}: uniform needs '{k}'")
                a[k] = _num(f"{where}.{k}", spec[k])
            if not a["high"] > a["low"]:
                raise InputError(f"{where}: uniform needs high > low, got low = {a['low']}, high = {a['high']}")
            if "num" in spec:
                a["num"] = _num(f"{where}.num", spec["num"], positive=True, integer=True)
        elif kind in ("normal", "lognormal"):
            if kind == "normal":
                for k in ("mean", "std"):
                    if k not in spec:
                        raise InputError(f"{where}: normal needs '{k}'")
                a["loc"] = _num(f"{where}.mean", spec["mean"])
                a["scale"] = _num(f"{where}.std", spec["std"], positive=True)
            else:
                if ("mu" in spec) == ("median" in spec) or "sigma" not in spec:
                    raise InputError(f"{where}: lognormal needs 'sigma' and one of 'mu' (mean of ln x) or 'median'")
                a["loc"] = (_num(f"{where}.mu", spec["mu"]) if "mu" in spec
                            else math.log(_num(f"{where}.median", spec["median"], positive=True)))
                a["scale"] = _num(f"{where}.sigma", spec["sigma"], positive=True)
            for k in ("low", "high"):
                if k in spec:
                    v = _num(f"{where}.{k}", spec[k], positive=kind == "lognormal")
                    a[k] = math.log(v) if kind == "lognormal" else v
            if "low" in a and "high" in a and not a["high"] > a["low"]:
                raise InputError(f"{where}: truncation needs high > low")
        else:
            vals = spec.get("values")
            if not isinstance(vals, list) or not vals:
                raise InputError(f"{where}: choice needs a non-empty list 'values', got {vals!r}")
            a["values"] = tuple(_num(f"{where}.values[{i}]", v) for i, v in enumerate(vals))
            if "weights" in spec:
                w = spec["weights"]
                if not isinstance(w, list) or len(w) != len(vals):
                    raise InputError(f"{where}: weights must be a list of {len(vals)} numbers, got {w!r}")
                w = tuple(_num(f"{where}.weights[{i}]", x) for i, x in enumerate(w))
                if min(w) < 0 or sum(w) <= 0:
                    raise InputError(f"{where}: weights must be >= 0 with a positive sum, got {list(w)}")
                a["weights"] = w
        return Distribution(kind, tuple(sorted(a.items())))

    def ppf(self, u: np.ndarray) -> np.ndarray:
        a = self.a
        u = np.asarray(u, dtype=np.float64)
        if self.kind == "uniform":
            return a["low"] + u * (a["high"] - a["low"])
        if self.kind == "choice":
            vals = np.array(a["values"])
            w = np.array(a.get("weights", np.ones(len(vals))), dtype=np.float64)
            cum = np.cumsum(w) / w.sum()
            return vals[np.minimum(np.searchsorted(cum, u, side="right"), len(vals) - 1)]
        from scipy.stats import norm

        lo = norm.cdf((a["low"] - a["loc"]) / a["scale"]) if "low" in a else 0.0
        hi = norm.cdf((a["high"] - a["loc"]) / a["scale"]) if "high" in a else 1.0
        uu = np.clip(lo + u * (hi - lo), 1e-300, 1 - 1e-16)
        x = a["loc"] + a["scale"] * norm.ppf(uu)
        if "low" in a or "high" in a:
            x = np.clip(x, a.get("low", -np.inf), a.get("high", np.inf))
        return np.exp(x) if self.kind == "lognormal" else x

    def grid_values(self, where) -> np.ndarray:
        a = self.a
        if self.kind == "choice":
            return np.array(a["values"])
        if self.kind == "uniform" and "num" in a:
            return np.linspace(a["low"], a["high"], a["num"])
        raise InputError(f"{where}: sampler 'grid' needs dist 'choice' or 'uniform' with 'num', got {self.kind!r}")


def unit_samples(sampler: str, n: int, d: int, seed: int) -> np.ndarray:
    """(n, d) numbers in [0, 1): "random" (numpy PCG64), "lhs" / "sobol" (scipy.stats.qmc, scrambled). Sobol
    sequences are balanced only for n a power of two (scipy warns otherwise)."""
    if sampler not in ("random", "lhs", "sobol"):
        raise InputError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
    if d == 0:
        return np.zeros((n, 0))
    if sampler == "random":
        return np.random.default_rng(seed).random((n, d))
    from scipy.stats import qmc

    cls = qmc.LatinHypercube if sampler == "lhs" else qmc.Sobol
    try:
        eng = cls(d, scramble=True, rng=np.random.default_rng(seed))
    except TypeError:  # scipy < 1.15
        eng = cls(d, scramble=True, seed=np.random.default_rng(seed))
    return eng.random(n)


# ---------------------------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------------------------


@dataclass
class SweepConfig:
    """Parsed sweep configuration (see the module docstring)."""

    base: dict
    params: dict  # name -> Distribution, in configuration order
    samples: int
    seed: int = 0
    sampler: str = "lhs"
    dt: float = 1e-2
    t_end: float = 1.0
    rho_inf: float = 0.5
    chunk: int | None = None
    retries: int | None = None
    static_init: bool = False
    settle_fraction: float = 0.1
    settle_about: str = "zero"
    max_iter: int = 25

    @staticmethod
    def load(path) -> "SweepConfig":
        p = Path(path)
        try:
            with open(p, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise InputError(f"config file {str(p)!r} does not exist") from None
        except tomllib.TOMLDecodeError as e:
            raise InputError(f"config file {str(p)!r} is not valid TOML: {e}") from None
        return SweepConfig.from_dict(data)

    @staticmethod
    def from_dict(data: dict) -> "SweepConfig":
        if not isinstance(data, dict):
            raise InputError(f"sweep config must be a table, got {type(data).__name__}")
        extra = set(data) - set(TOP_KEYS)
        if extra:
            raise InputError(f"sweep config: unknown key(s) {sorted(extra)} (allowed {list(TOP_KEYS)})")
        base = dict(data.get("base", {}))
        if not isinstance(data.get("base", {}), dict):
            raise InputError("sweep config: [base] must be a table")
        bad = set(base) - set(BASE_FIELDS)
        if bad:
            raise InputError(f"base: unknown field(s) {sorted(bad)} (allowed {list(BASE_FIELDS)})")
        praw = data.get("params", {})
        if not isinstance(praw, dict):
            raise InputError("sweep config: [params] must be a table")
        params = {}
        for name, spec in praw.items():
            if name not in PARAM_FIELDS:
                raise InputError(f"params.{name}: not a sampleable field (allowed {list(PARAM_FIELDS)})")
            params[name] = Distribution.parse(name, spec)
        keys = set(params) | set(base)
        if {"d_inner", "wall"} <= keys:
            raise InputError("d_inner and wall are exclusive (in [base] and [params] together): give one of them")
        if "length" in keys and {"length1", "length2"} & keys:
            raise InputError("'length' (both links) is exclusive with length1/length2 (in [base] and [params] together)")
        sampler = data.get("sampler", "lhs")
        if sampler not in SAMPLERS:
            raise InputError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
        if sampler == "grid":
            size = int(np.prod([len(d.grid_values(f"params.{k}")) for k, d in params.items()])) if params else 1
            n = data.get("samples", size)
            if n != size:
                raise InputError(f"samples = {n!r} does not match the grid size {size} (leave samples out for a grid)")
        else:
            if "samples" not in data:
                raise InputError("sweep config: 'samples' is required")
            n = data["samples"]
        cfg = SweepConfig(
            base=base, params=params,
            samples=_num("samples", n, positive=True, integer=True),
            seed=_num("seed", data.get("seed", 0), integer=True),
            sampler=sampler,
            dt=_num("dt", data.get("dt", 1e-2), positive=True),
            t_end=_num("t_end", data.get("t_end", 1.0), positive=True),
            rho_inf=_num("rho_inf", data.get("rho_inf", 0.5)),
            chunk=None if "chunk" not in data else _num("chunk", data["chunk"], positive=True, integer=True),
            retries=None if "retries" not in data else _num("retries", data["retries"], integer=True),
            static_init=data.get("static_init", False),
            settle_fraction=_num("settle_fraction", data.get("settle_fraction", 0.1), positive=True),
            settle_about=data.get("settle_about", "zero"),
            max_iter=_num("max_iter", data.get("max_iter", 25), positive=True, integer=True),
        )
        if not isinstance(cfg.static_init, bool):
            raise InputError(f"static_init must be true or false, got {cfg.static_init!r}")
        if cfg.settle_about not in ("zero", "final"):
            raise InputError(f"settle_about must be 'zero' or 'final', got {cfg.settle_about!r}")
        if not 0.0 <= cfg.rho_inf <= 1.0:
            raise InputError(f"rho_inf must lie in [0, 1], got {cfg.rho_inf}")
        if cfg.retries is not None and cfg.retries < 0:
            raise InputError(f"retries must be >= 0, got {cfg.retries}")
        if cfg.n_steps < 1:
            raise InputError(f"t_end = {cfg.t_end} is shorter than one step dt = {cfg.dt}")
        cfg._base_spec_kwargs()  # validates the base fields
        return cfg

    # ---- derived ----
    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))

    @property
    def param_names(self) -> list:
        return list(self.params)

    @property
    def uses_wall(self) -> bool:
        return "wall" in self.params or "wall" in self.base

    @property
    def derived_names(self) -> list:
        return (["d_inner"] if self.uses_wall else []) + ["link_mass"]

    @property
    def columns(self) -> list:
        return (["sample", "chunk"] + self.param_names + self.derived_names + list(METRICS)
                + ["status", "status_name", "fail_time"])

    def canonical(self) -> dict:
        """Everything that determines the results (not chunk size, retries, backend or devices)."""
        return dict(base={k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in sorted(self.base.items())},
                    params={k: [d.kind, [[a, list(b) if isinstance(b, tuple) else b] for a, b in d.args]]
                            for k, d in self.params.items()},
                    samples=self.samples, seed=self.seed, sampler=self.sampler, dt=self.dt, t_end=self.t_end,
                    rho_inf=self.rho_inf, static_init=self.static_init, settle_fraction=self.settle_fraction,
                    settle_about=self.settle_about, max_iter=self.max_iter)

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.canonical(), sort_keys=True).encode()).hexdigest()

    def _base_spec_kwargs(self) -> dict:
        from flexwarp.sections import MATERIALS

        b = dict(self.base)
        out = {}
        for k in ("model", "drive", "inertia"):
            if k in b:
                if not isinstance(b[k], str):
                    raise InputError(f"base.{k} must be a string, got {b[k]!r}")
                out[k] = b[k]
        if "elements" in b:
            out["elements"] = _num("base.elements", b["elements"], positive=True, integer=True)
        if "gravity" in b:
            g = b["gravity"]
            if not (isinstance(g, list) and len(g) == 3):
                raise InputError(f"base.gravity must be 3 numbers, got {g!r}")
            out["gravity"] = tuple(_num(f"base.gravity[{i}]", x) for i, x in enumerate(g))
        mat = b.get("material", "aluminium_6061")
        if isinstance(mat, str):
            if mat not in MATERIALS:
                raise InputError(f"base.material must be one of {sorted(MATERIALS)} or a table {{E, nu, rho}}, got {mat!r}")
            m = MATERIALS[mat]
            mat = dict(E=m.E, nu=m.nu, rho=m.rho, G=m.G)
        elif isinstance(mat, dict):
            if set(mat) - {"E", "nu", "rho", "G"} or not {"E", "nu", "rho"} <= set(mat):
                raise InputError(f"base.material table needs E, nu, rho (and optionally G), got {sorted(mat)}")
        else:
            raise InputError(f"base.material must be a name or a table, got {mat!r}")
        out["_mat"] = {k: v for k, v in mat.items() if v is not None}
        for k in PARAM_FIELDS:
            if k in b:
                out[k] = _num(f"base.{k}", b[k])
        return out

    # ---- samples ----
    def sample_values(self) -> np.ndarray:
        """(samples, n_params) parameter values; deterministic in (sampler, seed, distributions)."""
        names = self.param_names
        if self.sampler == "grid":
            axes = [self.params[k].grid_values(f"params.{k}") for k in names]
            if not axes:
                return np.zeros((1, 0))
            mesh = np.meshgrid(*axes, indexing="ij")
            return np.stack([m.reshape(-1) for m in mesh], axis=1)
        u = unit_samples(self.sampler, self.samples, len(names), self.seed)
        return np.stack([self.params[k].ppf(u[:, i]) for i, k in enumerate(names)], axis=1) if names else u

    def spec_fields(self, values) -> dict:
        """Resolved numeric fields of one sample (before the TwoLinkSpec is built)."""
        f = self._base_spec_kwargs()
        f.update({k: float(v) for k, v in zip(self.param_names, values)})
        mat = dict(f.pop("_mat"))
        for k in ("E", "nu", "rho", "G"):
            if k in f:
                mat[k] = f.pop(k)
        if "length" in f:
            f["length1"] = f["length2"] = f.pop("length")
        if "wall" in f:
            f["d_inner"] = f.get("d_outer", 0.030) - 2 * f.pop("wall")
        f["_mat"] = mat
        return f

    def spec(self, values):
        from flexwarp.scenes import TwoLinkSpec
        from flexwarp.sections import Material

        f = self.spec_fields(values)
        mat = f.pop("_mat")
        return TwoLinkSpec(material=Material(**mat), **f)

    def check_samples(self, values: np.ndarray):
        """Rejects invalid samples before anything runs (InputError naming the sample ids)."""
        from flexwarp.scenes import TwoLinkSpec

        defaults = TwoLinkSpec()
        rules = [
            ("d_inner >= d_outer", lambda f: f.get("d_inner", defaults.d_inner) >= f.get("d_outer", defaults.d_outer)),
            ("d_inner < 0", lambda f: f.get("d_inner", defaults.d_inner) < 0),
            ("d_outer <= 0", lambda f: f.get("d_outer", defaults.d_outer) <= 0),
            ("length1 <= 0", lambda f: f.get("length1", defaults.length1) <= 0),
            ("length2 <= 0", lambda f: f.get("length2", defaults.length2) <= 0),
            ("payload < 0", lambda f: f.get("payload", 0.0) < 0),
            ("joint_damping < 0", lambda f: f.get("joint_damping", 0.0) < 0),
            ("drive_duration <= 0", lambda f: f.get("drive_duration", defaults.drive_duration) <= 0),
            ("E <= 0", lambda f: f["_mat"]["E"] <= 0),
            ("rho <= 0", lambda f: f["_mat"]["rho"] <= 0),
            ("nu outside (-1, 0.5)", lambda f: not -1 < f["_mat"]["nu"] < 0.5),
            ("G <= 0", lambda f: f["_mat"].get("G", 1.0) <= 0),
        ]
        fields_ = [self.spec_fields(v) for v in values]
        msgs = []
        for text, bad in rules:
            ids = [i for i, f in enumerate(fields_) if bad(f)]
            if ids:
                i = ids[0]
                shown = {k: v for k, v in fields_[i].items() if k in ("d_inner", "d_outer", "length1", "length2",
                                                                       "payload", "joint_damping", "drive_duration")}
                shown.update(fields_[i]["_mat"])
                msgs.append(f"{len(ids)} sample(s) with {text}: ids {ids[:10]}{' ...' if len(ids) > 10 else ''} "
                            f"(sample {i}: {shown})")
        if msgs:
            hint = " (sample `wall` instead of d_inner to keep tubes valid)" if any("d_inner" in m for m in msgs) else ""
            raise InputError("invalid samples, fix the distributions" + hint + ":\n  " + "\n  ".join(msgs))

    def sample_row(self, sample: int, values) -> dict:
        """sample id, parameter values and parameter-derived columns of one sample."""
        r = dict(sample=int(sample))
        r.update({k: float(x) for k, x in zip(self.param_names, values)})
        if self.uses_wall:
            r["d_inner"] = float(self.spec_fields(values)["d_inner"])
        r["link_mass"] = self.link_mass(values)
        return r

    def link_mass(self, values) -> float:
        from flexwarp.sections import Section

        f = self.spec_fields(values)
        from flexwarp.scenes import TwoLinkSpec

        d = TwoLinkSpec()
        sec = Section.tube(f.get("d_outer", d.d_outer), f.get("d_inner", d.d_inner))
        return f["_mat"]["rho"] * sec.A * (f.get("length1", d.length1) + f.get("length2", d.length2))


# ---------------------------------------------------------------------------------------------
# one chunk: heterogeneous batch -> metrics
# ---------------------------------------------------------------------------------------------


def drive_angle(kind: int, params, t: np.ndarray) -> np.ndarray:
    """Prescribed joint angle q(t) (NumPy mirror of kernels.assembly.drive_eval); params = (q0, amp, T or rate, phase)."""
    from flexwarp.kernels.codes import DriveKind

    q0, amp, tt, ph = (float(x) for x in params)
    t = np.asarray(t, dtype=np.float64)
    if kind == DriveKind.REST_TO_REST:
        return np.where(t >= tt, q0 + amp, q0 + amp * (t / tt - np.sin(2 * math.pi * t / tt) / (2 * math.pi)))
    if kind == DriveKind.CONSTANT_VELOCITY:
        return q0 + tt * t
    if kind == DriveKind.SINE:
        return q0 + amp * np.sin(tt * t + ph)
    if kind == DriveKind.SPINUP:
        c, w = tt / (2 * math.pi), 2 * math.pi / tt
        return np.where(t <= tt, q0 + amp / tt * (0.5 * t * t + c * c * (np.cos(w * t) - 1)), q0 + amp * (t - 0.5 * tt))
    raise InputError(f"joint-1 drive kind {kind} has no closed-form angle")


def settling_time(t: np.ndarray, e: np.ndarray, threshold: float) -> float:
    """Time after which e stays below threshold (linear interpolation of the last crossing); NaN if e[-1] is
    still above it."""
    above = np.nonzero(e > threshold)[0]
    if above.size == 0:
        return float(t[0])
    k = int(above[-1])
    if k == len(e) - 1:
        return math.nan
    return float(t[k] + (e[k] - threshold) / (e[k] - e[k + 1]) * (t[k + 1] - t[k]))


def series_metrics(t, tip, rigid, torque, settle_fraction=0.1, settle_about="zero") -> dict:
    """Metrics of one instance from its time series: t (K,), tip and rigid tip (K, 3), joint-1 torque (K,)."""
    d = tip - rigid
    if settle_about == "final":
        ref = d[max(int(0.9 * len(d)), 0):].mean(axis=0)
        es = np.linalg.norm(d - ref, axis=1)
    else:
        es = np.linalg.norm(d, axis=1)
    e = np.linalg.norm(d, axis=1)
    return dict(peak_deflection=float(e.max()), rms_deviation=float(np.sqrt(np.mean(e * e))),
                settling_time=settling_time(t, es, settle_fraction * float(es.max())),
                peak_torque=float(np.abs(torque).max()), peak_tip_sag=float(np.abs(tip[:, 2]).max()))


def _static_initialize(specs, state, device):
    """Static equilibrium under gravity with the elbow held at its initial angle (with vertical joint axes the
    elbow needs no torque, so this is the true equilibrium; a passive elbow would make statics singular)."""
    from flexwarp.builder import finalize_batch
    from flexwarp.kernels.codes import DriveKind
    from flexwarp.scenes import two_link
    from flexwarp.solver import solve_static

    builders = []
    for s in specs:
        b, hd = two_link(s)
        j = b.joints[hd.joint2]
        j.drive = DriveKind.REST_TO_REST
        j.drive_params = np.array([[j.q0[0], 0.0, 1.0, 0.0], [0, 0, 0, 0], [0, 0, 0, 0]], dtype=np.float64)
        builders.append(b)
    ms, ss = finalize_batch(builders, device=device)
    solve_static(ms, ss, load_steps=2)
    state.pose.assign(ss.pose)
    state.lam.assign(ss.lam)


class _SetupLock:
    """Readers-writer lock (writers first) of the local worker threads. Warp's CPU graph capture is global to the
    process (a capture records every CPU launch of every thread), so each chunk's set-up, initialisation and first
    step (where GeneralizedAlpha captures its graphs) run exclusively; the later steps of all workers share it."""

    def __init__(self):
        self._c = threading.Condition()
        self._readers = 0
        self._writer = False
        self._waiting = 0

    @contextlib.contextmanager
    def shared(self):
        with self._c:
            while self._writer or self._waiting:
                self._c.wait()
            self._readers += 1
        try:
            yield
        finally:
            with self._c:
                self._readers -= 1
                if not self._readers:
                    self._c.notify_all()

    @contextlib.contextmanager
    def exclusive(self):
        with self._c:
            self._waiting += 1
            while self._writer or self._readers:
                self._c.wait()
            self._waiting -= 1
            self._writer = True
        try:
            yield
        finally:
            with self._c:
                self._writer = False
                self._c.notify_all()


def simulate_chunk(config: SweepConfig, sample_ids, values, device="cpu", chunk_index=0, lock=None) -> list:
    """Runs samples as one heterogeneous batch on `device`; returns one result row (dict) per sample. lock: a
    _SetupLock shared by concurrent workers (None when running alone)."""
    from flexwarp.builder import finalize_batch
    from flexwarp.scenes import tip_positions, two_link
    from flexwarp.kernels.codes import STATUS_TEXT as STATUS_NAMES
    from flexwarp.solver import GeneralizedAlpha, SolverOptions

    exclusive = lock.exclusive if lock is not None else contextlib.nullcontext
    shared = lock.shared if lock is not None else contextlib.nullcontext
    values = np.asarray(values, dtype=np.float64).reshape(len(sample_ids), len(config.param_names))
    specs = [config.spec(v) for v in values]
    built = [two_link(s) for s in specs]
    builders = [b for b, _ in built]
    hd = built[0][1]
    ns, nb = config.n_steps, len(specs)
    tip = np.empty((ns + 1, nb, 3))
    elbow = np.empty((ns + 1, nb))
    torque = np.empty((ns + 1, nb))
    row5 = 6 * hd.joint1 + 5

    def record(k):
        tip[k] = tip_positions(state, hd)
        elbow[k] = state.q.numpy()[:, 0]
        torque[k] = -state.lam.numpy()[:, row5]

    with exclusive():
        model, state = finalize_batch(builders, device=device)
        if config.static_init:
            _static_initialize(specs, state, device)
        sim = GeneralizedAlpha(model, SolverOptions(dt=config.dt, rho_inf=config.rho_inf, max_iter=config.max_iter))
        sim.initialize(state)
        record(0)
        sim.step(state)
        record(1)
    for k in range(2, ns + 1):
        with shared():
            sim.step(state)
            record(k)
    status = state.status.numpy()
    fail_time = state.fail_time.numpy()
    t = np.arange(ns + 1) * config.dt
    rows = []
    for i, (sid, s, b) in enumerate(zip(sample_ids, specs, builders)):
        j1 = b.joints[hd.joint1]
        th1 = drive_angle(j1.drive, j1.drive_params[0], t)
        th12 = th1 + elbow[:, i]
        rigid = np.stack([s.length1 * np.cos(th1) + s.length2 * np.cos(th12),
                          s.length1 * np.sin(th1) + s.length2 * np.sin(th12), np.zeros_like(t)], axis=1)
        keep = slice(None) if status[i] == 0 else t < fail_time[i] - 0.5 * config.dt
        kk = np.arange(ns + 1)[keep]
        m = series_metrics(t[kk], tip[kk, i], rigid[kk], torque[kk, i], config.settle_fraction, config.settle_about)
        row = dict(chunk=int(chunk_index), **config.sample_row(sid, values[i]))
        row.update(m)
        row["status"] = int(status[i])
        row["status_name"] = STATUS_NAMES.get(int(status[i]), f"status {int(status[i])}")
        row["fail_time"] = float(fail_time[i])
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # shortest round-trip repr: re-reading gives the same float
    return str(v)


def _atomic_write(path: Path, text: str):
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with open(tmp, "w", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    try:
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:  # directories cannot be fsynced on every platform
        pass


def _csv_text(columns, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_fmt(r[c]) for c in columns])
    return buf.getvalue()


def _parse_value(col, s):
    if col in ("sample", "chunk", "status"):
        return int(s)
    if col in ("status_name", "param"):
        return s
    try:
        return float(s)
    except ValueError:
        return s


def read_rows(path) -> list:
    """Rows (dicts) of a sweep CSV file."""
    with open(path, newline="") as f:
        return [{k: _parse_value(k, v) for k, v in r.items()} for r in csv.DictReader(f)]


def load_results(out_dir) -> dict:
    """results.csv of a sweep as columns: NumPy arrays (float, or int for sample/chunk/status), str list for
    status_name."""
    rows = read_rows(Path(out_dir) / "results.csv")
    if not rows:
        return {}
    cols = {}
    for k in rows[0]:
        vals = [r[k] for r in rows]
        cols[k] = vals if k == "status_name" else np.array(vals)
    return cols


# ---------------------------------------------------------------------------------------------
# orchestration
# ---------------------------------------------------------------------------------------------


@dataclass
class SweepResult:
    out_dir: Path
    rows: list  # one dict per sample, sorted by id
    failed: dict = field(default_factory=dict)  # chunk -> list of error strings (chunk never succeeded)
    retried: dict = field(default_factory=dict)  # chunk -> errors of attempts before it succeeded
    computed_chunks: list = field(default_factory=list)
    skipped_chunks: list = field(default_factory=list)
    elapsed: float = 0.0
    influence: dict = field(default_factory=dict)
    config: SweepConfig | None = None

    def summary(self) -> str:
        return summary_text(self.rows, self.config.param_names, self.influence, self.elapsed)

    @property
    def ok(self) -> bool:
        return not self.failed


class _Job:
    """Samples and chunking of one sweep (picklable: it is what Ray workers receive)."""

    def __init__(self, config: SweepConfig, chunk: int):
        self.config = config
        self.chunk = chunk
        self.values = config.sample_values()
        self.n = len(self.values)
        self.n_chunks = (self.n + chunk - 1) // chunk

    def ids(self, c):
        return list(range(c * self.chunk, min((c + 1) * self.chunk, self.n)))

    def run(self, c, device, fault_hook=None, attempt=0, lock=None):
        if fault_hook is not None:
            fault_hook(c, attempt)
        ids = self.ids(c)
        return simulate_chunk(self.config, ids, self.values[ids], device=device, chunk_index=c, lock=lock)


def default_devices() -> list:
    import warp as wp

    n = wp.get_cuda_device_count()
    return [f"cuda:{i}" for i in range(n)] if n else ["cpu"]


def _warmup(job, devices):
    """One step of one sample per device in the calling thread, so that every Warp module the run needs is
    imported, compiled and loaded before worker threads start."""
    import dataclasses

    cfg = dataclasses.replace(job.config, t_end=job.config.dt)
    for d in dict.fromkeys(devices):
        try:
            simulate_chunk(cfg, [0], job.values[:1], device=d)
        except Exception:  # noqa: BLE001 - a real failure shows up (retried, reported) in the chunk that hits it
            pass


def _run_local(job, todo, devices, retries, fault_hook, emit):
    """One worker thread per device pulls chunks from a shared queue; a chunk that raises is put back (any
    device may take it) until it has failed retries + 1 times, then reported failed."""
    import warp as wp

    if len(devices) > 1:
        _warmup(job, devices)
    tasks = queue.Queue()
    for c in todo:
        tasks.put((c, 0, []))
    results = queue.Queue()
    stop = threading.Event()
    lock = _SetupLock() if len(devices) > 1 else None

    def worker(dev):
        while not stop.is_set():
            try:
                c, attempt, errors = tasks.get_nowait()
            except queue.Empty:
                return
            try:
                with wp.ScopedDevice(dev):
                    rows = job.run(c, dev, fault_hook, attempt, lock)
            except Exception as e:  # noqa: BLE001 - every chunk failure is retried and reported
                errors = errors + [f"attempt {attempt + 1} on {dev}: {type(e).__name__}: {e}"]
                if attempt < retries:
                    tasks.put((c, attempt + 1, errors))
                else:
                    results.put(("failed", c, None, errors))
                continue
            results.put(("ok", c, rows, errors))

    threads = [threading.Thread(target=worker, args=(d,), name=f"flexwarp-sweep-{d}", daemon=True) for d in devices]
    for th in threads:
        th.start()
    pending = len(todo)
    try:
        while pending:
            try:
                item = results.get(timeout=0.1)
            except queue.Empty:
                if not any(th.is_alive() for th in threads) and results.empty():
                    raise RuntimeError("sweep workers stopped with chunks left (internal error)")
                continue
            pending -= 1
            emit(*item)
    finally:
        stop.set()
        for th in threads:
            th.join()


def _ray_task(job, c, attempt, fault_hook, device):
    import warp as wp

    wp.config.quiet = True
    if device in (None, "auto"):
        import ray

        device = "cuda:0" if ray.get_gpu_ids() and wp.get_cuda_device_count() else "cpu"
    return job.run(c, device, fault_hook, attempt)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise InputError("backend 'ray' needs the ray package, which is not installed: pip install ray "
                         "(or use --backend local)") from None
    return ray


def _run_ray(job, todo, retries, fault_hook, emit, address=None, device=None, num_gpus=0.0, num_cpus=None):
    """Each chunk is a Ray task (one CPU, num_gpus GPUs); failed tasks (exceptions, crashed workers) are resubmitted
    up to `retries` times, then reported failed."""
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kw = dict(address=address, ignore_reinit_error=True, log_to_driver=False)
        if address is None:
            kw.update(include_dashboard=False, num_cpus=num_cpus)
        ray.init(**kw)
        started = True
    try:
        task = ray.remote(num_cpus=1, num_gpus=num_gpus, max_retries=0)(_ray_task)
        job_ref = ray.put(job)
        inflight = {}

        def submit(c, attempt, errors):
            inflight[task.remote(job_ref, c, attempt, fault_hook, device)] = (c, attempt, errors)

        for c in todo:
            submit(c, 0, [])
        while inflight:
            done, _ = ray.wait(list(inflight), num_returns=1)
            ref = done[0]
            c, attempt, errors = inflight.pop(ref)
            try:
                rows = ray.get(ref)
            except Exception as e:  # noqa: BLE001 - RayTaskError, WorkerCrashedError, ...
                cause = getattr(e, "cause", None) or e
                errors = errors + [f"attempt {attempt + 1} (ray): {type(cause).__name__}: {str(cause).strip()[-500:]}"]
                if attempt < retries:
                    submit(c, attempt + 1, errors)
                else:
                    emit("failed", c, None, errors)
                continue
            emit("ok", c, rows, errors)
    finally:
        if started:
            ray.shutdown()


def _chunk_path(out: Path, c: int) -> Path:
    return out / "chunks" / f"chunk_{c:05d}.csv"


def _valid_chunk(path: Path, job: _Job, c: int, columns) -> list | None:
    try:
        with open(path, newline="") as f:
            header = next(csv.reader(f))
        rows = read_rows(path)
    except (OSError, StopIteration, ValueError, KeyError):
        return None
    if header != columns or [r["sample"] for r in rows] != job.ids(c):
        return None
    return rows


def run_sweep(config: SweepConfig | dict | str | Path, out_dir, resume=False, backend="local", chunk=None,
              devices=None, quiet=False, retries=None, report=True, ray_address=None, ray_num_gpus=None,
              ray_num_cpus=None, on_chunk_done=None, fault_hook=None, log=None) -> SweepResult:
    """Runs (or resumes) a sweep into out_dir; see the module docstring.

    devices: local backend Warp devices (one worker each; default every CUDA device, else ["cpu"]); for Ray the
      device inside each task ("auto": cuda:0 if the task got a GPU). on_chunk_done(chunk, rows): called after a
      chunk file is durably written (raising there aborts the sweep, as a kill would). fault_hook(chunk, attempt):
      called before each chunk attempt inside the worker (tests inject failures with it).
    """
    t0 = time.perf_counter()
    log = log or (lambda msg: print(msg, file=sys.stderr))
    if isinstance(config, (str, Path)):
        config = SweepConfig.load(config)
    elif isinstance(config, dict):
        config = SweepConfig.from_dict(config)
    if backend not in ("local", "ray"):
        raise InputError(f"backend must be 'local' or 'ray', got {backend!r}")
    out = Path(out_dir)
    manifest_path = out / "manifest.json"
    chunk_arg = chunk
    chunk = chunk or config.chunk or DEFAULT_CHUNK
    if not (isinstance(chunk, int) and chunk >= 1):
        raise InputError(f"chunk must be an integer >= 1, got {chunk!r}")
    if retries is None:
        retries = config.retries if config.retries is not None else DEFAULT_RETRIES
    if retries < 0:
        raise InputError(f"retries must be >= 0, got {retries}")
    if manifest_path.exists():
        if not resume:
            raise InputError(f"{str(out)!r} already holds a sweep: pass --resume to continue it, or choose another --out")
        try:
            man = json.loads(manifest_path.read_text())
            man["chunk"] = int(man["chunk"])
        except (ValueError, KeyError, TypeError):
            raise InputError(f"{str(manifest_path)!r} is damaged; start the sweep in another --out") from None
        if man.get("fingerprint") != config.fingerprint():
            raise InputError(f"--resume: the config differs from the one the sweep in {str(out)!r} was started with")
        if chunk_arg is not None and chunk_arg != man["chunk"]:
            raise InputError(f"--resume: chunk {chunk_arg} differs from the sweep's chunk {man['chunk']}")
        chunk = man["chunk"]
    job = _Job(config, chunk)
    config.check_samples(job.values)
    columns = config.columns
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    for stale in (out / "chunks").glob(".*.tmp"):
        stale.unlink(missing_ok=True)
    if not manifest_path.exists():
        for old in (out / "chunks").glob("chunk_*.csv"):  # files of no known sweep
            old.unlink()
        sample_rows = [config.sample_row(i, v) for i, v in enumerate(job.values)]
        _atomic_write(out / "samples.csv", _csv_text(["sample"] + config.param_names + config.derived_names, sample_rows))
        _atomic_write(manifest_path, json.dumps(dict(version=1, fingerprint=config.fingerprint(), chunk=chunk,
                                                     samples=job.n, n_chunks=job.n_chunks, config=config.canonical()),
                                                indent=1))
    done_rows, todo = {}, []
    for c in range(job.n_chunks):
        rows = _valid_chunk(_chunk_path(out, c), job, c, columns) if _chunk_path(out, c).exists() else None
        if rows is None:
            todo.append(c)
        else:
            done_rows[c] = rows
    result = SweepResult(out, [], skipped_chunks=sorted(done_rows))
    n_done = sum(len(r) for r in done_rows.values())
    if done_rows and not quiet:
        log(f"resume: {len(done_rows)} of {job.n_chunks} chunks ({n_done} samples) already done")

    from tqdm import tqdm

    bar = tqdm(total=job.n, initial=n_done, unit="sample", desc="sweep", disable=quiet, file=sys.stderr,
               dynamic_ncols=True)

    def emit(kind, c, rows, errors):
        if kind == "ok":
            _atomic_write(_chunk_path(out, c), _csv_text(columns, rows))
            done_rows[c] = rows
            result.computed_chunks.append(c)
            if errors:
                result.retried[c] = errors
                log(f"chunk {c} succeeded after {len(errors)} failed attempt(s): {errors[-1]}")
        else:
            result.failed[c] = errors
            log(f"chunk {c} FAILED after {len(errors)} attempt(s) (samples {job.ids(c)[0]}..{job.ids(c)[-1]}): "
                f"{errors[-1]}")
        bar.update(len(job.ids(c)))
        bar.set_postfix(failed_chunks=len(result.failed), refresh=False)
        if kind == "ok" and on_chunk_done is not None:
            on_chunk_done(c, rows)

    try:
        if todo:
            if backend == "local":
                devs = _device_list(devices) if devices is not None else default_devices()
                _run_local(job, todo, devs, retries, fault_hook, emit)
            else:
                dev = devices if isinstance(devices, str) or devices is None else ",".join(devices)
                if dev is not None and "," in dev:
                    raise InputError("backend 'ray': give one --device for the tasks (or 'auto')")
                gpus = ray_num_gpus if ray_num_gpus is not None else 0.0
                _run_ray(job, todo, retries, fault_hook, emit, ray_address, dev or "auto", gpus, ray_num_cpus)
    finally:
        bar.close()
    # merge: exactly one row per sample; a failed chunk leaves status -1 rows (resume recomputes it)
    rows = []
    for c in range(job.n_chunks):
        if c in done_rows:
            rows.extend(done_rows[c])
            continue
        err = "; ".join(result.failed.get(c, ["not run"]))[-300:]
        for i in job.ids(c):
            r = dict(chunk=c, **config.sample_row(i, job.values[i]))
            r.update({m: math.nan for m in METRICS})
            r.update(status=STATUS_CHUNK_FAILED, status_name=f"chunk failed: {err}", fail_time=math.nan)
            rows.append(r)
    rows.sort(key=lambda r: r["sample"])
    assert [r["sample"] for r in rows] == list(range(job.n))
    _atomic_write(out / "results.csv", _csv_text(columns, rows))
    fpath = out / "failures.json"
    if result.failed or result.retried:
        _atomic_write(fpath, json.dumps(dict(failed={str(k): v for k, v in result.failed.items()},
                                             retried={str(k): v for k, v in result.retried.items()}), indent=1))
    elif fpath.exists():
        fpath.unlink()
    result.rows = rows
    result.config = config
    result.influence = write_report(out, config, rows) if report else influence(rows, config.param_names)
    result.elapsed = time.perf_counter() - t0
    return result


def _device_list(devices) -> list:
    if isinstance(devices, str):
        devices = [d.strip() for d in devices.split(",") if d.strip()]
    devices = list(devices)
    if not devices:
        raise InputError("device list is empty")
    import warp as wp

    known = {str(d) for d in wp.get_devices()} | {d.alias for d in wp.get_devices()}
    for d in devices:
        if d not in known:
            raise InputError(f"device {d!r} is not a Warp device here (available: {sorted(known)})")
    return devices


# ---------------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------------


def influence(rows, params, metrics=METRICS) -> dict:
    """Spearman rank correlation of every metric with every parameter over the samples with status 0
    ({param: {metric: rho}}; NaN where a column is constant or fewer than 3 values are finite)."""
    from scipy.stats import spearmanr

    ok = [r for r in rows if r["status"] == 0]
    out = {}
    for p in params:
        x = np.array([r[p] for r in ok], dtype=np.float64)
        out[p] = {}
        for m in metrics:
            y = np.array([r[m] for r in ok], dtype=np.float64)
            sel = np.isfinite(x) & np.isfinite(y)
            if sel.sum() < 3 or np.ptp(x[sel]) == 0 or np.ptp(y[sel]) == 0:
                out[p][m] = math.nan
            else:
                out[p][m] = float(spearmanr(x[sel], y[sel]).statistic)
    return out


def summary_text(rows, params, infl, elapsed=None) -> str:
    n = len(rows)
    st = np.array([r["status"] for r in rows])
    lines = [f"sweep: {n} samples, {int((st == 0).sum())} ok, {int((st > 0).sum())} solver failures, "
             f"{int((st < 0).sum())} in failed chunks" + (f", {elapsed:.1f} s" if elapsed is not None else "")]
    lines.append(f"{'metric':<16}{'min':>12}{'median':>12}{'max':>12}{'NaN':>6}")
    for m in METRICS:
        v = np.array([r[m] for r in rows if r["status"] == 0], dtype=np.float64)
        f = v[np.isfinite(v)]
        if f.size:
            lines.append(f"{m:<16}{f.min():>12.4g}{np.median(f):>12.4g}{f.max():>12.4g}{v.size - f.size:>6d}")
        else:
            lines.append(f"{m:<16}{'-':>12}{'-':>12}{'-':>12}{v.size:>6d}")
    if params:
        ranked = sorted(params, key=lambda p: -np.nanmax(np.abs([infl[p][m] for m in METRICS] + [0.0])))
        lines.append("parameter influence (Spearman rank correlation, ranked by max |rho|):")
        lines.append(f"{'param':<16}" + "".join(f"{m[:15]:>16}" for m in METRICS))
        for p in ranked:
            lines.append(f"{p:<16}" + "".join(f"{infl[p][m]:>16.3f}" for m in METRICS))
    return "\n".join(lines)


def write_report(out_dir, config: SweepConfig, rows) -> dict:
    """Histograms, metric-vs-parameter scatter plots and the Spearman influence table (PNG, CSV, printed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rep = Path(out_dir) / "report"
    rep.mkdir(parents=True, exist_ok=True)
    params = config.param_names
    infl = influence(rows, params)
    ok = [r for r in rows if r["status"] == 0]

    def col(name):
        return np.array([r[name] for r in ok], dtype=np.float64)

    fig = Figure(figsize=(3.2 * len(METRICS), 2.8), layout="constrained")
    for i, m in enumerate(METRICS):
        ax = fig.add_subplot(1, len(METRICS), i + 1)
        v = col(m)
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=max(5, min(30, int(np.sqrt(v.size)) + 1)), color="tab:blue", alpha=0.8)
        ax.set_title(f"{m} ({v.size} finite)", fontsize=8)
        ax.tick_params(labelsize=7)
    FigureCanvasAgg(fig)
    fig.savefig(rep / "histograms.png", dpi=90)
    if params:
        fig = Figure(figsize=(2.4 * len(params), 2.0 * len(METRICS)), layout="constrained")
        for i, m in enumerate(METRICS):
            for j, p in enumerate(params):
                ax = fig.add_subplot(len(METRICS), len(params), i * len(params) + j + 1)
                ax.scatter(col(p), col(m), s=6, alpha=0.7)
                ax.set_title(f"rho = {infl[p][m]:.2f}", fontsize=7)
                ax.tick_params(labelsize=6)
                if i == len(METRICS) - 1:
                    ax.set_xlabel(p, fontsize=7)
                if j == 0:
                    ax.set_ylabel(m, fontsize=7)
        FigureCanvasAgg(fig)
        fig.savefig(rep / "scatter.png", dpi=80)
        fig = Figure(figsize=(1.2 * len(METRICS) + 2, 0.45 * len(params) + 1.5), layout="constrained")
        ax = fig.add_subplot(1, 1, 1)
        mat = np.array([[infl[p][m] for m in METRICS] for p in params])
        im = ax.imshow(np.nan_to_num(mat), cmap="coolwarm", vmin=-1, vmax=1, aspect="auto")
        ax.set_xticks(range(len(METRICS)), METRICS, rotation=30, ha="right", fontsize=7)
        ax.set_yticks(range(len(params)), params, fontsize=7)
        for (a, b), v in np.ndenumerate(mat):
            ax.text(b, a, "nan" if not np.isfinite(v) else f"{v:.2f}", ha="center", va="center", fontsize=7)
        fig.colorbar(im, ax=ax, label="Spearman rho")
        FigureCanvasAgg(fig)
        fig.savefig(rep / "influence.png", dpi=90)
    _atomic_write(rep / "influence.csv", _csv_text(["param"] + list(METRICS),
                                                  [dict(param=p, **infl[p]) for p in params]))
    return infl


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("config", help="sweep configuration (TOML)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--resume", action="store_true", help="keep finished chunks of an interrupted sweep, run the rest")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--chunk", type=int, default=None, help=f"samples per batch (default: config or {DEFAULT_CHUNK})")
    p.add_argument("--device", default=None,
                   help="Warp device(s): 'cpu', 'cuda:0', or a comma list (one local worker each); ray: one device "
                        "or 'auto'")
    p.add_argument("--retries", type=int, default=None, help=f"re-runs of a failing chunk (default {DEFAULT_RETRIES})")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (default: start a local instance)")
    p.add_argument("--ray-gpus", type=float, default=None, help="GPUs per Ray task (default 0)")
    p.add_argument("--no-report", action="store_true", help="skip the PNG report")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress messages")
    return p


def main(argv=None) -> int:
    """``flexwarp sweep CONFIG.toml --out DIR [...]``. Exit code 0 ok, 1 bad input, 2 some chunks failed."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "sweep":
        argv = argv[1:]
    args = add_arguments(argparse.ArgumentParser(prog="flexwarp sweep", description=__doc__.split("\n")[0])).parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    try:
        res = run_sweep(args.config, args.out, resume=args.resume, backend=args.backend, chunk=args.chunk,
                        devices=args.device, quiet=args.quiet, retries=args.retries, report=not args.no_report,
                        ray_address=args.ray_address, ray_num_gpus=args.ray_gpus)
    except InputError as e:
        print(f"flexwarp sweep: error: {e}", file=sys.stderr)
        return 1
    print(res.summary())
    if not args.no_report:
        print(f"report: {res.out_dir / 'report'}")
    print(f"results: {res.out_dir / 'results.csv'} ({len(res.rows)} rows; computed {len(res.computed_chunks)} "
          f"chunks, kept {len(res.skipped_chunks)} finished ones)")
    if res.failed:
        print(f"flexwarp sweep: {len(res.failed)} chunk(s) failed: {sorted(res.failed)} (see failures.json; "
              f"rerun with --resume)", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
