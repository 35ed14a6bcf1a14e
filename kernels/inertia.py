"""Configuration-dependent consistent beam inertia assembly (formulation Sec. 2.4, option c).

Gravity is the consistent load int Q^T M_cs [R(s)^T g; 0] ds, so that a freely translating element accelerates
uniformly at g (a lumped load with a consistent mass would not). Only the velocity and acceleration tangents
(C_T, M(d)) and the section-rotation part of the gravity tangent enter the iteration matrix; the derivative of Q
with d is left out (a quasi-Newton step, Sec. 5.2)."""
import warp as wp

from flexwarp.kernels.assembly import read6
from flexwarp.kernels.beam_inertia import GAUSS_S, GAUSS_W, consistent_inertia
from flexwarp.kernels import lie
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False, "max_unroll": 1})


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


@wp.kernel
def beam_inertia_consistent(
    # Model:
    elem_node: wp.array2d(dtype=int),
    elem_length: wp.array2d(dtype=wp.float64),
    elem_mass: wp.array2d(dtype=mat66d),
    gravity: wp.vec3d,
    # Solver in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    v_in: wp.array2d(dtype=wp.float64),
    vdot_in: wp.array2d(dtype=wp.float64),
    res_scale: wp.float64,
    k_scale: wp.float64,
    m_scale: wp.float64,
    c_scale: wp.float64,
    # In/out (element slots):
    eres_io: wp.array2d(dtype=vec6d),
    ediag_io: wp.array2d(dtype=mat66d),
    offd_io: wp.array2d(dtype=mat66d),
):
    e, b = wp.tid()
    if active_in[b] == 0:
        return
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    ra = 6 * na
    rb = 6 * nb
    ha = pose_in[b, na]
    d = lie.se3_log(lie.se3_inv(ha) * pose_in[b, nb])
    length = elem_length[b % elem_length.shape[0], e]
    mcs = elem_mass[b % elem_mass.shape[0], e]
    ga, gb, g_aa, g_ab, g_ba, g_bb = consistent_gravity(d, length, mcs, lie.rot(ha), gravity)
    ta = tan_in[b, na]
    tb = tan_in[b, nb]
    fa, fb, m_aa, m_ab, m_ba, m_bb, c_aa, c_ab, c_ba, c_bb = consistent_inertia(
        d,
        length,
        mcs,
        read6(v_in, b, ra),
        read6(v_in, b, rb),
        read6(vdot_in, b, ra),
        read6(vdot_in, b, rb),
    )
    # adds to the element slots written by assembly.beam_elements (same thread index, later launch)
    eres_io[2 * e, b] = eres_io[2 * e, b] + res_scale * (fa - ga)
    eres_io[2 * e + 1, b] = eres_io[2 * e + 1, b] + res_scale * (fb - gb)
    ediag_io[2 * e, b] = ediag_io[2 * e, b] + m_scale * m_aa + c_scale * c_aa + k_scale * (g_aa * ta)
    ediag_io[2 * e + 1, b] = ediag_io[2 * e + 1, b] + m_scale * m_bb + c_scale * c_bb + k_scale * (g_bb * tb)
    offd_io[2 * e, b] = offd_io[2 * e, b] + m_scale * m_ab + c_scale * c_ab + k_scale * (g_ab * tb)
    offd_io[2 * e + 1, b] = offd_io[2 * e + 1, b] + m_scale * m_ba + c_scale * c_ba + k_scale * (g_ba * ta)
