"""Typed readers of TOML values: each returns a validated Python value or raises the located InputError.

They check types and shapes only; the bounds of a declared field are flexwarp.io.schema's (Field.read reads a
declared field through these readers, then checks its bounds).
"""
from __future__ import annotations

import difflib
import math
import re

import numpy as np

from flexwarp import se3np
from flexwarp.io.locate import Where, show

NAME_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
MAX_INT = 2**62  # integers beyond this are refused before any arithmetic


def read_table(ctx, where, value, what="a table"):
    if not isinstance(value, dict):
        raise ctx.expected(where, what, value)
    return value


def check_keys(ctx, where, d, allowed):
    """An unknown key is a located error (with a did-you-mean)."""
    for k in d:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            key = k if len(str(k)) <= 80 else show(k, 60)  # a long key is shown cut
            raise ctx.fail(where / key, f"unknown key {show(k)}{hint}; expected one of: {', '.join(allowed)}")


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and not (isinstance(v, int) and abs(v) > MAX_INT)


def read_number(ctx, where, v, unit=""):
    """A finite number (not a bool, no integer beyond MAX_INT) as a float."""
    u = f" [{unit}]" if unit else ""
    if not is_number(v):
        raise ctx.expected(where, f"a number{u}", v)
    if not math.isfinite(v):
        raise ctx.expected(where, f"a finite number{u}", v)
    return float(v)


def read_integer(ctx, where, v):
    """An integer (not a bool); its bounds, MAX_INT included, are the declared field's."""
    if not isinstance(v, int) or isinstance(v, bool):
        raise ctx.expected(where, "an integer", v)
    return v


def read_string(ctx, where, v, choices=None):
    if not isinstance(v, str):
        raise ctx.expected(where, "a string" if choices is None else f"one of {list(choices)}", v)
    if choices is not None and v not in choices:
        raise ctx.expected(where, f"one of {list(choices)}", v)
    return v


def read_bool(ctx, where, v):
    if not isinstance(v, bool):
        raise ctx.expected(where, "true or false", v)
    return v


def read_vector(ctx, where, v, n=3, unit="", nonzero=False):
    u = f" [{unit}]" if unit else ""
    if not (isinstance(v, list | tuple | np.ndarray) and len(v) == n and all(is_number(x) for x in v)):
        raise ctx.expected(where, f"a list of {n} numbers{u}", v)
    a = np.array(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ctx.expected(where, f"{n} finite numbers{u}", v)
    if nonzero and np.linalg.norm(a) < 1e-12:
        raise ctx.expected(where, f"a non-zero {n}-vector{u}", v)
    return a


def read_matrix(ctx, where, v, n, what):
    if not (isinstance(v, list) and len(v) == n and all(isinstance(r, list) and len(r) == n and
                                                        all(is_number(x) for x in r) for r in v)):
        raise ctx.expected(where, what, v)
    a = np.array(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ctx.expected(where, what + " of finite numbers", v)
    return a


def read_rotation(ctx, where, v):
    """Rotation vector [rad] (3 numbers) or a 3x3 rotation matrix (rows)."""
    if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
        r = read_matrix(ctx, where, v, 3, "a 3x3 rotation matrix (3 rows of 3 numbers) or a rotation vector [rad]")
        if np.abs(r @ r.T - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0:
            raise ctx.expected(where, "an orthonormal 3x3 matrix with determinant +1", v)
        u, _, vt = np.linalg.svd(r)
        return u @ vt
    return se3np.so3_exp(read_vector(ctx, where, v, 3, "rad (rotation vector), or a 3x3 matrix"))


def read_inertia(ctx, where, v, positive):
    """3 principal moments or a symmetric 3x3 matrix [kg m^2]."""
    what = "3 principal moments or a symmetric 3x3 matrix [kg m^2]"
    if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
        j = read_matrix(ctx, where, v, 3, what)
        if np.abs(j - j.T).max() > 1e-9 * max(1.0, np.abs(j).max()):
            raise ctx.expected(where, "a symmetric 3x3 matrix [kg m^2]", v)
    else:
        if not (isinstance(v, list) and len(v) == 3 and all(is_number(x) for x in v)):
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


def read_spd6(ctx, where, v, what):
    """6 diagonal values or a symmetric positive definite 6x6 matrix (sectional stiffness or mass)."""
    if isinstance(v, list) and len(v) == 6 and all(is_number(x) for x in v):
        a = np.diag(np.array(v, dtype=np.float64))
    else:
        a = read_matrix(ctx, where, v, 6, f"6 diagonal values or a 6x6 matrix {what}")
    if not np.all(np.isfinite(a)):
        raise ctx.expected(where, f"finite values {what}", v)
    if np.abs(a - a.T).max() > 1e-9 * max(1.0, np.abs(a).max()) or np.linalg.eigvalsh(0.5 * (a + a.T)).min() <= 0:
        raise ctx.expected(where, f"a symmetric positive definite matrix (positive diagonal) {what}", v)
    return a


def read_name(ctx, where, v):
    if not (isinstance(v, str) and NAME_PATTERN.match(v)):
        raise ctx.expected(where, "a name of letters, digits, '_' or '-' starting with a letter (no dots)", v)
    if v == "ground":
        raise ctx.expected(where, "a name other than the reserved 'ground'", v)
    return v


def read_array_of_tables(ctx, data, key):
    v = data.get(key, [])
    if isinstance(v, dict):
        raise ctx.expected(Where(key), f"an array of tables [[{key}]]", "a single table")
    if not isinstance(v, list):
        raise ctx.expected(Where(key), f"an array of tables [[{key}]]", v)
    for i, item in enumerate(v):
        if not isinstance(item, dict):
            raise ctx.expected(Where(key, i), "a table", item)
    return v
