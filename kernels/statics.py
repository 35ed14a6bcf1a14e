"""Static Newton update with a step limiter (formulation Sec. 2.3 caveat) and the rows of held coordinates."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.lie import vec6d

wp.set_module_options({"enable_backward": False})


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
