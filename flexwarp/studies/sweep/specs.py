"""From one sample's values to its two-link arm: resolved fields (length -> both links, wall -> d_inner, E / nu /
rho / G -> the material), the TwoLinkSpec, the validity of every sample, and the parameter-derived columns."""
from __future__ import annotations

import numpy as np

from flexwarp.errors import InputError
from flexwarp.scenes import TwoLinkSpec
from flexwarp.sections import MATERIALS, Material, Section
from flexwarp.studies.sweep.config import SweepConfig
from flexwarp.studies.sweep.fields import BASE, MATERIAL_KEYS

_SPEC = TwoLinkSpec()
_CHECKED = ("d_outer", "length1", "length2", "payload", "joint_damping", "drive_duration")
"""Resolved fields checked against their declared bounds on every sample (after d_inner; then the material's)."""


def spec_fields(config: SweepConfig, values) -> dict:
    """Resolved fields of one sample (TwoLinkSpec keyword arguments, the material's under "_mat")."""
    f = dict(config.base)
    mat = f.pop("material", "aluminium_6061")
    if isinstance(mat, str):
        m = MATERIALS[mat]
        mat = dict(E=m.E, nu=m.nu, rho=m.rho, G=m.G)
    mat = {k: v for k, v in mat.items() if v is not None}
    f.update({k: float(v) for k, v in zip(config.param_names, values, strict=True)})
    for k in MATERIAL_KEYS:
        if k in f:
            mat[k] = f.pop(k)
    if "length" in f:
        f["length1"] = f["length2"] = f.pop("length")
    if "wall" in f:
        f["d_inner"] = f.get("d_outer", _SPEC.d_outer) - 2 * f.pop("wall")
    f["_mat"] = mat
    return f


def two_link_spec(config: SweepConfig, values) -> TwoLinkSpec:
    f = spec_fields(config, values)
    mat = f.pop("_mat")
    return TwoLinkSpec(material=Material(**mat), **f)


def _violation(name: str) -> str:
    """Text of a value outside the declared bounds of field `name` ("d_outer <= 0", "nu outside (-1, 0.5)")."""
    f = BASE[name]
    if f.low is not None and f.high is not None:
        return f"{name} outside {'(' if f.low_open else '['}{f.low:g}, {f.high:g}{')' if f.high_open else ']'}"
    if f.low is not None:
        return f"{name} {'<=' if f.low_open else '<'} {f.low:g}"
    return f"{name} {'>=' if f.high_open else '>'} {f.high:g}"


def _rules():
    """(text, is_bad(resolved fields)) of every sample check, the cross-field rule first."""
    def get(k):
        return lambda f: f.get(k, getattr(_SPEC, k))

    def outside(k, value):
        return lambda f: (v := value(f)) is not None and not BASE[k].within(v)

    rules = [("d_inner >= d_outer", lambda f: get("d_inner")(f) >= get("d_outer")(f)),
             (_violation("d_inner"), outside("d_inner", get("d_inner")))]
    rules += [(_violation(k), outside(k, get(k))) for k in _CHECKED]
    rules += [(_violation(k), outside(k, lambda f, k=k: f["_mat"].get(k))) for k in ("E", "rho", "nu", "G")]
    return rules


def check_samples(config: SweepConfig, values: np.ndarray):
    """Rejects invalid samples before anything runs (one InputError naming the sample ids of every broken rule)."""
    fields_ = [spec_fields(config, v) for v in values]
    msgs = []
    for text, bad in _rules():
        ids = [i for i, f in enumerate(fields_) if bad(f)]
        if ids:
            i = ids[0]
            shown = {k: v for k, v in fields_[i].items() if k in ("d_inner", "d_outer") + _CHECKED}
            shown.update(fields_[i]["_mat"])
            msgs.append(f"{len(ids)} sample(s) with {text}: ids {ids[:10]}{' ...' if len(ids) > 10 else ''} "
                        f"(sample {i}: {shown})")
    if msgs:
        hint = " (sample `wall` instead of d_inner to keep tubes valid)" if any("d_inner" in m for m in msgs) else ""
        where = f"{config.source}: params: " if getattr(config, "source", None) else ""  # the config file
        raise InputError(where + "invalid samples, fix the distributions" + hint + ": " + "; ".join(msgs))  # one line


def link_mass(config: SweepConfig, values) -> float:
    """rho A (L1 + L2) of the two tubes [kg] (payload excluded)."""
    f = spec_fields(config, values)
    sec = Section.tube(f.get("d_outer", _SPEC.d_outer), f.get("d_inner", _SPEC.d_inner))
    return f["_mat"]["rho"] * sec.A * (f.get("length1", _SPEC.length1) + f.get("length2", _SPEC.length2))


def sample_row(config: SweepConfig, sample: int, values) -> dict:
    """Sample id, parameter values and parameter-derived columns of one sample."""
    r = dict(sample=int(sample))
    r.update({k: float(x) for k, x in zip(config.param_names, values, strict=True)})
    if config.uses_wall:
        r["d_inner"] = float(spec_fields(config, values)["d_inner"])
    r["link_mass"] = link_mass(config, values)
    return r
