"""The dense reference path of the Newton solve: the block-stored iteration matrix scattered to a dense (n, n, batch)
matrix, and its LU solve with partial pivoting per instance (one thread each). lu_solve is also the border solve of
the structured elimination (kernels.linear_solvers). A module of its own, so that a run on the structured path
does not compile the dense kernels (cold start, bench/cold_start.py)."""
import warp as wp

from flexwarp.kernels.codes import Status
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False})


@wp.kernel
def scatter_dense(
    # Model:
    elem_node: wp.array2d(dtype=int),
    n_node: int,
    n_elem: int,
    nz: int,
    # Data in:
    active_in: wp.array(dtype=int),
    diag_in: wp.array2d(dtype=mat66d),
    offd_in: wp.array2d(dtype=mat66d),
    cpl_col_in: wp.array3d(dtype=vec6d),
    cpl_row_in: wp.array3d(dtype=vec6d),
    border_in: wp.array3d(dtype=wp.float64),
    # Data out:
    mat_out: wp.array3d(dtype=wp.float64),
):
    """dim = (batch, n): writes row block i of the dense matrix (reference path and tests); nz = n - 6 nn (the
    border arrays are padded to at least 1)."""
    b, i = wp.tid()
    if active_in[b] == 0:
        return
    n = mat_out.shape[1]
    for j in range(n):
        mat_out[b, i, j] = wp.float64(0.0)
    c0 = 6 * n_node
    if i < c0:
        node = i / 6
        r = i - 6 * node
        d = diag_in[node, b]
        for c in range(6):
            mat_out[b, i, 6 * node + c] = d[r, c]
        for e in range(n_elem):
            na = elem_node[e, 0]
            nb = elem_node[e, 1]
            if na == node:
                m = offd_in[2 * e, b]
                for c in range(6):
                    mat_out[b, i, 6 * nb + c] = mat_out[b, i, 6 * nb + c] + m[r, c]
            if nb == node:
                m = offd_in[2 * e + 1, b]
                for c in range(6):
                    mat_out[b, i, 6 * na + c] = mat_out[b, i, 6 * na + c] + m[r, c]
        for z in range(nz):
            mat_out[b, i, c0 + z] = cpl_col_in[node, z, b][r]
    else:
        z = i - c0
        for node in range(n_node):
            v = cpl_row_in[node, z, b]
            for c in range(6):
                mat_out[b, i, 6 * node + c] = v[c]
        for zz in range(nz):
            mat_out[b, i, c0 + zz] = border_in[z, zz, b]


@wp.func
def lu_solve(a: wp.array3d(dtype=wp.float64), x: wp.array2d(dtype=wp.float64), b: int, n: int, x0: int):
    """Solves a[:, :, b] y = x[b, x0:x0+n] in place by LU with partial pivoting (destroys a[:, :, b]); a is indexed
    batch-last. Returns 0 if singular."""
    for k in range(n):
        p = int(k)
        best = wp.abs(a[k, k, b])
        for i in range(k + 1, n):
            v = wp.abs(a[i, k, b])
            if v > best:
                best = v
                p = i
        if not (best > wp.float64(0.0)) or not wp.isfinite(best):
            return 0
        if p != k:
            for j in range(n):
                tmp = a[k, j, b]
                a[k, j, b] = a[p, j, b]
                a[p, j, b] = tmp
            tmp = x[b, x0 + k]
            x[b, x0 + k] = x[b, x0 + p]
            x[b, x0 + p] = tmp
        piv = a[k, k, b]
        for i in range(k + 1, n):
            f = a[i, k, b] / piv
            if f != wp.float64(0.0):
                for j in range(k + 1, n):
                    a[i, j, b] = a[i, j, b] - f * a[k, j, b]
                x[b, x0 + i] = x[b, x0 + i] - f * x[b, x0 + k]
    for ii in range(n):
        i = n - 1 - ii
        s = x[b, x0 + i]
        for j in range(i + 1, n):
            s = s - a[i, j, b] * x[b, x0 + j]
        x[b, x0 + i] = s / a[i, i, b]
    return 1


@wp.kernel
def dense_solve(
    # Data in:
    active_in: wp.array(dtype=int),
    resid_in: wp.array2d(dtype=wp.float64),
    # Data in/out (destroyed):
    mat_io: wp.array3d(dtype=wp.float64),
    # Data out:
    sol_out: wp.array2d(dtype=wp.float64),
    status_out: wp.array(dtype=int),
):
    """Reference path: mat x = -resid by dense LU per instance (mat_io indexed batch-last, [i, j, b])."""
    b = wp.tid()
    if active_in[b] == 0:
        return
    n = mat_io.shape[0]
    for i in range(n):
        sol_out[b, i] = -resid_in[b, i]
    if lu_solve(mat_io, sol_out, b, n, 0) == 0:
        status_out[b] = wp.static(Status.SINGULAR.value)
