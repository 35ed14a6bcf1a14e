"""Configuration-dependent consistent beam inertia assembly (formulation Sec. 2.4, option c).

Only the velocity and acceleration tangents (C_T, M(d)) enter the iteration matrix; the configuration
derivative of the inertia force is left out (a quasi-Newton step, Sec. 5.2)."""
import warp as wp

from flexwarp.kernels.assembly import read6
from flexwarp.kernels.beam_inertia import consistent_inertia
from flexwarp.kernels import lie
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False, "max_unroll": 1})


@wp.kernel
def beam_inertia_consistent(
    # Model:
    elem_node: wp.array2d(dtype=int),
    elem_length: wp.array2d(dtype=wp.float64),
    elem_mass: wp.array2d(dtype=mat66d),
    # Solver in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    v_in: wp.array2d(dtype=wp.float64),
    vdot_in: wp.array2d(dtype=wp.float64),
    res_scale: wp.float64,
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
    d = lie.se3_log(lie.se3_inv(pose_in[b, na]) * pose_in[b, nb])
    fa, fb, m_aa, m_ab, m_ba, m_bb, c_aa, c_ab, c_ba, c_bb = consistent_inertia(
        d,
        elem_length[b % elem_length.shape[0], e],
        elem_mass[b % elem_mass.shape[0], e],
        read6(v_in, b, ra),
        read6(v_in, b, rb),
        read6(vdot_in, b, ra),
        read6(vdot_in, b, rb),
    )
    # adds to the element slots written by assembly.beam_elements (same thread index, later launch)
    eres_io[2 * e, b] = eres_io[2 * e, b] + res_scale * fa
    eres_io[2 * e + 1, b] = eres_io[2 * e + 1, b] + res_scale * fb
    ediag_io[2 * e, b] = ediag_io[2 * e, b] + m_scale * m_aa + c_scale * c_aa
    ediag_io[2 * e + 1, b] = ediag_io[2 * e + 1, b] + m_scale * m_bb + c_scale * c_bb
    offd_io[2 * e, b] = offd_io[2 * e, b] + m_scale * m_ab + c_scale * c_ab
    offd_io[2 * e + 1, b] = offd_io[2 * e + 1, b] + m_scale * m_ba + c_scale * c_ba
