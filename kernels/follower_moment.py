"""Distributed follower moments on beam elements, lumped onto the element's nodes (formulation Sec. 11.4).

A moment per length mu [N m/m], fixed in the section frames of an element, gives each of its two nodes the
body-frame moment (L/2) mu; a body-frame load has no configuration tangent, so only the residual slots `eres` of
the element are added to (after kernels/beam_element.py wrote them). Launched only for models with such inputs.
Storage and coefficients: see flexwarp.kernels (package docstring).
"""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.lie import vec6d

wp.set_module_options({"enable_backward": False})


@wp.kernel
def follower_moments(
    # Model:
    elem_length: wp.array2d(dtype=wp.float64),
    moment_elem: wp.array(dtype=int),
    moment_start: wp.array(dtype=int),
    moment_input: wp.array(dtype=int),
    moment_comp: wp.array(dtype=int),
    # Data in:
    active_in: wp.array(dtype=int),
    moment_in: wp.array2d(dtype=wp.float64),
    load_factor_in: wp.array(dtype=wp.float64),
    res_scale: wp.float64,
    # Data out (added to):
    eres_out: wp.array2d(dtype=vec6d),
):
    k, b = wp.tid()  # dim = (elements with follower moments, batch)
    if active_in[b] == 0:
        return
    e = moment_elem[k]
    mu = wp.vec3d()
    for s in range(moment_start[k], moment_start[k + 1]):
        comp = moment_comp[s]
        mu[comp] = mu[comp] + moment_in[b, moment_input[s]]
    scale = -res_scale * lie.HALF * elem_length[b % elem_length.shape[0], e] * load_factor_in[b]
    w = lie.twist(wp.vec3d(), scale * mu)  # residual = -(applied load) (11.5)
    eres_out[2 * e, b] = eres_out[2 * e, b] + w
    eres_out[2 * e + 1, b] = eres_out[2 * e + 1, b] + w
