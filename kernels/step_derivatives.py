"""Kernels of the step derivatives (flexwarp.derivatives; docs/derivatives_adjoint.md): the per-node maps of a
converged step, T_SE3(h Dq) and Ad_{exp(-h Dq)}, and the joints' geometric stiffness d(B^T lambda)/d(config), the
term the Newton iteration matrix leaves out, by kernels.joint_stiffness."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.joint_stiffness import NLOC, joint_force_column
from flexwarp.kernels.joints import joint_coords, joint_residual, node_pose
from flexwarp.kernels.lie import mat63d, mat66d

wp.set_module_options({"enable_backward": False, "max_unroll": 1})  # sm_90: 22 s of NVRTC, not 30 min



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
        ga, gb, gq = joint_force_column(ha, ca, hb, cb, axes, q, lam, d, eps)
        for r in range(6):
            gk_out[b, j, r, d] = ga[r]
            gk_out[b, j, 6 + r, d] = gb[r]
        for r in range(3):
            gk_out[b, j, 12 + r, d] = gq[r]
