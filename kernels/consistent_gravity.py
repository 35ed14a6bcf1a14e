"""Consistent gravity of the two-node SE(3) beam: the dead load int Q^T M_cs [R(s)^T g; 0] ds (formulation
Sec. 2.5), so that a freely translating element with the consistent mass accelerates uniformly at g (a lumped
load with a consistent mass would not)."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.consistent_inertia import GAUSS_S, GAUSS_W
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False})


@wp.func
def consistent_gravity(d: vec6d, length: wp.float64, mcs: mat66d, ra: wp.mat33d, gravity: wp.vec3d):
    """Consistent dead load of gravity, f = int Q^T M_cs [R(s)^T g; 0] ds (Sec. 2.5), and the part of its
    configuration tangent from the section rotation, -int Q^T M_cs E Q ds with E = [[0, skew(R^T g)], [0, 0]]
    (the variation of Q with d is left out, as for the other inertia terms). Residual sign (r -= f)."""
    tinv = lie.se3_tan_inv(d)
    fa = vec6d()
    fb = vec6d()
    k_aa = mat66d()
    k_ab = mat66d()
    k_ba = mat66d()
    k_bb = mat66d()
    for k in range(5):
        sig = GAUSS_S[k]
        wl = GAUSS_W[k] * length
        qb = sig * (lie.se3_tan(sig * d) * tinv)  # T*(s)
        qa = wp.identity(n=6, dtype=wp.float64) - qb
        rs = ra * lie.so3_exp(sig * lie.ang(d))
        gs = wp.transpose(rs) * gravity
        mg = mcs * lie.twist(gs, wp.vec3d())
        fa = fa + wl * (wp.transpose(qa) * mg)
        fb = fb + wl * (wp.transpose(qb) * mg)
        e = lie.blocks66(wp.mat33d(), lie.skew(gs), wp.mat33d(), wp.mat33d())
        me = mcs * e
        k_aa = k_aa - wl * (wp.transpose(qa) * me * qa)
        k_ab = k_ab - wl * (wp.transpose(qa) * me * qb)
        k_ba = k_ba - wl * (wp.transpose(qb) * me * qa)
        k_bb = k_bb - wl * (wp.transpose(qb) * me * qb)
    return fa, fb, k_aa, k_ab, k_ba, k_bb
