"""Input shapers (Singer & Seering 1990; Singhose's ZV / ZVD): impulse sequences that, convolved with a command,
leave no residual vibration of a linear mode of natural frequency f and damping ratio zeta.

With K = exp(-zeta pi / sqrt(1 - zeta^2)) and the damped half period T_d / 2 = 1 / (2 f sqrt(1 - zeta^2)):

    ZV  : amplitudes (1, K) / (1 + K)                at times (0, T_d/2)
    ZVD : amplitudes (1, 2K, K^2) / (1 + K)^2        at times (0, T_d/2, T_d)

ZV zeroes the residual at the design frequency; ZVD also zeroes its derivative with respect to the frequency
(robustness to a mismatched model). `residual_ratio` is the closed-form percentage vibration V(omega, zeta) of a
shaper on an oscillator (Singhose's residual vibration expression), `shape` the convolution with a profile.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexwarp.errors import InputError


@dataclass
class Shaper:
    """Impulses of amplitudes `amplitudes` (sum 1) at `times` [s] (ascending, first 0)."""

    times: np.ndarray
    amplitudes: np.ndarray

    @property
    def duration(self) -> float:
        """Time from the first to the last impulse [s] (what the shaper adds to a move)."""
        return float(self.times[-1])

    def then(self, other: "Shaper") -> "Shaper":
        """Convolution of two shapers (a multi-mode shaper): every pair of impulses, times added."""
        t = (self.times[:, None] + other.times[None, :]).ravel()
        a = (self.amplitudes[:, None] * other.amplitudes[None, :]).ravel()
        order = np.argsort(t, kind="stable")
        return Shaper(t[order], a[order])


def _check(freq_hz, zeta):
    if not (isinstance(freq_hz, (int, float, np.floating)) and math.isfinite(freq_hz) and freq_hz > 0):
        raise InputError(f"shaper: frequency must be a finite number > 0 [Hz], got {freq_hz!r}")
    if not (isinstance(zeta, (int, float, np.floating)) and 0 <= zeta < 1):
        raise InputError(f"shaper: damping ratio must be in [0, 1), got {zeta!r}")


def _k_and_half_period(freq_hz, zeta):
    _check(freq_hz, zeta)
    root = math.sqrt(1.0 - zeta * zeta)
    return math.exp(-zeta * math.pi / root), 0.5 / (freq_hz * root)


def zv(freq_hz: float, zeta: float = 0.0) -> Shaper:
    """Zero-vibration shaper of a mode at freq_hz [Hz] with damping ratio zeta."""
    k, half = _k_and_half_period(freq_hz, zeta)
    return Shaper(np.array([0.0, half]), np.array([1.0, k]) / (1.0 + k))


def zvd(freq_hz: float, zeta: float = 0.0) -> Shaper:
    """Zero-vibration-derivative shaper of a mode at freq_hz [Hz] with damping ratio zeta."""
    k, half = _k_and_half_period(freq_hz, zeta)
    return Shaper(np.array([0.0, half, 2 * half]), np.array([1.0, 2 * k, k * k]) / (1.0 + k) ** 2)


def residual_ratio(shaper: Shaper, omega, zeta: float = 0.0):
    """Singer & Seering's residual vibration V of an oscillator (omega [rad/s], zeta) after the shaper's impulses,
    relative to that after one unit impulse at the last impulse time t_N: V = exp(-zeta omega t_N) sqrt(C^2 + S^2),
    C, S = sum A_i exp(zeta omega t_i) (cos, sin)(omega_d t_i). omega may be an array."""
    w = np.asarray(omega, dtype=np.float64)[..., None]
    wd = w * math.sqrt(1.0 - zeta * zeta)
    e = shaper.amplitudes * np.exp(zeta * w * shaper.times)
    c = np.sum(e * np.cos(wd * shaper.times), axis=-1)
    s = np.sum(e * np.sin(wd * shaper.times), axis=-1)
    return np.exp(-zeta * w[..., 0] * shaper.duration) * np.hypot(c, s)


def shape(profile, shaper: Shaper, t):
    """Shaped command sum_i A_i profile(t - t_i) at times t [s]; profile(tau) is called with tau possibly < 0 (it
    must hold its initial value there, as a rest-to-rest profile does when clipped). Works for any array-valued
    profile of an array argument (e.g. q, qdot or qddot of a move)."""
    t = np.asarray(t, dtype=np.float64)
    return sum(a * np.asarray(profile(t - ti)) for ti, a in zip(shaper.times, shaper.amplitudes))
