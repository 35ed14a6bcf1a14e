"""The sweep config: read once at the edge (fields.py declares every key) into a typed SweepConfig.

Errors are one line naming file, line, field and value (`sweep.toml:12: params.E.std: expected ...`).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from flexwarp.io import budget, readers
from flexwarp.io.input_files import check_data, parse_toml, read_input_text
from flexwarp.io.locate import Context, Where
from flexwarp.sections import MATERIALS
from flexwarp.studies.sweep.distributions import Distribution
from flexwarp.studies.sweep.fields import BASE, MATERIAL, MAX_SAMPLES, PARAMS, SAMPLED_NAMES, TOP

_TOP = Where("")


@dataclass
class SweepConfig:
    """A validated sweep config; fields, units and bounds in fields.TOP (docs/sweep_format.md)."""

    base: dict  # fixed two-link fields as read (material: a name or {E, nu, rho[, G]}; gravity: 3 floats)
    params: dict  # name -> Distribution, in configuration order
    samples: int
    seed: int = TOP["seed"].default
    sampler: str = TOP["sampler"].default
    dt: float = TOP["dt"].default
    t_end: float = TOP["t_end"].default
    rho_inf: float = TOP["rho_inf"].default
    chunk: int | None = None
    retries: int | None = None
    static_init: bool = TOP["static_init"].default
    settle_fraction: float = TOP["settle_fraction"].default
    settle_about: str = TOP["settle_about"].default
    max_iter: int = TOP["max_iter"].default

    @staticmethod
    def load(path) -> "SweepConfig":
        p = Path(path)
        text = read_input_text(p, "config file")
        data = parse_toml(text, str(p), lambda: Context(str(p), text), invalid="not valid TOML")
        cfg = read_config(Context(str(p), text), data)
        cfg.source = str(p)  # named by the sample checks (not a field: the fingerprint is unchanged)
        return cfg

    @staticmethod
    def from_dict(data: dict, label: str = "sweep config") -> "SweepConfig":
        check_data(data, label)
        return read_config(Context(label), data)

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
        """Parameter-derived columns of samples.csv and results.csv."""
        return (["d_inner"] if self.uses_wall else []) + ["link_mass"]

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


def read_config(ctx: Context, data) -> SweepConfig:
    """SweepConfig from parsed TOML (or a dict given through the API)."""
    top = TOP.read(ctx, _TOP, data)
    base = read_base(ctx, top.get("base", {}))
    params = read_params(ctx, top.get("params", {}))
    _check_exclusive(ctx, base, params)
    samples = _sample_count(ctx, top, params)
    scalars = {f.name: top[f.name] for f in TOP.fields if f.name in top and f.name not in ("samples", "base", "params")}
    cfg = SweepConfig(base=base, params=params, samples=samples, **scalars)
    budget.check_steps(cfg.t_end, cfg.dt, f"{ctx.prefix(_TOP / 'dt')}dt")
    if cfg.n_steps < 1:
        raise ctx.fail(_TOP / "t_end", f"t_end = {cfg.t_end} is shorter than one step dt = {cfg.dt}")
    return cfg


def read_base(ctx: Context, data) -> dict:
    """[base]: the fields given (defaults are left to TwoLinkSpec), typed and within their bounds."""
    where = Where("base")
    given = readers.read_table(ctx, where, data)
    base = {k: v for k, v in BASE.read(ctx, where, given).items() if k in given}
    if "gravity" in base:
        base["gravity"] = tuple(float(x) for x in base["gravity"])
    if "material" in base:
        base["material"] = _material(ctx, where / "material", base["material"])
    return base


def _material(ctx: Context, where: Where, value):
    if isinstance(value, str):
        if value not in MATERIALS:
            raise ctx.expected(where, f"one of {sorted(MATERIALS)} or a table {{E, nu, rho}}", value)
        return value
    if not isinstance(value, dict):
        raise ctx.expected(where, f"a material name ({', '.join(sorted(MATERIALS))}) or a table {{E, nu, rho}}", value)
    return MATERIAL.read(ctx, Where("base.material"), value)


def read_params(ctx: Context, data) -> dict:
    """[params]: name -> Distribution, in configuration order."""
    where = Where("params")
    data = readers.read_table(ctx, where, data)
    params = {}
    for name, spec in data.items():
        if name in BASE.keys and name not in SAMPLED_NAMES:
            raise ctx.fail(where / name, f"not a sampleable field (sampleable: {', '.join(SAMPLED_NAMES)})")
        readers.check_keys(ctx, where, {name: spec}, PARAMS.keys)
        params[name] = Distribution.read(ctx, where / name, spec)
    return params


def _check_exclusive(ctx: Context, base: dict, params: dict):
    where = Where("params") if params else Where("base")
    keys = set(params) | set(base)
    both = sorted(set(params) & set(base))
    if both:
        raise ctx.fail(Where("params") / both[0], f"{both[0]!r} is both fixed in [base] and sampled in [params]: "
                                                  "give it once")
    if {"d_inner", "wall"} <= keys:
        raise ctx.fail(where, "d_inner and wall are exclusive (in [base] and [params] together): give one of them")
    if "length" in keys and {"length1", "length2"} & keys:
        raise ctx.fail(where, "'length' (both links) is exclusive with length1/length2 (in [base] and [params] "
                              "together)")


def _sample_count(ctx: Context, top: dict, params: dict) -> int:
    if top["sampler"] != "grid":
        if "samples" not in top:
            raise ctx.fail(_TOP, f"missing required key 'samples' ({TOP['samples'].expected()})")
        return top["samples"]
    size = 1
    for name, d in params.items():
        n = d.grid_size()
        if n is None:
            raise ctx.fail(Where("params") / name, f"sampler 'grid' needs dist 'choice' or 'uniform' with 'num', "
                                                   f"got {d.kind!r}")
        size *= n
    if size > MAX_SAMPLES:
        raise ctx.fail(Where("params"), f"the grid has {size} points, more than {MAX_SAMPLES}")
    n = top.get("samples", size)
    if n != size:
        raise ctx.fail(_TOP / "samples", f"samples = {n!r} does not match the grid size {size} (leave samples out "
                                         "for a grid)")
    return size

