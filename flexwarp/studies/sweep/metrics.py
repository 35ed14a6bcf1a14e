"""Per-sample metrics of a sweep, with their units: the METRICS table and the functions that compute the metrics
from one instance's time series.

The deflection is d(t) = tip - rigid tip, where the rigid tip is where rigid links of the same lengths put it for
the same joint angles: R_z(th1) [L1, 0, 0] + R_z(th1 + th2) [L2, 0, 0], th1 the joint-1 drive angle
(flexwarp.drive_law), th2 = State.q[:, 0] the passive elbow angle (relative to the end frame of link 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Column:
    """A column of the sweep's tables: name, unit ("-" for none, "" for text) and meaning."""

    name: str
    unit: str
    meaning: str

    @property
    def label(self) -> str:
        """Axis label: "name [unit]" (no brackets when the column has no unit)."""
        return f"{self.name} [{self.unit}]" if self.unit not in ("", "-") else self.name


METRICS = (
    Column("peak_deflection", "m", "max |d(t)|, d = tip - rigid tip (rigid links at the same joint angles)"),
    Column("rms_deviation", "m", "sqrt(mean |d|^2): RMS deviation of the tip from the rigid path"),
    Column("settling_time", "s", "time after which |d| (settle_about = \"final\": |d - mean of d over the last "
                                 "10 %|) stays below settle_fraction x its peak, linearly interpolated; NaN: not "
                                 "settled at t_end"),
    Column("peak_torque", "N m", "max |tau_1|, the joint-1 drive torque on link 1 about +z, tau_1 = -lam[6 j1 + 5]"),
    Column("peak_tip_sag", "m", "max |z_tip| (the joints are vertical at the origin: the rigid tip stays at z = 0)"),
)
"""The metrics of every sample, in column order."""

METRIC_NAMES = tuple(m.name for m in METRICS)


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


def rigid_tip(length1: float, length2: float, th1: np.ndarray, th2: np.ndarray) -> np.ndarray:
    """(K, 3) tip of rigid links of the given lengths at joint angles th1 (joint 1) and th2 (elbow, relative)."""
    th12 = th1 + th2
    return np.stack([length1 * np.cos(th1) + length2 * np.cos(th12),
                     length1 * np.sin(th1) + length2 * np.sin(th12), np.zeros_like(th1)], axis=1)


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
