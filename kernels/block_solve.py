"""Structured elimination of kernels.linear_solvers (leaves first along the beam forest, dense bordered LU, back
substitution) for k right-hand sides and for the matrix or its transpose, without destroying the blocks (they are
copied to scratch): the transposed blocks are read in place (diag^T; A^T_ip = (A_pi)^T from the swapped offd slot;
cpl_col <-> cpl_row; border^T). Used by the step derivatives (flexwarp.derivatives.structured). One thread per
instance; the border columns each node can fill come from the same elimination plan."""
import warp as wp

from flexwarp.kernels.codes import Status
from flexwarp.kernels.lie import mat66d, vec6d
from flexwarp.kernels.linear_solvers import inverse6

wp.set_module_options({"enable_backward": False})


@wp.func
def read_x6(x: wp.array3d(dtype=wp.float64), b: int, i0: int, c: int):
    return vec6d(x[b, i0, c], x[b, i0 + 1, c], x[b, i0 + 2, c], x[b, i0 + 3, c], x[b, i0 + 4, c], x[b, i0 + 5, c])


@wp.func
def border_lu(a: wp.array3d(dtype=wp.float64), x: wp.array3d(dtype=wp.float64), b: int, n: int, x0: int,
              nrhs: int):
    """Gaussian elimination with partial pivoting of a[:, :, b] (n x n, destroyed) with the right-hand sides
    x[b, x0 : x0 + n, :nrhs] (overwritten by the solution); returns 0 if singular."""
    for k in range(n):
        p = int(k)
        best = wp.abs(a[k, k, b])
        for i in range(k + 1, n):
            if wp.abs(a[i, k, b]) > best:
                best = wp.abs(a[i, k, b])
                p = i
        if not (best > wp.float64(0.0)) or not wp.isfinite(best):
            return 0
        if p != k:
            for j in range(n):
                t = a[k, j, b]
                a[k, j, b] = a[p, j, b]
                a[p, j, b] = t
            for r in range(nrhs):
                t = x[b, x0 + k, r]
                x[b, x0 + k, r] = x[b, x0 + p, r]
                x[b, x0 + p, r] = t
        piv = wp.float64(1.0) / a[k, k, b]
        for i in range(k + 1, n):
            f = a[i, k, b] * piv
            if f != wp.float64(0.0):
                for j in range(k + 1, n):
                    a[i, j, b] = a[i, j, b] - f * a[k, j, b]
                for r in range(nrhs):
                    x[b, x0 + i, r] = x[b, x0 + i, r] - f * x[b, x0 + k, r]
    for kk in range(n):
        k = n - 1 - kk
        piv = wp.float64(1.0) / a[k, k, b]
        for r in range(nrhs):
            acc = x[b, x0 + k, r]
            for j in range(k + 1, n):
                acc = acc - a[k, j, b] * x[b, x0 + j, r]
            x[b, x0 + k, r] = acc * piv
    return 1


