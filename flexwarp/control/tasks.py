"""Tasks of the two-link arm (tip targets in the horizontal plane) and the rigid inverse kinematics."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexwarp.errors import InputError


@dataclass
class Task:
    """kind "payload": carry the tip payload to `goal` (x, y) [m] and hold it there; kind "tracking": follow a
    circle of `radius` about `center` at angular rate `omega` [rad/s], starting at angle 0. The arm starts at rest
    in static equilibrium at q0 [rad]; `duration` [s]; `bound` [m] on the in-plane tip deflection; the residual
    vibration is scored over the last `window` [s]."""

    kind: str = "payload"
    goal: tuple = (0.8, 2.2)
    center: tuple = (2.2, 0.0)
    radius: float = 0.8
    omega: float = 2 * math.pi / 4.0
    duration: float = 4.0
    q0: tuple = (0.0, 0.0)
    bound: float = 0.05
    window: float = 1.0

    def check(self, reach: float):
        if self.kind not in ("payload", "tracking"):
            raise InputError(f"task kind must be 'payload' or 'tracking', got {self.kind!r}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise InputError(f"task duration must be > 0 s, got {self.duration!r}")
        far = (math.hypot(*self.goal) if self.kind == "payload"
               else math.hypot(*self.center) + abs(self.radius))
        if far > reach:
            raise InputError(f"task target {far:.3f} m from the base is out of reach ({reach} m)")

    def target(self, t) -> np.ndarray:
        """Targets (len(t), 3) [m] at times t [s] (z = 0)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = np.zeros((t.size, 3))
        if self.kind == "payload":
            out[:, :2] = self.goal
        else:
            out[:, 0] = self.center[0] + self.radius * np.cos(self.omega * t)
            out[:, 1] = self.center[1] + self.radius * np.sin(self.omega * t)
        return out


def inverse_kinematics(xy, l1: float, l2: float, q_ref=None) -> np.ndarray:
    """Joint angles (n, 2) of the rigid arm reaching xy (n, 2), the elbow branch nearer q_ref (n, 2) (default
    elbow angle >= 0); points out of reach are pulled onto the boundary."""
    xy = np.atleast_2d(xy)
    r2 = (xy**2).sum(axis=1)
    c2 = np.clip((r2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    out = []
    for sign in (1.0, -1.0):
        q2 = sign * np.arccos(c2)
        q1 = np.arctan2(xy[:, 1], xy[:, 0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        out.append(np.stack([q1, q2], axis=1))
    if q_ref is None:
        return out[0]
    q_ref = np.atleast_2d(q_ref)
    wrap = lambda d: (d + np.pi) % (2 * np.pi) - np.pi
    d0 = np.abs(wrap(out[0] - q_ref)).sum(axis=1)
    d1 = np.abs(wrap(out[1] - q_ref)).sum(axis=1)
    best = np.where((d0 <= d1)[:, None], out[0], out[1])
    return q_ref + wrap(best - q_ref)
