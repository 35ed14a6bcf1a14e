"""Beam element with the configuration-dependent consistent inertia (formulation Sec. 2.4, option c) and the
consistent gravity (Sec. 2.5): adds the inertia force, mass and velocity tangents and the gravity load of every
element to the element slots written by kernels.beam_element.

Only the velocity and acceleration tangents (C_T, M(d)) and the section-rotation part of the gravity tangent enter
the iteration matrix; the derivative of Q with d is left out (a quasi-Newton step, Sec. 5.2)."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.consistent_gravity import consistent_gravity
from flexwarp.kernels.consistent_inertia import consistent_inertia
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False, "max_unroll": 1})


@wp.kernel
def beam_inertia_consistent(
    # Model:
    elem_node: wp.array2d(dtype=int),
    elem_length: wp.array2d(dtype=wp.float64),
    elem_mass: wp.array2d(dtype=mat66d),
    gravity: wp.vec3d,
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    v_in: wp.array2d(dtype=wp.float64),
    vdot_in: wp.array2d(dtype=wp.float64),
    res_scale: wp.float64,
    k_scale: wp.float64,
    m_scale: wp.float64,
    c_scale: wp.float64,
    # Data in/out (element slots):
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
    # adds to the element slots written by beam_element.beam_elements (same thread index, later launch)
    eres_io[2 * e, b] = eres_io[2 * e, b] + res_scale * (fa - ga)
    eres_io[2 * e + 1, b] = eres_io[2 * e + 1, b] + res_scale * (fb - gb)
    ediag_io[2 * e, b] = ediag_io[2 * e, b] + m_scale * m_aa + c_scale * c_aa + k_scale * (g_aa * ta)
    ediag_io[2 * e + 1, b] = ediag_io[2 * e + 1, b] + m_scale * m_bb + c_scale * c_bb + k_scale * (g_bb * tb)
    offd_io[2 * e, b] = offd_io[2 * e, b] + m_scale * m_ab + c_scale * c_ab + k_scale * (g_ab * tb)
    offd_io[2 * e + 1, b] = offd_io[2 * e + 1, b] + m_scale * m_ba + c_scale * c_ba + k_scale * (g_ba * ta)
