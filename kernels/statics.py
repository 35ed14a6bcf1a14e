"""Static Newton update with a step limiter (formulation Sec. 2.3 caveat) and the rows of held coordinates; the
globalised statics of Sec. 14: the mixed (MIP) geometric stiffness and iterated sectional forces, trial points of
per-instance step lengths, the load column of arc length and its bordered increment."""
import warp as wp

from flexwarp.kernels import joints, lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.codes import DriveKind
from flexwarp.kernels.joint_stiffness import NLOC, joint_force_column
from flexwarp.kernels.lie import mat63d, mat66d, vec6d

wp.set_module_options({"enable_backward": False, "max_unroll": 1})  # sm_90: 20 s of NVRTC, not > 6 min


@wp.kernel
def static_update(
    # Data in:
    active_in: wp.array(dtype=int),
    sol_in: wp.array2d(dtype=wp.float64),
    n_node: int,
    nq: int,
    max_rotation: wp.float64,
    # Data in/out (state):
    pose_io: wp.array2d(dtype=wp.mat44d),
    q_io: wp.array2d(dtype=wp.float64),
    lam_io: wp.array2d(dtype=wp.float64),
):
    """Static Newton update H <- H exp(s dx) with a step limiter s = min(1, max_rotation / max |dtheta|)."""
    b = wp.tid()
    if active_in[b] == 0:
        return
    big = wp.float64(0.0)
    for i in range(n_node):
        r0 = 6 * i
        big = wp.max(big, wp.length(wp.vec3d(sol_in[b, r0 + 3], sol_in[b, r0 + 4], sol_in[b, r0 + 5])))
    s = wp.float64(1.0)
    if big > max_rotation:
        s = max_rotation / big
    for i in range(n_node):
        x = s * read6(sol_in, b, 6 * i)
        pose_io[b, i] = pose_io[b, i] * lie.se3_exp(x)
    for i in range(6 * n_node, nq):
        q_io[b, i - 6 * n_node] = q_io[b, i - 6 * n_node] + s * sol_in[b, i]
    for i in range(nq, sol_in.shape[1]):
        lam_io[b, i - nq] = lam_io[b, i - nq] + s * sol_in[b, i]


@wp.kernel
def hold_coordinates(
    # Model:
    held: wp.array(dtype=int),
    n_held: int,
    n_node: int,
    nz: int,
    # Data in:
    active_in: wp.array(dtype=int),
    # Data in/out:
    resid_io: wp.array2d(dtype=wp.float64),
    cpl_col_io: wp.array3d(dtype=vec6d),
    cpl_row_io: wp.array3d(dtype=vec6d),
    border_io: wp.array3d(dtype=wp.float64),
):
    """Holds passive coordinates in a static solve: the row and column of each held coordinate (border index z in
    `held`) become those of the identity with a zero residual, so its Newton increment is exactly zero and the
    other unknowns solve the system of the mechanism with that coordinate fixed. dim = batch."""
    b = wp.tid()
    if active_in[b] == 0:
        return
    for h in range(n_held):
        z = held[h]
        resid_io[b, 6 * n_node + z] = wp.float64(0.0)
        for node in range(n_node):
            cpl_col_io[node, z, b] = vec6d()
            cpl_row_io[node, z, b] = vec6d()
        for k in range(nz):
            border_io[z, k, b] = wp.float64(0.0)
            border_io[k, z, b] = wp.float64(0.0)
        border_io[z, z, b] = wp.float64(1.0)


# ---- globalised statics (formulation Sec. 14.3-14.5) ----
@wp.func
def element_state(ha: wp.mat44d, hb: wp.mat44d, d0: vec6d, kcs: mat66d, length: wp.float64):
    """d = log(H_A^-1 H_B), the sectional force f = K (d - d0) / L and the blocks P = [pa, pb] (2.3)."""
    d = lie.se3_log(lie.se3_inv(ha) * hb)
    f = kcs * ((d - d0) / length)
    p2 = d[3] * d[3] + d[4] * d[4] + d[5] * d[5]
    c = lie.coef_c(p2)
    a2 = lie.coef_a2(p2)
    da2 = lie.coef_da2(p2)
    pb = lie.se3_tan_inv_c(d, c, a2)
    pa = lie.hat(d) - pb
    return d, f, pa, pb, c, a2, da2