@wp.kernel
def structured_solve_multi(
    # Model (elimination plan):
    elim_order: wp.array(dtype=int),
    elim_parent: wp.array(dtype=int),
    elim_ip: wp.array(dtype=int),
    elim_pi: wp.array(dtype=int),
    elim_ncols: wp.array(dtype=int),
    elim_cols: wp.array2d(dtype=int),
    n_node: int,
    nz: int,
    nrhs: int,
    transpose: int,
    # Data in:
    diag: wp.array2d(dtype=mat66d), offd: wp.array2d(dtype=mat66d), cpl_col: wp.array3d(dtype=vec6d),
    cpl_row: wp.array3d(dtype=vec6d), border: wp.array3d(dtype=wp.float64),
    rhs_in: wp.array3d(dtype=wp.float64),
    # Scratch:
    dg: wp.array2d(dtype=mat66d), cc: wp.array3d(dtype=vec6d), cr: wp.array3d(dtype=vec6d),
    bd: wp.array3d(dtype=wp.float64), lmat: wp.array2d(dtype=mat66d), gv: wp.array3d(dtype=vec6d),
    gm: wp.array3d(dtype=vec6d),
    # Data out:
    sol_out: wp.array3d(dtype=wp.float64),
    status_out: wp.array(dtype=int),
):
    """dim = batch: sol[b] = A^-1 rhs[b] (transpose = 1: A^-T rhs), rhs and sol (B, n, nrhs)."""
    b = wp.tid()
    c0 = 6 * n_node
    status_out[b] = wp.static(Status.OK.value)
    for i in range(n_node):
        d = diag[i, b]
        if transpose == 1:
            d = wp.transpose(d)
        dg[i, b] = d
        for z in range(nz):
            if transpose == 1:
                cc[i, z, b] = cpl_row[i, z, b]
                cr[i, z, b] = cpl_col[i, z, b]
            else:
                cc[i, z, b] = cpl_col[i, z, b]
                cr[i, z, b] = cpl_row[i, z, b]
        for r in range(nrhs):
            gv[i, r, b] = read_x6(rhs_in, b, 6 * i, r)
    for z1 in range(nz):
        for r in range(nrhs):
            sol_out[b, c0 + z1, r] = rhs_in[b, c0 + z1, r]
        for z2 in range(nz):
            if transpose == 1:
                bd[z1, z2, b] = border[z2, z1, b]
            else:
                bd[z1, z2, b] = border[z1, z2, b]
    for k in range(n_node):
        i = elim_order[k]
        p = elim_parent[i]
        ainv, ok = inverse6(dg[i, b])
        if ok == 0:
            status_out[b] = wp.static(Status.SINGULAR.value)
            return
        for r in range(nrhs):
            gv[i, r, b] = ainv * gv[i, r, b]
        ncol = elim_ncols[i]
        for zi in range(ncol):
            z = elim_cols[i, zi]
            gm[i, z, b] = ainv * cc[i, z, b]
        if p >= 0:
            a_ip = offd[elim_ip[i], b]
            a_pi = offd[elim_pi[i], b]
            if transpose == 1:
                a_ip = wp.transpose(offd[elim_pi[i], b])
                a_pi = wp.transpose(offd[elim_ip[i], b])
            li = ainv * a_ip
            lmat[i, b] = li
            dg[p, b] = dg[p, b] - a_pi * li
            for r in range(nrhs):
                gv[p, r, b] = gv[p, r, b] - a_pi * gv[i, r, b]
            lt = wp.transpose(li)
            for zi in range(ncol):
                z = elim_cols[i, zi]
                cc[p, z, b] = cc[p, z, b] - a_pi * gm[i, z, b]
                cr[p, z, b] = cr[p, z, b] - lt * cr[i, z, b]
        for zi1 in range(ncol):
            z1 = elim_cols[i, zi1]
            crow = cr[i, z1, b]
            for r in range(nrhs):
                sol_out[b, c0 + z1, r] = sol_out[b, c0 + z1, r] - wp.dot(crow, gv[i, r, b])
            for zi2 in range(ncol):
                z2 = elim_cols[i, zi2]
                bd[z1, z2, b] = bd[z1, z2, b] - wp.dot(crow, gm[i, z2, b])
    if nz > 0:
        if border_lu(bd, sol_out, b, nz, c0, nrhs) == 0:
            status_out[b] = wp.static(Status.SINGULAR.value)
            return
    for kk in range(n_node):
        ni = elim_order[n_node - 1 - kk]
        np_ = elim_parent[ni]
        for r in range(nrhs):
            x = gv[ni, r, b]
            if np_ >= 0:
                x = x - lmat[ni, b] * read_x6(sol_out, b, 6 * np_, r)
            for zk in range(elim_ncols[ni]):
                zb = elim_cols[ni, zk]
                x = x - gm[ni, zb, b] * sol_out[b, c0 + zb, r]
            for c in range(6):
                sol_out[b, 6 * ni + c, r] = x[c]
