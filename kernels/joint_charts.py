"""Re-charting of the exponential coordinates of passive planar and spherical joints past a relative rotation of
pi (formulation Sec. 4.2), applied after each committed step (CHARTED_JOINTS in kernels.codes)."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.codes import DriveKind, JointType
from flexwarp.kernels.lie import mat63d, vec6d

wp.set_module_options({"enable_backward": False})

PI = wp.constant(wp.float64(3.141592653589793))


@wp.func
def se3_tan_dir(x: vec6d, u: vec6d):
    """DT_SE3(x)[u] u, the derivative of T_SE3 along u applied to u, by a central difference (used only when a
    chart is switched; error ~1e-10 relative)."""
    nu = wp.length(u)
    if nu == wp.float64(0.0):
        return vec6d()
    e = wp.float64(1.0e-6) / nu
    return (lie.se3_tan(x + e * u) - lie.se3_tan(x - e * u)) * u / (lie.TWO * e)


@wp.kernel
def rechart_joints(
    # Model:
    joint_type: wp.array(dtype=int),
    joint_drive: wp.array(dtype=int),
    joint_coord_adr: wp.array(dtype=int),
    joint_axes: wp.array2d(dtype=mat63d),
    n_node: int,
    # Data in:
    frozen_in: wp.array(dtype=int),
    # Data in/out (state):
    q_io: wp.array2d(dtype=wp.float64),
    v_io: wp.array2d(dtype=wp.float64),
    vdot_io: wp.array2d(dtype=wp.float64),
    a_io: wp.array2d(dtype=wp.float64),
):
    """Keeps the exponential coordinates of passive planar and spherical joints on the principal chart (relative
    rotation <= pi), away from the singularity of T at 2 pi: x = A q is replaced by x' = log(exp(x)), the same
    relative motion, q' = A^T x'; rates follow from the joint twist V = T(x) A qdot = T(x') A qdot' and
    accelerations from Vdot = T(x) A qddot + DT(x)[A qdot] A qdot (also applied to the generalized-alpha
    pseudo-accelerations a). dim = (n_joint, batch)."""
    j, b = wp.tid()
    kind = joint_type[j]
    charted = kind == wp.static(JointType.SPHERICAL.value) or kind == wp.static(JointType.PLANAR.value)
    passive = joint_drive[j] == wp.static(DriveKind.PASSIVE.value)
    if not charted or not passive or frozen_in[b] != 0:
        return
    adr = joint_coord_adr[j]
    axes = joint_axes[b % joint_axes.shape[0], j]
    q = wp.vec3d(q_io[b, adr], q_io[b, adr + 1], q_io[b, adr + 2])
    x = axes * q
    if wp.length(lie.ang(x)) <= PI:
        return
    x2 = lie.se3_log(lie.se3_exp(x))
    at = wp.transpose(axes)
    t1 = lie.se3_tan(x)
    t2inv = lie.se3_tan_inv(x2)
    k0 = 6 * n_node + adr
    qd = wp.vec3d(v_io[b, k0], v_io[b, k0 + 1], v_io[b, k0 + 2])
    qd2 = at * (t2inv * (t1 * (axes * qd)))
    curv = se3_tan_dir(x, axes * qd) - se3_tan_dir(x2, axes * qd2)
    qdd = wp.vec3d(vdot_io[b, k0], vdot_io[b, k0 + 1], vdot_io[b, k0 + 2])
    qdd2 = at * (t2inv * (t1 * (axes * qdd) + curv))
    qa = wp.vec3d(a_io[b, k0], a_io[b, k0 + 1], a_io[b, k0 + 2])
    qa2 = at * (t2inv * (t1 * (axes * qa) + curv))
    q2 = at * x2
    for c in range(3):
        q_io[b, adr + c] = q2[c]
        v_io[b, k0 + c] = qd2[c]
        vdot_io[b, k0 + c] = qdd2[c]
        a_io[b, k0 + c] = qa2[c]