@wp.kernel
def mixed_geometric_stiffness(
    # Model:
    elem_node: wp.array2d(dtype=int),
    elem_length: wp.array2d(dtype=wp.float64),
    elem_d0: wp.array2d(dtype=vec6d),
    elem_stiffness: wp.array2d(dtype=mat66d),
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    stress_in: wp.array2d(dtype=vec6d),
    # Data out:
    ediag_out: wp.array2d(dtype=mat66d),
    offd_io: wp.array2d(dtype=mat66d),
):
    """Mixed (MIP) Newton tangent (14.4): the geometric stiffness of (2.5) with the element's iterated sectional
    force s instead of f(d), added as [D(-d, s - f); D(d, s - f)] P. Writes the node-slot parts into ediag (free
    once kernels.nodes has gathered it; gather_slots adds them to the node blocks) and adds the coupling blocks
    to offd. dim = (n_elem, batch)."""
    e, b = wp.tid()
    if active_in[b] == 0:
        return
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    d, f, pa, pb, c, a2, da2 = element_state(pose_in[b, na], pose_in[b, nb], elem_d0[b % elem_d0.shape[0], e],
                                             elem_stiffness[b % elem_stiffness.shape[0], e],
                                             elem_length[b % elem_length.shape[0], e])
    df = stress_in[e, b] - f
    dm = lie.se3_tan_inv_t_deriv_c(-d, df, c, a2, da2)
    dp = lie.se3_tan_inv_t_deriv_c(d, df, c, a2, da2)
    ediag_out[2 * e, b] = dm * pa
    ediag_out[2 * e + 1, b] = dp * pb
    offd_io[2 * e, b] = offd_io[2 * e, b] + dm * pb
    offd_io[2 * e + 1, b] = offd_io[2 * e + 1, b] + dp * pa


@wp.kernel
def gather_slots(
    # Model:
    node_nslot: wp.array(dtype=int),
    node_slot: wp.array2d(dtype=int),
    # Data in:
    active_in: wp.array(dtype=int),
    ediag_in: wp.array2d(dtype=mat66d),
    # Data out:
    diag_io: wp.array2d(dtype=mat66d),
):
    """diag[i] += the element slots of node i (the mixed tangent's correction). dim = (n_node, batch)."""
    i, b = wp.tid()
    if active_in[b] == 0:
        return
    dg = diag_io[i, b]
    for s in range(node_nslot[i]):
        dg = dg + ediag_in[node_slot[i, s], b]
    diag_io[i, b] = dg


@wp.kernel
def element_stress(
    # Model:
    elem_node: wp.array2d(dtype=int),
    elem_length: wp.array2d(dtype=wp.float64),
    elem_d0: wp.array2d(dtype=vec6d),
    elem_stiffness: wp.array2d(dtype=mat66d),
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    sol_in: wp.array2d(dtype=wp.float64),
    step_in: wp.array(dtype=wp.float64),
    # Data out:
    stress_out: wp.array2d(dtype=vec6d),
):
    """The mixed Newton's sectional force at the next iterate, linearised (14.4): s = f(d) + alpha K P dx / L
    (alpha = 0: the element's own f(d)). dim = (n_elem, batch)."""
    e, b = wp.tid()
    if active_in[b] == 0:
        return
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    kcs = elem_stiffness[b % elem_stiffness.shape[0], e]
    length = elem_length[b % elem_length.shape[0], e]
    d, f, pa, pb, c, a2, da2 = element_state(pose_in[b, na], pose_in[b, nb], elem_d0[b % elem_d0.shape[0], e],
                                             kcs, length)
    dd = pa * read6(sol_in, b, 6 * na) + pb * read6(sol_in, b, 6 * nb)
    stress_out[e, b] = f + (step_in[b] / length) * (kcs * dd)


@wp.kernel
def static_trial(
    # Data in:
    active_in: wp.array(dtype=int),
    sol_in: wp.array2d(dtype=wp.float64),
    step_in: wp.array(dtype=wp.float64),
    n_node: int,
    nq: int,
    pose_in: wp.array2d(dtype=wp.mat44d),
    q_in: wp.array2d(dtype=wp.float64),
    lam_in: wp.array2d(dtype=wp.float64),
    # Data out:
    pose_out: wp.array2d(dtype=wp.mat44d),
    q_out: wp.array2d(dtype=wp.float64),
    lam_out: wp.array2d(dtype=wp.float64),
):
    """Trial point of a per-instance step length alpha (14.3): H exp(alpha dx), q + alpha dq, lambda + alpha dlambda
    (instances not active are left as they are). dim = batch."""
    b = wp.tid()
    if active_in[b] == 0:
        return
    s = step_in[b]
    for i in range(n_node):
        pose_out[b, i] = pose_in[b, i] * lie.se3_exp(s * read6(sol_in, b, 6 * i))
    for i in range(6 * n_node, nq):
        q_out[b, i - 6 * n_node] = q_in[b, i - 6 * n_node] + s * sol_in[b, i]
    for i in range(nq, sol_in.shape[1]):
        lam_out[b, i - nq] = lam_in[b, i - nq] + s * sol_in[b, i]


