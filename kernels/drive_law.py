"""Prescribed joint motion q(t), qdot(t), qddot(t) of every drive kind (formulation Sec. 4.4); the NumPy twin is
flexwarp.drive_law.drive_law, tested against this one (tests/test_drive_law.py).

p = (q0, amplitude, duration or rate, phase), as stored in Model.drive_params; kind is a DriveKind code.
"""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.codes import DriveKind

wp.set_module_options({"enable_backward": False})

TWO_PI = wp.constant(wp.float64(6.283185307179586))


@wp.func
def drive_eval(kind: int, p: wp.vec4d, t: wp.float64, target: wp.vec3d):
    """Prescribed coordinate q(t) and its first two derivatives. p = (q0, amplitude, duration/omega, phase)."""
    q0 = p[0]
    amp = p[1]
    tt = p[2]
    if kind == wp.static(DriveKind.REST_TO_REST.value):
        # q0 + amp (t/T - sin(2 pi t/T)/(2 pi)), held at q0 + amp after T
        if t >= tt:
            return q0 + amp, lie.ZERO, lie.ZERO
        w = TWO_PI / tt
        q = q0 + amp * (t / tt - wp.sin(w * t) / TWO_PI)
        return q, amp / tt * (lie.ONE - wp.cos(w * t)), amp / tt * w * wp.sin(w * t)
    if kind == wp.static(DriveKind.CONSTANT_VELOCITY.value):
        return q0 + tt * t, tt, lie.ZERO
    if kind == wp.static(DriveKind.SINE.value):
        arg = tt * t + p[3]
        return q0 + amp * wp.sin(arg), amp * tt * wp.cos(arg), -amp * tt * tt * wp.sin(arg)
    if kind == wp.static(DriveKind.SPINUP.value):
        # Simo & Vu-Quoc spin-up: omega_s = amp, T_s = tt (Sec. 6.4)
        if t <= tt:
            c = tt / TWO_PI
            w = TWO_PI / tt
            q = amp / tt * (lie.HALF * t * t + c * c * (wp.cos(w * t) - lie.ONE))
            qd = amp / tt * (t - c * wp.sin(w * t))
            qdd = amp / tt * (lie.ONE - wp.cos(w * t))
            return q0 + q, qd, qdd
        return q0 + amp * (t - lie.HALF * tt), amp, lie.ZERO
    if kind == wp.static(DriveKind.TARGET.value):
        return target[0], target[1], target[2]
    return lie.ZERO, lie.ZERO, lie.ZERO
