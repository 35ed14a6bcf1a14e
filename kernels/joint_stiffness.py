"""The joints' geometric stiffness d(B^T lambda)/dx (Sec. 4.2, 14.7): the configuration derivative of the
multiplier forces, which the Newton iteration matrix leaves out. One column at a time, by the fourth-order central
difference of the joint forces of kernels.joints.joint_residual; statics (exact static tangent) and the step
derivatives (flexwarp.derivatives) both take it from here."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.joints import joint_residual
from flexwarp.kernels.lie import mat63d, vec6d

wp.set_module_options({"enable_backward": False})

NLOC = 15  # local perturbation (d_A (6), d_B (6), dq (3)) and local force (f_A, f_B, f_q) size of one joint


@wp.func
def unit6(d: int, e: wp.float64):
    x = vec6d()
    x[d] = e
    return x


@wp.func
def joint_forces(ha: wp.mat44d, ca: wp.mat44d, hb: wp.mat44d, cb: wp.mat44d, axes: mat63d, q: wp.vec3d,
                 lam: vec6d, d: int, e: wp.float64):
    """Joint forces (B_A^T lam, B_B^T lam, B_q^T lam) with local coordinate d (0..14) perturbed by e: H_A exp(e),
    H_B exp(e) (right-trivialised) or q + e."""
    pa = ha
    pb = hb
    qq = wp.vec3d(q[0], q[1], q[2])
    if d < 6:
        pa = ha * lie.se3_exp(unit6(d, e))
    elif d < 12:
        pb = hb * lie.se3_exp(unit6(d - 6, e))
    else:
        qq[d - 12] = qq[d - 12] + e
    phi, ba, bb, bq = joint_residual(pa, ca, pb, cb, axes, qq)
    return wp.transpose(ba) * lam, wp.transpose(bb) * lam, wp.transpose(bq) * lam


@wp.func
def joint_force_column(ha: wp.mat44d, ca: wp.mat44d, hb: wp.mat44d, cb: wp.mat44d, axes: mat63d, q: wp.vec3d,
                       lam: vec6d, d: int, eps: wp.float64):
    """Column d of d(f_A, f_B, f_q)/dx: (8 (f(e) - f(-e)) - (f(2e) - f(-2e))) / (12 e)."""
    a1, b1, q1 = joint_forces(ha, ca, hb, cb, axes, q, lam, d, eps)
    a2, b2, q2 = joint_forces(ha, ca, hb, cb, axes, q, lam, d, -eps)
    a3, b3, q3 = joint_forces(ha, ca, hb, cb, axes, q, lam, d, lie.TWO * eps)
    a4, b4, q4 = joint_forces(ha, ca, hb, cb, axes, q, lam, d, -lie.TWO * eps)
    w = wp.float64(1.0) / (wp.float64(12.0) * eps)
    ga = (wp.float64(8.0) * (a1 - a2) - (a3 - a4)) * w
    gb = (wp.float64(8.0) * (b1 - b2) - (b3 - b4)) * w
    gq = (wp.float64(8.0) * (q1 - q2) - (q3 - q4)) * w
    return ga, gb, gq
