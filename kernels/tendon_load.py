"""Tendon (cable) load of the beam elements a tendon runs along: residual and stiffness blocks added to the element
slots (formulation Sec. 11.1, 11.2).

A frictionless tendon of tension T routed through eyelets at offsets r (section frame) of consecutive beam nodes
follows, inside each element, the offset curve of the element's helicoid, with r(sig) = r_A + sig (r_B - r_A). Its
load is the gradient of the potential T ell(d), ell the tendon length in the element (11.1): an element wrench
f_t = T g(d), added like the elastic f through P(d) (2.4, 2.5), with the symmetric material part T H(d) (11.2).
The kernel runs over the elements that carry at least one tendon and adds to what kernels.beam_element wrote
(`eres`, `ediag`, `offd`); it is launched only for models with tendons. Storage and coefficients: see
flexwarp.kernels (package docstring).
"""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False})

# 3-point Gauss-Legendre rule on [0, 1] (exact for a constant offset, where the integrand is constant)
_G0 = wp.constant(wp.float64(0.5 - 0.5 * 0.6**0.5))
_G1 = wp.constant(wp.float64(0.5))
_G2 = wp.constant(wp.float64(0.5 + 0.5 * 0.6**0.5))
_W0 = wp.constant(wp.float64(5.0 / 18.0))
_W1 = wp.constant(wp.float64(8.0 / 18.0))


@wp.func
def tendon_point(d: vec6d, ra: wp.vec3d, rb: wp.vec3d, sig: wp.float64):
    """Integrand of (11.1) at sig: [t; r x t] and J^T (I - t t^T) J / |a| with a = U + W x r + (r_B - r_A),
    t = a / |a|, J = da/dd = [I, -skew(r)] (Sec. 11.2)."""
    dr = rb - ra
    r = ra + sig * dr
    a = lie.lin(d) + wp.cross(lie.ang(d), r) + dr
    na = wp.length(a)
    t = a / na
    p = (lie.eye3() - wp.outer(t, t)) / na
    sr = lie.skew(r)
    h = lie.blocks66(p, -(p * sr), sr * p, -(sr * p * sr))
    return lie.twist(t, wp.cross(r, t)), h


@wp.func
def tendon_gradient(d: vec6d, ra: wp.vec3d, rb: wp.vec3d):
    """g = d ell / d d and H = d2 ell / d d2 of one tendon along one element (11.1, 11.2)."""
    g0, h0 = tendon_point(d, ra, rb, _G0)
    g1, h1 = tendon_point(d, ra, rb, _G1)
    g2, h2 = tendon_point(d, ra, rb, _G2)
    return _W0 * (g0 + g2) + _W1 * g1, _W0 * (h0 + h2) + _W1 * h1


@wp.kernel
def tendon_elements(
    # Model:
    elem_node: wp.array2d(dtype=int),
    tendon_elem: wp.array(dtype=int),
    tendon_seg_start: wp.array(dtype=int),
    tendon_seg_tendon: wp.array(dtype=int),
    tendon_seg_offset: wp.array2d(dtype=vec6d),
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    tension_in: wp.array2d(dtype=wp.float64),
    load_factor_in: wp.array(dtype=wp.float64),
    res_scale: wp.float64,
    k_scale: wp.float64,
    # Data out (added to):
    eres_out: wp.array2d(dtype=vec6d),
    ediag_out: wp.array2d(dtype=mat66d),
    offd_out: wp.array2d(dtype=mat66d),
):
    k, b = wp.tid()  # dim = (elements with tendons, batch)
    if active_in[b] == 0:
        return
    e = tendon_elem[k]
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    d = lie.se3_log(lie.se3_inv(pose_in[b, na]) * pose_in[b, nb])
    f = vec6d()
    km = mat66d()
    for s in range(tendon_seg_start[k], tendon_seg_start[k + 1]):
        tension = wp.max(tension_in[b, tendon_seg_tendon[s]], lie.ZERO) * load_factor_in[b]  # a tendon cannot push
        off = tendon_seg_offset[b % tendon_seg_offset.shape[0], s]
        g, h = tendon_gradient(d, wp.vec3d(off[0], off[1], off[2]), wp.vec3d(off[3], off[4], off[5]))
        f = f + tension * g
        km = km + tension * h
    # residual P^T f_t and tangent P^T (T H) P + [D(-d, f_t); D(d, f_t)] P, as in (2.4), (2.5)
    p2 = d[3] * d[3] + d[4] * d[4] + d[5] * d[5]
    c = lie.coef_c(p2)
    a2 = lie.coef_a2(p2)
    da2 = lie.coef_da2(p2)
    pb = lie.se3_tan_inv_c(d, c, a2)
    pa = lie.hat(d) - pb
    eres_out[2 * e, b] = eres_out[2 * e, b] + res_scale * (wp.transpose(pa) * f)
    eres_out[2 * e + 1, b] = eres_out[2 * e + 1, b] + res_scale * (wp.transpose(pb) * f)
    ta = tan_in[b, na]
    tb = tan_in[b, nb]
    kpa = km * pa
    kpb = km * pb
    pat = wp.transpose(pa)
    dm = lie.se3_tan_inv_t_deriv_c(-d, f, c, a2, da2)
    ediag_out[2 * e, b] = ediag_out[2 * e, b] + k_scale * ((pat * kpa + dm * pa) * ta)
    offd_out[2 * e, b] = offd_out[2 * e, b] + k_scale * ((pat * kpb + dm * pb) * tb)
    pbt = wp.transpose(pb)
    dp = lie.se3_tan_inv_t_deriv_c(d, f, c, a2, da2)
    offd_out[2 * e + 1, b] = offd_out[2 * e + 1, b] + k_scale * ((pbt * kpa + dp * pa) * ta)
    ediag_out[2 * e + 1, b] = ediag_out[2 * e + 1, b] + k_scale * ((pbt * kpb + dp * pb) * tb)
