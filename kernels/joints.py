"""Joint rows: the constraint Phi = log(exp(-A q) C_A^{-1} H_A^{-1} H_B C_B) and its gradient blocks (formulation
Sec. 4.2), the multiplier forces on the nodes, and the passive coordinates' rows (multiplier force, viscous
damping, spring k (q - q0), applied force). Driven coordinates follow kernels.drive_law. Storage and coefficients: see
flexwarp.kernels (package docstring)."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import add6, matrow, read6
from flexwarp.kernels.codes import DriveKind
from flexwarp.kernels.drive_law import drive_eval
from flexwarp.kernels.lie import mat63d, mat66d, vec6d

wp.set_module_options({"enable_backward": False})


@wp.func
def joint_coords(
    kind: int, ncoord: int, adr: int, j: int, b: int, drive_params: wp.array2d(dtype=wp.vec4d),
    drive_target: wp.array2d(dtype=wp.vec3d), q_in: wp.array2d(dtype=wp.float64), t: wp.float64,
):
    """Joint coordinates (q, qdot, qddot) as vec3d, from the unknowns (passive) or the drive."""
    q = wp.vec3d()
    qd = wp.vec3d()
    qdd = wp.vec3d()
    for c in range(ncoord):
        if kind == wp.static(DriveKind.PASSIVE.value):
            q[c] = q_in[b, adr + c]
        else:
            a, ad, add = drive_eval(kind, drive_params[b % drive_params.shape[0], 3 * j + c], t,
                                    drive_target[b, 3 * j + c])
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
    """Pose of node i; the ground (i = -1) is the identity."""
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
    joint_stiffness: wp.array2d(dtype=wp.vec3d),
    joint_rest: wp.array2d(dtype=wp.vec3d),
    drive_params: wp.array2d(dtype=wp.vec4d),
    n_node: int,
    nq: int,
    njc: int,
    # Data in:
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
    k_scale: wp.float64,
    c_scale: wp.float64,
    acc_level: int,
    fd_eps: wp.float64,
    # Data out:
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
            if kind == wp.static(DriveKind.PASSIVE.value):
                qv[c] = v_in[b, nq_node + adr + c]
            else:
                qv[c] = qd[c]
        e = fd_eps
        qdd_drive = wp.vec3d()
        if kind != wp.static(DriveKind.PASSIVE.value):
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
    if kind == wp.static(DriveKind.PASSIVE.value):
        damp = joint_damping[b % joint_damping.shape[0], j]
        stiff = joint_stiffness[b % joint_stiffness.shape[0], j]
        rest = joint_rest[b % joint_rest.shape[0], j]
        btl = wp.transpose(bq) * lam
        for c in range(ncoord):
            col = nq_node + adr + c
            qdot = v_in[b, col]
            # joint row: B_q^T lambda + c qdot + k (q - q0) - tau = 0 (spring-damper on the coordinate)
            spring = stiff[c] * (q[c] - rest[c])
            resid_out[b, col] = resid_out[b, col] + res_scale * (btl[c] + damp[c] * qdot + spring
                                                                 - joint_force_in[b, adr + c])
            zc = adr + c
            border_out[zc, zc, b] = border_out[zc, zc, b] + c_scale * damp[c] + k_scale * stiff[c]
            for k in range(6):
                border_out[zc, zrow + k, b] = bq[k, c]
                border_out[zrow + k, zc, b] = bq[k, c]
