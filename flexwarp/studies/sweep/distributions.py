"""Distributions of sampled parameters: their keys (declared once, per kind), reading, and the inverse CDF that
maps uniform numbers in [0, 1) to parameter values."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexwarp.io import readers
from flexwarp.io.locate import Context, Where
from flexwarp.io.schema import OPTIONAL, REQUIRED, Field, Table
from flexwarp.studies.sweep.fields import MAX_SAMPLES

DISTRIBUTIONS = ("uniform", "normal", "lognormal", "choice")

DIST = Field("dist", "choice", "", REQUIRED, choices=DISTRIBUTIONS, doc="distribution kind")
_LOW = Field("low", "float", "", OPTIONAL, doc="truncation: lower bound (parameter's unit)")
_HIGH = Field("high", "float", "", OPTIONAL, doc="truncation: upper bound (parameter's unit)")

DIST_TABLES = {
    "uniform": Table("uniform", (
        DIST,
        Field("low", "float", "", REQUIRED, doc="lower end (parameter's unit)"),
        Field("high", "float", "", REQUIRED, doc="upper end, > low"),
        Field("num", "int", "-", OPTIONAL, low=1, high=MAX_SAMPLES,
              doc="grid points from low to high (sampler = \"grid\" only)"),
    ), doc="Uniform on [low, high)."),
    "normal": Table("normal", (
        DIST,
        Field("mean", "float", "", REQUIRED, doc="mean (parameter's unit)"),
        Field("std", "float", "", REQUIRED, low=0.0, low_open=True, doc="standard deviation"),
        _LOW, _HIGH,
    ), doc="Normal, optionally truncated to [low, high] (inverse CDF of the truncated law)."),
    "lognormal": Table("lognormal", (
        DIST,
        Field("mu", "float", "", OPTIONAL, doc="mean of ln x (give mu or median)"),
        Field("median", "float", "", OPTIONAL, low=0.0, low_open=True, doc="median, exp(mu) (give mu or median)"),
        Field("sigma", "float", "", REQUIRED, low=0.0, low_open=True, doc="standard deviation of ln x"),
        Field("low", "float", "", OPTIONAL, low=0.0, low_open=True, doc="truncation: lower bound"),
        Field("high", "float", "", OPTIONAL, low=0.0, low_open=True, doc="truncation: upper bound"),
    ), doc="Log-normal: ln x is normal with mean mu and standard deviation sigma; optionally truncated."),
    "choice": Table("choice", (
        DIST,
        Field("values", "value", "", REQUIRED, doc="non-empty list of numbers (parameter's unit)"),
        Field("weights", "value", "", OPTIONAL, doc="list of as many numbers >= 0, positive sum (default equal)"),
    ), doc="One of the listed values, with probabilities proportional to the weights."),
}
"""Keys of each distribution kind (the `dist` key included)."""

_VALUE = Field("values", "float", doc="one of the values of a choice")
_WEIGHT = Field("weights", "float", low=0.0, doc="one of the weights of a choice")


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution; ``ppf`` maps uniform [0, 1) numbers to values (inverse CDF)."""

    kind: str
    args: tuple  # sorted (key, value) pairs, values hashable (lists -> tuples)

    @property
    def a(self) -> dict:
        return dict(self.args)

    @staticmethod
    def read(ctx: Context, where: Where, spec) -> "Distribution":
        """Validated distribution from a TOML table (located one-line errors)."""
        spec = readers.read_table(ctx, where, spec, "a table { dist = ..., ... }")
        if "dist" not in spec:
            raise ctx.fail(where, f"missing required key 'dist' ({DIST.expected()})")
        kind = DIST.read(ctx, where / "dist", spec["dist"])
        v = DIST_TABLES[kind].read(ctx, where, spec)
        reader = {"uniform": _uniform, "normal": _normal, "lognormal": _lognormal, "choice": _choice}[kind]
        return Distribution(kind, tuple(sorted(reader(ctx, where, v).items())))

    def spec(self) -> dict:
        """The config table that reads back to this distribution."""
        return config_spec(self.kind, self.args)

    @staticmethod
    def parse(name: str, spec) -> "Distribution":
        """Distribution of parameter `name` from a Python dict (API edge)."""
        return Distribution.read(Context("sweep config"), Where("params", None, (name,)), spec)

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

    def grid_size(self) -> int | None:
        """Number of grid values (None: this distribution cannot be a grid axis)."""
        a = self.a
        if self.kind == "choice":
            return len(a["values"])
        if self.kind == "uniform" and "num" in a:
            return a["num"]
        return None

    def grid_values(self) -> np.ndarray:
        a = self.a
        if self.kind == "choice":
            return np.array(a["values"])
        return np.linspace(a["low"], a["high"], a["num"])


_SPEC_NAMES = {"normal": {"loc": "mean", "scale": "std"}, "lognormal": {"loc": "mu", "scale": "sigma"}}
"""Config key of each stored argument that is stored under another name (see the readers below)."""


def config_spec(kind: str, args) -> dict:
    """The config table { dist = ..., ... } of a Distribution's canonical form (kind, [(key, value), ...]): the
    inverse of Distribution.read (a lognormal stores the logs of its truncation bounds)."""
    names = _SPEC_NAMES.get(kind, {})
    spec = {"dist": kind}
    for key, value in args:
        if isinstance(value, tuple):  # stored hashable; a config gives lists
            value = list(value)
        spec[names.get(key, key)] = math.exp(value) if kind == "lognormal" and key in ("low", "high") else value
    return spec


def _uniform(ctx, where, v) -> dict:
    if not v["high"] > v["low"]:
        raise ctx.fail(where, f"uniform needs high > low, got low = {v['low']}, high = {v['high']}")
    return {k: v[k] for k in ("low", "high", "num") if k in v}


def _normal(ctx, where, v) -> dict:
    a = dict(loc=v["mean"], scale=v["std"])
    return _truncation(ctx, where, v, a, None)


def _lognormal(ctx, where, v) -> dict:
    if ("mu" in v) == ("median" in v):
        raise ctx.fail(where, "lognormal needs one of 'mu' (mean of ln x) or 'median', not both")
    a = dict(loc=v["mu"] if "mu" in v else math.log(v["median"]), scale=v["sigma"])
    return _truncation(ctx, where, v, a, math.log)


def _truncation(ctx, where, v, a, transform) -> dict:
    """Optional bounds low / high (stored as ln of the bounds for the lognormal)."""
    for k in ("low", "high"):
        if k in v:
            a[k] = transform(v[k]) if transform is not None else v[k]
    if "low" in a and "high" in a and not a["high"] > a["low"]:
        raise ctx.fail(where, f"truncation needs high > low, got low = {v['low']}, high = {v['high']}")
    return a


def _choice(ctx, where, v) -> dict:
    vals = v["values"]
    if not isinstance(vals, list) or not vals:
        raise ctx.expected(where / "values", "a non-empty list of numbers", vals)
    a = dict(values=tuple(_VALUE.read(ctx, where / "values" / i, x) for i, x in enumerate(vals)))
    if "weights" in v:
        w = v["weights"]
        if not isinstance(w, list) or len(w) != len(vals):
            raise ctx.expected(where / "weights", f"a list of {len(vals)} numbers", w)
        w = tuple(_WEIGHT.read(ctx, where / "weights" / i, x) for i, x in enumerate(w))
        if sum(w) <= 0:
            raise ctx.expected(where / "weights", "weights >= 0 with a positive sum", list(w))
        a["weights"] = w
    return a
