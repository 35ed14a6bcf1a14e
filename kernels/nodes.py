"""Node rows: body-frame mass (rigid bodies, lumped beam mass, payloads), gyroscopic forces, gravity and dead
loads (formulation Sec. 3), plus the gather of the element slots of each node into its residual and diagonal
block. Storage and coefficients: see flexwarp.kernels (package docstring)."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False})


@wp.func
def dead_load(r: wp.mat33d, fw: wp.vec3d, mw: wp.vec3d):
    """Body-frame wrench of a spatial dead force/moment and its right-perturbation stiffness (residual sign)."""
    rt = wp.transpose(r)
    fb = rt * fw
    mb = rt * mw
    k = lie.blocks66(wp.mat33d(), -lie.skew(fb), wp.mat33d(), -lie.skew(mb))
    return lie.twist(fb, mb), k


@wp.func
def node_dynamics(m6: mat66d, r: wp.mat33d, v: vec6d, vdot: vec6d, gravity: wp.vec3d):
    """r = M vdot - hat(v)^T M v - f_g; C_T = -hat(v)^T M - check(M v); K_g (Sec. 3)."""
    mv = m6 * v
    hv_t = wp.transpose(lie.hat(v))
    f = m6 * vdot - hv_t * mv
    c_t = -(hv_t * m6) - lie.check(mv)
    # gravity on a mass m with first moment m c (node frame): [m R^T g; (m c) x R^T g]
    mass = m6[0, 0]
    mc = wp.vec3d(m6[5, 1], m6[3, 2], m6[4, 0])  # unskew of the block M[3:6, 0:3] = (m c)~
    gb = wp.transpose(r) * gravity
    f = f - lie.twist(mass * gb, wp.cross(mc, gb))
    sg = lie.skew(gb)
    k = lie.blocks66(wp.mat33d(), -mass * sg, wp.mat33d(), -(lie.skew(mc) * sg))
    return f, c_t, k


@wp.kernel
def nodes(
    # Model:
    node_mass: wp.array2d(dtype=mat66d),
    node_load: wp.array2d(dtype=vec6d),
    node_nslot: wp.array(dtype=int),
    node_slot: wp.array2d(dtype=int),
    gravity: wp.vec3d,
    # Data in:
    active_in: wp.array(dtype=int),
    eres_in: wp.array2d(dtype=vec6d),
    ediag_in: wp.array2d(dtype=mat66d),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    v_in: wp.array2d(dtype=wp.float64),
    vdot_in: wp.array2d(dtype=wp.float64),
    load_factor_in: wp.array(dtype=wp.float64),
    res_scale: wp.float64,
    k_scale: wp.float64,
    m_scale: wp.float64,
    c_scale: wp.float64,
    # Data out:
    resid_out: wp.array2d(dtype=wp.float64),
    diag_out: wp.array2d(dtype=mat66d),
):
    i, b = wp.tid()
    if active_in[b] == 0:
        return
    r0 = 6 * i
    m6 = node_mass[b % node_mass.shape[0], i]
    h = pose_in[b, i]
    rm = lie.rot(h)
    f, c_t, k = node_dynamics(m6, rm, read6(v_in, b, r0), read6(vdot_in, b, r0), gravity)
    load = node_load[b % node_load.shape[0], i] * load_factor_in[b]
    fl, kl = dead_load(rm, lie.lin(load), lie.ang(load))
    res = res_scale * (f - fl)
    dg = m_scale * m6 + c_scale * c_t + k_scale * ((k + kl) * tan_in[b, i])
    for s in range(node_nslot[i]):  # gather the element contributions of this node
        slot = node_slot[i, s]
        res = res + eres_in[slot, b]
        dg = dg + ediag_in[slot, b]
    for c in range(6):
        resid_out[b, r0 + c] = res[c]
    diag_out[i, b] = dg
