"""Typed readers of TOML values: each returns a validated Python value or raises the located InputError."""
from __future__ import annotations

import difflib
import math
import re

import numpy as np

from flexwarp import se3np
from flexwarp.io.locate import Where

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")

def _table(ctx, where, value, what="a table"):
    if not isinstance(value, dict):
        raise ctx.expected(where, what, value)
    return value


def _check_keys(ctx, where, d, allowed, required=()):
    for k in d:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ctx.fail(where / k, f"unknown key {k!r}{hint}; expected one of: {', '.join(allowed)}")
    for k in required:
        if k not in d:
            raise ctx.fail(where, f"missing required key {k!r}")


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(ctx, where, v, *, positive=False, nonneg=False, unit=""):
    u = f" [{unit}]" if unit else ""
    if not _is_num(v):
        raise ctx.expected(where, f"a number{u}", v)
    if not math.isfinite(v):
        raise ctx.expected(where, f"a finite number{u}", v)
    if positive and not v > 0:
        raise ctx.expected(where, f"a positive number{u}", v)
    if nonneg and not v >= 0:
        raise ctx.expected(where, f"a number >= 0{u}", v)
    return float(v)


def _integer(ctx, where, v, lo=None, hi=None):
    if not isinstance(v, int) or isinstance(v, bool):
        raise ctx.expected(where, "an integer", v)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise ctx.expected(where, f"an integer {rng}", v)
    return v


def _string(ctx, where, v, choices=None):
    if not isinstance(v, str):
        raise ctx.expected(where, "a string" if choices is None else f"one of {list(choices)}", v)
    if choices is not None and v not in choices:
        raise ctx.expected(where, f"one of {list(choices)}", v)
    return v


def _bool(ctx, where, v):
    if not isinstance(v, bool):
        raise ctx.expected(where, "true or false", v)
    return v


def _vector(ctx, where, v, n=3, unit="", nonzero=False):
    u = f" [{unit}]" if unit else ""
    if not (isinstance(v, list) and len(v) == n and all(_is_num(x) for x in v)):
        raise ctx.expected(where, f"a list of {n} numbers{u}", v)
    a = np.array(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ctx.expected(where, f"{n} finite numbers{u}", v)
    if nonzero and np.linalg.norm(a) < 1e-12:
        raise ctx.expected(where, f"a non-zero {n}-vector{u}", v)
    return a


def _matrix(ctx, where, v, n, what):
    if not (isinstance(v, list) and len(v) == n and all(isinstance(r, list) and len(r) == n and
                                                        all(_is_num(x) for x in r) for r in v)):
        raise ctx.expected(where, what, v)
    a = np.array(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ctx.expected(where, what + " of finite numbers", v)
    return a


def _rotation(ctx, where, v):
    """Rotation vector [rad] (3 numbers) or a 3x3 rotation matrix (rows)."""
    if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
        r = _matrix(ctx, where, v, 3, "a 3x3 rotation matrix (3 rows of 3 numbers) or a rotation vector [rad]")
        if np.abs(r @ r.T - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0:
            raise ctx.expected(where, "an orthonormal 3x3 matrix with determinant +1", v)
        u, _, vt = np.linalg.svd(r)
        return u @ vt
    return se3np.so3_exp(_vector(ctx, where, v, 3, "rad (rotation vector), or a 3x3 matrix"))


def _inertia(ctx, where, v, positive):
    """3 principal moments or a symmetric 3x3 matrix [kg m^2]."""
    what = "3 principal moments or a symmetric 3x3 matrix [kg m^2]"
    if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
        j = _matrix(ctx, where, v, 3, what)
        if np.abs(j - j.T).max() > 1e-9 * max(1.0, np.abs(j).max()):
            raise ctx.expected(where, "a symmetric 3x3 matrix [kg m^2]", v)
    else:
        if not (isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v)):
            raise ctx.expected(where, what, v)
        j = np.diag(np.array(v, dtype=np.float64))
        if not np.all(np.isfinite(j)):
            raise ctx.expected(where, what + " (finite)", v)
    ev = np.linalg.eigvalsh(0.5 * (j + j.T))
    if positive and ev.min() <= 0:
        raise ctx.expected(where, "positive principal moments of inertia [kg m^2] (a body needs rotational inertia)", v)
    if ev.min() < -1e-12 * max(1.0, ev.max()):
        raise ctx.expected(where, "non-negative principal moments of inertia [kg m^2]", v)
    return j


def _name(ctx, where, v):
    if not (isinstance(v, str) and _NAME.match(v)):
        raise ctx.expected(where, "a name of letters, digits, '_' or '-' starting with a letter (no dots)", v)
    if v == "ground":
        raise ctx.expected(where, "a name other than the reserved 'ground'", v)
    return v


def _array_of_tables(ctx, data, key):
    v = data.get(key, [])
    if isinstance(v, dict):
        raise ctx.expected(Where(key), f"an array of tables [[{key}]]", "a single table")
    if not isinstance(v, list):
        raise ctx.expected(Where(key), f"an array of tables [[{key}]]", v)
    for i, item in enumerate(v):
        if not isinstance(item, dict):
            raise ctx.expected(Where(key, i), "a table", item)
    return v
