"""Elastic two-node SE(3) beam element: residual and stiffness blocks of every element (formulation Sec. 2.3).

The element writes into its two slots ([2e] = node A, [2e + 1] = node B): residual `eres`, diagonal blocks `ediag`
(gathered per node by kernels.nodes) and the off-diagonal blocks `offd` ([2e] = rows A cols B, [2e + 1] = rows B
cols A). Storage and coefficients: see flexwarp.kernels (package docstring). Rest-strain actuation (Sec. 11.3)
adds input strains to the reference of the elements it names (`has_rest` = 0: none, nothing is read).
"""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False})


@wp.kernel
def beam_elements(
    # Model:
    elem_node: wp.array2d(dtype=int),
    elem_length: wp.array2d(dtype=wp.float64),
    elem_d0: wp.array2d(dtype=vec6d),
    elem_stiffness: wp.array2d(dtype=mat66d),
    rest_start: wp.array(dtype=int),
    rest_input: wp.array(dtype=int),
    rest_comp: wp.array(dtype=int),
    has_rest: int,
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    strain_in: wp.array2d(dtype=wp.float64),
    load_factor_in: wp.array(dtype=wp.float64),
    res_scale: wp.float64,
    k_scale: wp.float64,
    # Data out:
    eres_out: wp.array2d(dtype=vec6d),
    ediag_out: wp.array2d(dtype=mat66d),
    offd_out: wp.array2d(dtype=mat66d),
):
    e, b = wp.tid()  # dim = (n_elem, batch): neighbouring threads are instances
    if active_in[b] == 0:
        return
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    length = elem_length[b % elem_length.shape[0], e]
    d0 = elem_d0[b % elem_d0.shape[0], e]
    kcs = elem_stiffness[b % elem_stiffness.shape[0], e]
    if has_rest != 0:  # rest strain: eps_ref = eps0 + u (11.3); the tangent keeps its form
        for s in range(rest_start[e], rest_start[e + 1]):
            comp = rest_comp[s]
            d0[comp] = d0[comp] + length * strain_in[b, rest_input[s]] * load_factor_in[b]
    ha = pose_in[b, na]
    hb = pose_in[b, nb]
    # Sec. 2.3, evaluated block by block and written at once to keep few 6x6 temporaries live (registers on a GPU)
    d = lie.se3_log(lie.se3_inv(ha) * hb)
    f = kcs * ((d - d0) / length)
    p2 = d[3] * d[3] + d[4] * d[4] + d[5] * d[5]
    c = lie.coef_c(p2)  # even in phi: shared by d and -d
    a2 = lie.coef_a2(p2)
    da2 = lie.coef_da2(p2)
    pb = lie.se3_tan_inv_c(d, c, a2)  # P = [-T^{-1}(-d), T^{-1}(d)], T^{-1}(-d) = T^{-1}(d) - hat(d)
    pa = lie.hat(d) - pb
    inv_l = lie.ONE / length
    eres_out[2 * e, b] = res_scale * (wp.transpose(pa) * f)
    eres_out[2 * e + 1, b] = res_scale * (wp.transpose(pb) * f)
    ta = tan_in[b, na]
    tb = tan_in[b, nb]
    pat = inv_l * wp.transpose(pa)
    kpa = kcs * pa
    kpb = kcs * pb
    dm = lie.se3_tan_inv_t_deriv_c(-d, f, c, a2, da2)
    ediag_out[2 * e, b] = k_scale * ((pat * kpa + dm * pa) * ta)
    offd_out[2 * e, b] = k_scale * ((pat * kpb + dm * pb) * tb)
    pbt = inv_l * wp.transpose(pb)
    dp = lie.se3_tan_inv_t_deriv_c(d, f, c, a2, da2)
    offd_out[2 * e + 1, b] = k_scale * ((pbt * kpa + dp * pa) * ta)
    ediag_out[2 * e + 1, b] = k_scale * ((pbt * kpb + dp * pb) * tb)
