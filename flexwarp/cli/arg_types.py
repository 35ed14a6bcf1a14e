"""argparse types of the commands' numeric options: a bad value is argparse's one-line usage error."""
from __future__ import annotations

import argparse
import math


def _number(text, what, ok, kind=float):
    try:
        v = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}, got {text!r}") \
            from None
    if not (math.isfinite(v) and ok(v)):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return v


def positive_float(text):
    return _number(text, "a positive number", lambda v: v > 0)


def nonneg_float(text):
    return _number(text, "a number >= 0", lambda v: v >= 0)


def positive_int(text):
    return _number(text, "an integer >= 1", lambda v: v >= 1, int)


def nonneg_int(text):
    return _number(text, "an integer >= 0", lambda v: v >= 0, int)