@wp.kernel
def load_rows(
    # Model:
    node_load: wp.array2d(dtype=vec6d),
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    # Data out:
    rows_out: wp.array2d(dtype=wp.float64),
):
    """dr/d(load factor) of the node rows (14.5): minus the dead loads in the node frames, -[R^T f; R^T m] (3.5).
    dim = (n_node, batch)."""
    i, b = wp.tid()
    if active_in[b] == 0:
        return
    load = node_load[b % node_load.shape[0], i]
    rt = wp.transpose(lie.rot(pose_in[b, i]))
    fb = rt * lie.lin(load)
    mb = rt * lie.ang(load)
    for c in range(3):
        rows_out[b, 6 * i + c] = -fb[c]
        rows_out[b, 6 * i + 3 + c] = -mb[c]


@wp.kernel
def combine_increments(
    # Data in:
    active_in: wp.array(dtype=int),
    sol_r_in: wp.array2d(dtype=wp.float64),
    sol_f_in: wp.array2d(dtype=wp.float64),
    dlam_in: wp.array(dtype=wp.float64),
    # Data out:
    sol_out: wp.array2d(dtype=wp.float64),
):
    """Bordered arc-length increment dx = dx_r + dlambda dx_f (14.6). dim = (batch, n)."""
    b, k = wp.tid()
    if active_in[b] == 0:
        return
    sol_out[b, k] = sol_r_in[b, k] + dlam_in[b] * sol_f_in[b, k]


@wp.kernel
def joint_multiplier_stiffness(
    # Model:
    joint_parent: wp.array(dtype=int),
    joint_child: wp.array(dtype=int),
    joint_ncoord: wp.array(dtype=int),
    joint_coord_adr: wp.array(dtype=int),
    joint_drive: wp.array(dtype=int),
    joint_frame_parent: wp.array2d(dtype=wp.mat44d),
    joint_frame_child: wp.array2d(dtype=wp.mat44d),
    joint_axes: wp.array2d(dtype=mat63d),
    drive_params: wp.array2d(dtype=wp.vec4d),
    n_node: int,
    coord_held: wp.array(dtype=int),
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    q_in: wp.array2d(dtype=wp.float64),
    lam_in: wp.array2d(dtype=wp.float64),
    time_in: wp.array(dtype=wp.float64),
    drive_target_in: wp.array2d(dtype=wp.vec3d),
    eps: wp.float64,
    # Data in/out:
    mat_io: wp.array3d(dtype=wp.float64),
):
    """Statics' exact tangent (14.7): adds d(B^T lambda)/dx, the configuration derivative of the multiplier forces
    that the shared assembly leaves out, to the dense matrix (B, n, n), column by column over the joint's unknowns
    (node A, node B, its passive coordinates; held ones skipped) by kernels.joint_stiffness.
    dim = (n_joint, batch)."""
    j, b = wp.tid()
    if active_in[b] == 0:
        return
    pa = joint_parent[j]
    pc = joint_child[j]
    kind = joint_drive[j]
    ncoord = joint_ncoord[j]
    adr = joint_coord_adr[j]
    ca = joint_frame_parent[b % joint_frame_parent.shape[0], j]
    cb = joint_frame_child[b % joint_frame_child.shape[0], j]
    axes = joint_axes[b % joint_axes.shape[0], j]
    q, qd, qdd = joints.joint_coords(kind, ncoord, adr, j, b, drive_params, drive_target_in, q_in, time_in[b])
    ha = joints.node_pose(pose_in, b, pa)
    hb = joints.node_pose(pose_in, b, pc)
    lam = read6(lam_in, b, 6 * (j))
    nq_node = 6 * n_node
    passive = kind == wp.static(DriveKind.PASSIVE.value)
    for u in range(NLOC):
        col = -1
        if u < 6 and pa >= 0:
            col = 6 * pa + u
        elif u >= 6 and u < 12 and pc >= 0:
            col = 6 * pc + u - 6
        elif u >= 12 and passive and u - 12 < ncoord:
            if coord_held[adr + u - 12] == 0:
                col = nq_node + adr + u - 12
        if col >= 0:
            ga, gb, gq = joint_force_column(ha, ca, hb, cb, axes, q, lam, u, eps)
            for r in range(6):
                if pa >= 0:
                    wp.atomic_add(mat_io, b, 6 * pa + r, col, ga[r])
                if pc >= 0:
                    wp.atomic_add(mat_io, b, 6 * pc + r, col, gb[r])
            if passive:
                for c in range(ncoord):
                    if coord_held[adr + c] == 0:
                        wp.atomic_add(mat_io, b, nq_node + adr + c, col, gq[c])
