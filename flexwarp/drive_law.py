"""Prescribed joint motion q(t), qdot(t), qddot(t) in NumPy: the host twin of the kernel's drive law
(kernels/drive_law.py `drive_eval`, formulation Sec. 4.4), tested against it (tests/test_drive_law.py).

params = (q0, amplitude, duration or rate, phase), as stored in Model.drive_params.
"""
from __future__ import annotations

import numpy as np

from flexwarp.kernels.codes import DriveKind


def drive_law(kind, params, t, target=None):
    """(q, qdot, qddot) of a drive of `kind` (DriveKind) at times t [s] (array or scalar), each shaped like t.
    kind TARGET returns `target` = (q, qdot, qddot); PASSIVE returns zeros."""
    t = np.asarray(t, dtype=np.float64)
    q0, amp, tt, phase = (float(x) for x in params)
    kind = DriveKind(int(kind))
    zero = np.zeros_like(t)
    if kind == DriveKind.REST_TO_REST:
        # q0 + amp (t/T - sin(2 pi t/T)/(2 pi)), held at q0 + amp after T
        w = 2 * np.pi / tt
        moving = t < tt
        q = np.where(moving, q0 + amp * (t / tt - np.sin(w * t) / (2 * np.pi)), q0 + amp)
        qd = np.where(moving, amp / tt * (1 - np.cos(w * t)), 0.0)
        qdd = np.where(moving, amp / tt * w * np.sin(w * t), 0.0)
        return q, qd, qdd
    if kind == DriveKind.CONSTANT_VELOCITY:
        return q0 + tt * t, zero + tt, zero
    if kind == DriveKind.SINE:
        arg = tt * t + phase
        return q0 + amp * np.sin(arg), amp * tt * np.cos(arg), -amp * tt * tt * np.sin(arg)
    if kind == DriveKind.SPINUP:
        # Simo & Vu-Quoc spin-up: final rate amp reached at T_s = tt (Sec. 6.4)
        c, w = tt / (2 * np.pi), 2 * np.pi / tt
        ramp = t <= tt
        q = np.where(ramp, amp / tt * (0.5 * t * t + c * c * (np.cos(w * t) - 1)), amp * (t - 0.5 * tt))
        qd = np.where(ramp, amp / tt * (t - c * np.sin(w * t)), amp)
        qdd = np.where(ramp, amp / tt * (1 - np.cos(w * t)), 0.0)
        return q0 + q, qd, qdd
    if kind == DriveKind.TARGET:
        tq = np.zeros(3) if target is None else np.asarray(target, dtype=np.float64)
        return zero + tq[0], zero + tq[1], zero + tq[2]
    return zero, zero, zero
