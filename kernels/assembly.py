"""Residual and iteration-matrix assembly for the Lie-group generalized-alpha Newton step.

Every kernel covers the whole batch: dim = (items, batch), so that neighbouring threads are instances. The iteration matrix is stored by blocks
(kernels.blocks), batch-last: node diagonal blocks `diag` (nn, B) 6x6, element off-diagonal blocks `offd` (2 ne, B)
6x6 ([2e] = rows A cols B, [2e + 1] = rows B cols A), the node/border couplings `cpl_col` (node rows x border column z)
and `cpl_row` (border row z x node columns), (nn, nz, B) vec6, and the dense border `border` (nz, nz, B) over the
passive joint coordinates and the multipliers (border index z = global index - 6 nn). Dynamic rows are multiplied by the scale
s = beta h^2 (formulation Sec. 4.3, D_L); multiplier columns are in scaled units y = s dlambda (D_R),
so the constraint blocks B^T appear unscaled. Per-instance parameters have a leading dimension of 1 or
batch and are read at [b % shape[0]].

Coefficients passed to every kernel (host-computed, Sec. 5.1):
  res_scale  s multiplying the dynamic residual rows
  k_scale    multiplier of stiffness blocks K T   (s in dynamics, 1 in statics, 0 at initialisation)
  m_scale    multiplier of mass blocks M          (s beta', 1 at initialisation, 0 in statics)
  c_scale    multiplier of velocity tangents C_T  (s gamma', 0 at initialisation and in statics)
"""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.lie import mat63d, mat66d, vec6d

wp.set_module_options({"enable_backward": False})

DRIVE_PASSIVE = wp.constant(0)
DRIVE_REST_TO_REST = wp.constant(1)
DRIVE_CONSTANT_VELOCITY = wp.constant(2)
DRIVE_SINE = wp.constant(3)
DRIVE_SPINUP = wp.constant(4)
DRIVE_TARGET = wp.constant(5)

TWO_PI = wp.constant(wp.float64(6.283185307179586))


@wp.func
def read6(x: wp.array2d(dtype=wp.float64), b: int, i0: int):
    return vec6d(x[b, i0], x[b, i0 + 1], x[b, i0 + 2], x[b, i0 + 3], x[b, i0 + 4], x[b, i0 + 5])


@wp.func
def matrow(m: mat66d, k: int):
    return vec6d(m[k, 0], m[k, 1], m[k, 2], m[k, 3], m[k, 4], m[k, 5])


@wp.func
def add6(x: wp.array2d(dtype=wp.float64), b: int, i0: int, v: vec6d):
    for k in range(6):
        wp.atomic_add(x, b, i0 + k, v[k])


# ---------------------------------------------------------------------------------------------
# Beam elements (Sec. 2)
# ---------------------------------------------------------------------------------------------


@wp.func
def dead_load(r: wp.mat33d, fw: wp.vec3d, mw: wp.vec3d):
    """Body-frame wrench of a spatial dead force/moment and its right-perturbation stiffness (residual sign)."""
    rt = wp.transpose(r)
    fb = rt * fw
    mb = rt * mw
    k = lie.blocks66(wp.mat33d(), -lie.skew(fb), wp.mat33d(), -lie.skew(mb))
    return lie.twist(fb, mb), k


