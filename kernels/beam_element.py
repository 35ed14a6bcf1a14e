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
wp.set_module_options({"enable_backward": False}, module=__name__ + "_variants")  # issue 16 variants (below)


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


# ---- issue 16: the same element with its stiffness blocks formed column by column (fewer live 6x6 temporaries;
# selected by flexwarp.solver.newton_system.ELEMENT_KERNELS, the default above is unchanged) ----
@wp.func
def stiffness_row_blocks(
    pr: mat66d, xr: vec6d, f: vec6d, c: wp.float64, a2: wp.float64, da2: wp.float64, pa: mat66d, pb: mat66d,
    kmat: wp.array2d(dtype=mat66d), ks: int, e: int, s_geo: wp.float64, s_mat: wp.float64,
    tan_in: wp.array2d(dtype=mat66d), b: int, na: int, nb: int,
    out_a: wp.array2d(dtype=mat66d), slot_a: int, out_b: wp.array2d(dtype=mat66d), slot_b: int,
):
    """The row blocks of node r (P_r, D_r = D(x_r, f), x_a = -d, x_b = d) of Sec. 2.3's tangent: out_a[slot_a] =
    (s_mat P_r^T K P_a + s_geo D_r P_a) T_a and out_b[slot_b] the same with P_b, T_b, one column j at a time:
    u = P_c T_c[:, j], column = s_mat P_r^T (K u) + s_geo D_r u, D_r u by vector operations (no 6x6 D_r); K and
    the tangent's columns are read from memory, the results written there."""
    prt = wp.transpose(pr)
    for j in range(6):  # unrolled: every index a compile-time constant (a runtime one sends the matrix to local memory)
        ta = vec6d(tan_in[b, na][0, j], tan_in[b, na][1, j], tan_in[b, na][2, j], tan_in[b, na][3, j],
                   tan_in[b, na][4, j], tan_in[b, na][5, j])
        u = pa * ta
        col = s_mat * (prt * (kmat[ks, e] * u)) + s_geo * lie.se3_tan_inv_t_deriv_apply(xr, f, u, c, a2, da2)
        for r in range(6):
            out_a[slot_a, b][r, j] = col[r]
        tb = vec6d(tan_in[b, nb][0, j], tan_in[b, nb][1, j], tan_in[b, nb][2, j], tan_in[b, nb][3, j],
                   tan_in[b, nb][4, j], tan_in[b, nb][5, j])
        u = pb * tb
        col = s_mat * (prt * (kmat[ks, e] * u)) + s_geo * lie.se3_tan_inv_t_deriv_apply(xr, f, u, c, a2, da2)
        for r in range(6):
            out_b[slot_b, b][r, j] = col[r]


@wp.kernel(module=__name__ + "_variants")  # a module apart: the default path does not compile it
def beam_elements_cols(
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
    """beam_elements (same inputs) with the stiffness blocks formed by stiffness_row_blocks: the same values up to
    the order of the sums."""
    e, b = wp.tid()
    if active_in[b] == 0:
        return
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    length = elem_length[b % elem_length.shape[0], e]
    d0 = elem_d0[b % elem_d0.shape[0], e]
    ks = b % elem_stiffness.shape[0]
    kcs = elem_stiffness[ks, e]
    if has_rest != 0:
        for s in range(rest_start[e], rest_start[e + 1]):
            du = length * strain_in[b, rest_input[s]] * load_factor_in[b]
            for c6 in range(6):  # d0[rest_comp[s]] += du at compile-time indices
                if c6 == rest_comp[s]:
                    d0[c6] = d0[c6] + du
    d = lie.se3_log(lie.se3_inv(pose_in[b, na]) * pose_in[b, nb])
    f = kcs * ((d - d0) / length)
    p2 = d[3] * d[3] + d[4] * d[4] + d[5] * d[5]
    c = lie.coef_c(p2)
    a2 = lie.coef_a2(p2)
    da2 = lie.coef_da2(p2)
    pb = lie.se3_tan_inv_c(d, c, a2)
    pa = lie.hat(d) - pb
    eres_out[2 * e, b] = res_scale * (wp.transpose(pa) * f)
    eres_out[2 * e + 1, b] = res_scale * (wp.transpose(pb) * f)
    s_mat = k_scale / length
    stiffness_row_blocks(pa, -d, f, c, a2, da2, pa, pb, elem_stiffness, ks, e, k_scale, s_mat, tan_in, b, na, nb,
                         ediag_out, 2 * e, offd_out, 2 * e)
    stiffness_row_blocks(pb, d, f, c, a2, da2, pa, pb, elem_stiffness, ks, e, k_scale, s_mat, tan_in, b, na, nb,
                         offd_out, 2 * e + 1, ediag_out, 2 * e + 1)
