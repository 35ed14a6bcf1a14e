"""Kernels of the step derivatives (flexwarp.derivatives; docs/derivatives_adjoint.md): the per-node maps of a
converged step, T_SE3(h Dq) and Ad_{exp(-h Dq)}, and the joints' geometric stiffness d(B^T lambda)/d(config), the
term the Newton iteration matrix leaves out (kernels.joints), by a fourth-order central difference of the joint
forces computed by kernels.joints.joint_residual."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.joints import joint_coords, joint_residual, node_pose
from flexwarp.kernels.lie import mat63d, mat66d, vec6d

wp.set_module_options({"enable_backward": False})

NLOC = 15  # local perturbation (d_A (6), d_B (6), dq (3)) and local force (f_A, f_B, f_q) size of one joint


@wp.kernel
def node_step_maps(
    # Data in:
    dq_in: wp.array2d(dtype=wp.float64),
    h: wp.float64,
    # Data out:
    tan_out: wp.array2d(dtype=mat66d),
    ad_out: wp.array2d(dtype=mat66d),
):
    """dim = (batch, nn): T_SE3(h Dq_i) and Ad_{exp(-h Dq_i)} of the converged increment (Sec. 1.4, 5.2)."""
    b, i = wp.tid()
    x = h * read6(dq_in, b, 6 * i)
    tan_out[b, i] = lie.se3_tan(x)
    ad_out[b, i] = lie.adjoint(lie.se3_exp(-x))


@wp.func
def unit6(d: int, e: wp.float64):
    x = vec6d()
    x[d] = e
    return x


@wp.func
def joint_forces(ha: wp.mat44d, ca: wp.mat44d, hb: wp.mat44d, cb: wp.mat44d, axes: mat63d, q: wp.vec3d,
                 lam: vec6d, d: int, e: wp.float64):
    """Joint forces (B_A^T lam, B_B^T lam, B_q^T lam) with local coordinate d (0..14) perturbed by e: H_A exp(e),
    H_B exp(e) (right-trivialised) or q + e."""
    pa = ha
    pb = hb
    qq = wp.vec3d(q[0], q[1], q[2])
    if d < 6:
        pa = ha * lie.se3_exp(unit6(d, e))
    elif d < 12:
        pb = hb * lie.se3_exp(unit6(d - 6, e))
    else:
        qq[d - 12] = qq[d - 12] + e
    phi, ba, bb, bq = joint_residual(pa, ca, pb, cb, axes, qq)
    return wp.transpose(ba) * lam, wp.transpose(bb) * lam, wp.transpose(bq) * lam


@wp.kernel
def joint_geometric_stiffness(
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
    # Data in:
    pose_in: wp.array2d(dtype=wp.mat44d),
    q_in: wp.array2d(dtype=wp.float64),
    lam_in: wp.array2d(dtype=wp.float64),
    time_in: wp.array(dtype=wp.float64),
    time_offset: wp.float64,
    drive_target_in: wp.array2d(dtype=wp.vec3d),
    eps: wp.float64,
    # Data out:
    gk_out: wp.array4d(dtype=wp.float64),
    bq_out: wp.array4d(dtype=wp.float64),
):
    """dim = (nj, batch): gk[b, j, r, d] = d f_r / d x_d of the local joint forces f = (B_A^T lam, B_B^T lam,
    B_q^T lam) w.r.t. the local perturbation x = (d_A, d_B, dq) (Sec. 4.2), by the 4th-order central difference
    (8 (f(e) - f(-e)) - (f(2e) - f(-2e))) / (12 e); bq[b, j] = dPhi/dq (6 x 3), the input matrix of drive targets."""
    j, b = wp.tid()
    pa = joint_parent[j]
    pc = joint_child[j]
    ncoord = joint_ncoord[j]
    ca = joint_frame_parent[b % joint_frame_parent.shape[0], j]
    cb = joint_frame_child[b % joint_frame_child.shape[0], j]
    axes = joint_axes[b % joint_axes.shape[0], j]
    t = time_in[b] + time_offset
    q, qd, qdd = joint_coords(joint_drive[j], ncoord, joint_coord_adr[j], j, b, drive_params, drive_target_in, q_in,
                              t)
    ha = node_pose(pose_in, b, pa)
    hb = node_pose(pose_in, b, pc)
    lam = read6(lam_in, b, 6 * j)
    phi, ba, bb, bq = joint_residual(ha, ca, hb, cb, axes, q)
    for r in range(6):
        for c in range(3):
            bq_out[b, j, r, c] = bq[r, c]
    for d in range(NLOC):
        if (d < 6 and pa < 0) or (d >= 6 and d < 12 and pc < 0) or (d >= 12 and d - 12 >= ncoord):
            continue
        a1, b1, q1 = joint_forces(ha, ca, hb, cb, axes, q, lam, d, eps)
        a2, b2, q2 = joint_forces(ha, ca, hb, cb, axes, q, lam, d, -eps)
        a3, b3, q3 = joint_forces(ha, ca, hb, cb, axes, q, lam, d, lie.TWO * eps)
        a4, b4, q4 = joint_forces(ha, ca, hb, cb, axes, q, lam, d, -lie.TWO * eps)
        w = wp.float64(1.0) / (wp.float64(12.0) * eps)
        ga = (wp.float64(8.0) * (a1 - a2) - (a3 - a4)) * w
        gb = (wp.float64(8.0) * (b1 - b2) - (b3 - b4)) * w
        gq = (wp.float64(8.0) * (q1 - q2) - (q3 - q4)) * w
        for r in range(6):
            gk_out[b, j, r, d] = ga[r]
            gk_out[b, j, 6 + r, d] = gb[r]
        for r in range(3):
            gk_out[b, j, 12 + r, d] = gq[r]