@wp.kernel
def beam_elements(
    # Model:
    elem_node: wp.array2d(dtype=int),
    elem_length: wp.array2d(dtype=wp.float64),
    elem_d0: wp.array2d(dtype=vec6d),
    elem_stiffness: wp.array2d(dtype=mat66d),
    # Solver in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    res_scale: wp.float64,
    k_scale: wp.float64,
    # Out:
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


# ---------------------------------------------------------------------------------------------
# Nodes: body-frame mass (rigid bodies, lumped beam mass, payloads), gyroscopic forces, gravity,
# dead loads (Sec. 3)
# ---------------------------------------------------------------------------------------------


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
    # Solver in:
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
    # Out:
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


# ---------------------------------------------------------------------------------------------
# Joints: Phi = log(exp(-A q) C_A^{-1} H_A^{-1} H_B C_B) (Sec. 4.2) and driven coordinates
# ---------------------------------------------------------------------------------------------


@wp.func
def drive_eval(kind: int, p: wp.vec4d, t: wp.float64, target: wp.vec3d):
    """Prescribed coordinate q(t) and its first two derivatives. p = (q0, amplitude, duration/omega, phase)."""
    q0 = p[0]
    amp = p[1]
    tt = p[2]
    if kind == DRIVE_REST_TO_REST:
        # q0 + amp (t/T - sin(2 pi t/T)/(2 pi)), held at q0 + amp after T
        if t >= tt:
            return q0 + amp, lie.ZERO, lie.ZERO
        w = TWO_PI / tt
        return q0 + amp * (t / tt - wp.sin(w * t) / TWO_PI), amp / tt * (lie.ONE - wp.cos(w * t)), amp / tt * w * wp.sin(w * t)
    if kind == DRIVE_CONSTANT_VELOCITY:
        return q0 + tt * t, tt, lie.ZERO
    if kind == DRIVE_SINE:
        arg = tt * t + p[3]
        return q0 + amp * wp.sin(arg), amp * tt * wp.cos(arg), -amp * tt * tt * wp.sin(arg)
    if kind == DRIVE_SPINUP:
        # Simo & Vu-Quoc spin-up: omega_s = amp, T_s = tt (Sec. 6.4)
        if t <= tt:
            c = tt / TWO_PI
            w = TWO_PI / tt
            q = amp / tt * (lie.HALF * t * t + c * c * (wp.cos(w * t) - lie.ONE))
            qd = amp / tt * (t - c * wp.sin(w * t))
            qdd = amp / tt * (lie.ONE - wp.cos(w * t))
            return q0 + q, qd, qdd
        return q0 + amp * (t - lie.HALF * tt), amp, lie.ZERO
    if kind == DRIVE_TARGET:
        return target[0], target[1], target[2]
    return lie.ZERO, lie.ZERO, lie.ZERO


@wp.func
def joint_coords(
    kind: int, ncoord: int, adr: int, j: int, b: int, drive_params: wp.array2d(dtype=wp.vec4d), drive_target: wp.array2d(dtype=wp.vec3d),
    q_in: wp.array2d(dtype=wp.float64), t: wp.float64,
):
    """Joint coordinates (q, qdot, qddot) as vec3d, from the unknowns (passive) or the drive."""
    q = wp.vec3d()
    qd = wp.vec3d()
    qdd = wp.vec3d()
    for c in range(ncoord):
        if kind == DRIVE_PASSIVE:
            q[c] = q_in[b, adr + c]
        else:
            a, ad, add = drive_eval(kind, drive_params[b % drive_params.shape[0], 3 * j + c], t, drive_target[b, 3 * j + c])
            q[c] = a
            qd[c] = ad
            qdd[c] = add
    return q, qd, qdd


@wp.func
def joint_residual(ha: wp.mat44d, ca: wp.mat44d, hb: wp.mat44d, cb: wp.mat44d, axes: mat63d, q: wp.vec3d):
    """Phi and its right-trivialised gradient blocks (Sec. 4.2, general non-commuting form):
    dPhi = T^{-1}(Phi)[-Ad_{X^-1} Ad_{C_A^-1} dh_A + Ad_{C_B^-1} dh_B - Ad_{X^-1} T(-A q) A dq]."""
    x = lie.se3_inv(ca) * lie.se3_inv(ha) * hb * cb
    aq = axes * q
    g = lie.se3_exp(-aq) * x
    phi = lie.se3_log(g)
    tinv = lie.se3_tan_inv(phi)
    ad_xinv = lie.adjoint(lie.se3_inv(x))
    ba = -(tinv * (ad_xinv * lie.adjoint(lie.se3_inv(ca))))
    bb = tinv * lie.adjoint(lie.se3_inv(cb))
    bq = -(tinv * (ad_xinv * (lie.se3_tan(-aq) * axes)))
    return phi, ba, bb, bq


@wp.func
def joint_phi(ha: wp.mat44d, ca: wp.mat44d, hb: wp.mat44d, cb: wp.mat44d, axes: mat63d, q: wp.vec3d):
    x = lie.se3_inv(ca) * lie.se3_inv(ha) * hb * cb
    return lie.se3_log(lie.se3_exp(-(axes * q)) * x)


@wp.func
def node_pose(pose: wp.array2d(dtype=wp.mat44d), b: int, i: int):
    if i < 0:
        return wp.identity(n=4, dtype=wp.float64)
    return pose[b, i]


@wp.kernel
def joints(
    # Model:
    joint_parent: wp.array(dtype=int),
    joint_child: wp.array(dtype=int),
    joint_ncoord: wp.array(dtype=int),
    joint_coord_adr: wp.array(dtype=int),
    joint_drive: wp.array(dtype=int),
    joint_frame_parent: wp.array2d(dtype=wp.mat44d),
    joint_frame_child: wp.array2d(dtype=wp.mat44d),
    joint_axes: wp.array2d(dtype=mat63d),
    joint_damping: wp.array2d(dtype=wp.vec3d),
    drive_params: wp.array2d(dtype=wp.vec4d),
    n_node: int,
    nq: int,
    njc: int,
    # Solver in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    q_in: wp.array2d(dtype=wp.float64),
    v_in: wp.array2d(dtype=wp.float64),
    lam_in: wp.array2d(dtype=wp.float64),
    time_in: wp.array(dtype=wp.float64),
    time_offset: wp.float64,
    joint_force_in: wp.array2d(dtype=wp.float64),
    drive_target_in: wp.array2d(dtype=wp.vec3d),
    res_scale: wp.float64,
    c_scale: wp.float64,
    acc_level: int,
    fd_eps: wp.float64,
    # Out:
    resid_out: wp.array2d(dtype=wp.float64),
    cpl_col_out: wp.array3d(dtype=vec6d),
    cpl_row_out: wp.array3d(dtype=vec6d),
    border_out: wp.array3d(dtype=wp.float64),
):
    j, b = wp.tid()
    if active_in[b] == 0:
        return
    pa = joint_parent[j]
    pc = joint_child[j]
    kind = joint_drive[j]
    ncoord = joint_ncoord[j]
    adr = joint_coord_adr[j]
    nq_node = 6 * n_node
    ca = joint_frame_parent[b % joint_frame_parent.shape[0], j]
    cb = joint_frame_child[b % joint_frame_child.shape[0], j]
    axes = joint_axes[b % joint_axes.shape[0], j]
    t = time_in[b] + time_offset
    q, qd, qdd = joint_coords(kind, ncoord, adr, j, b, drive_params, drive_target_in, q_in, t)
    ha = node_pose(pose_in, b, pa)
    hb = node_pose(pose_in, b, pc)
    phi, ba, bb, bq = joint_residual(ha, ca, hb, cb, axes, q)
    row = nq + 6 * j
    lam = read6(lam_in, b, 6 * j)
    if acc_level != 0:
        # acceleration-level constraint for consistent initial conditions: B vdot + d2Phi/de2 = 0 along the
        # path H exp(e v), q + e qdot + e^2/2 qddot (drives), evaluated by a central second difference
        va = vec6d()
        vb = vec6d()
        qv = wp.vec3d()
        if pa >= 0:
            va = read6(v_in, b, 6 * pa)
        if pc >= 0:
            vb = read6(v_in, b, 6 * pc)
        for c in range(ncoord):
            if kind == DRIVE_PASSIVE:
                qv[c] = v_in[b, nq_node + adr + c]
            else:
                qv[c] = qd[c]
        e = fd_eps
        qdd_drive = wp.vec3d()
        if kind != DRIVE_PASSIVE:
            qdd_drive = qdd
        hh = lie.HALF * e * e
        php = joint_phi(ha * lie.se3_exp(e * va), ca, hb * lie.se3_exp(e * vb), cb, axes, q + e * qv + hh * qdd_drive)
        phm = joint_phi(ha * lie.se3_exp(-e * va), ca, hb * lie.se3_exp(-e * vb), cb, axes, q - e * qv + hh * qdd_drive)
        phi = (php - lie.TWO * phi + phm) / (e * e)
    for k in range(6):
        resid_out[b, row + k] = phi[k]
    zrow = njc + 6 * j  # border index of the first multiplier
    if pa >= 0:
        add6(resid_out, b, 6 * pa, res_scale * (wp.transpose(ba) * lam))
        bat = ba * tan_in[b, pa]
        for k in range(6):
            cpl_col_out[pa, zrow + k, b] = matrow(ba, k)  # column of B_A^T
            cpl_row_out[pa, zrow + k, b] = matrow(bat, k)
    if pc >= 0:
        add6(resid_out, b, 6 * pc, res_scale * (wp.transpose(bb) * lam))
        bbt = bb * tan_in[b, pc]
        for k in range(6):
            cpl_col_out[pc, zrow + k, b] = matrow(bb, k)
            cpl_row_out[pc, zrow + k, b] = matrow(bbt, k)
    if kind == DRIVE_PASSIVE:
        damp = joint_damping[b % joint_damping.shape[0], j]
        btl = wp.transpose(bq) * lam
        for c in range(ncoord):
            col = nq_node + adr + c
            qdot = v_in[b, col]
            # joint row: B_q^T lambda + c qdot - tau = 0
            resid_out[b, col] = resid_out[b, col] + res_scale * (btl[c] + damp[c] * qdot - joint_force_in[b, adr + c])
            zc = adr + c
            border_out[zc, zc, b] = border_out[zc, zc, b] + c_scale * damp[c]
            for k in range(6):
                border_out[zc, zrow + k, b] = bq[k, c]
                border_out[zrow + k, zc, b] = bq[k, c]
