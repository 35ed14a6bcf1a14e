"""Structured elimination of kernels.linear_solvers (leaves first along the beam forest, dense bordered LU, back
substitution) split into a factorisation (structured_factor, once per matrix and direction) and solves with k
right-hand sides (structured_solve_factored, one thread per instance and right-hand side), for the matrix or its
transpose, without destroying the blocks (the factors go to their own arrays). The transposed blocks are read in
place: diag^T; A^T_ip = (A_pi)^T from the swapped offd slot; cpl_col <-> cpl_row; border^T. Used by the step
derivatives (flexwarp.derivatives.block_ops); the border columns each node can fill come from the same plan."""
import warp as wp

from flexwarp.kernels.block_jacobians import matvec_col
from flexwarp.kernels.codes import Status
from flexwarp.kernels.lie import mat66d, vec6d
from flexwarp.kernels.linear_solvers import inverse6_swap

wp.set_module_options({"enable_backward": False})


@wp.func
def read_x6(x: wp.array3d(dtype=wp.float64), b: int, i0: int, c: int):
    return vec6d(x[b, i0, c], x[b, i0 + 1, c], x[b, i0 + 2, c], x[b, i0 + 3, c], x[b, i0 + 4, c], x[b, i0 + 5, c])


@wp.func
def border_factor(a: wp.array3d(dtype=wp.float64), piv: wp.array2d(dtype=int), b: int, n: int):
    """In-place LU with partial pivoting of a[:, :, b]: piv[k, b] = the row swapped with k; 0 if singular."""
    for k in range(n):
        p = int(k)
        best = wp.abs(a[k, k, b])
        for i in range(k + 1, n):
            if wp.abs(a[i, k, b]) > best:
                best = wp.abs(a[i, k, b])
                p = i
        piv[k, b] = p
        if not (best > wp.float64(0.0)) or not wp.isfinite(best):
            return 0
        if p != k:
            for j in range(n):
                t = a[k, j, b]
                a[k, j, b] = a[p, j, b]
                a[p, j, b] = t
        for i in range(k + 1, n):
            f = a[i, k, b] / a[k, k, b]
            a[i, k, b] = f
            if f != wp.float64(0.0):
                for j in range(k + 1, n):
                    a[i, j, b] = a[i, j, b] - f * a[k, j, b]
    return 1


@wp.kernel
def structured_factor(
    # Model (elimination plan):
    elim_order: wp.array(dtype=int),
    elim_parent: wp.array(dtype=int),
    elim_ip: wp.array(dtype=int),
    elim_pi: wp.array(dtype=int),
    elim_ncols: wp.array(dtype=int),
    elim_cols: wp.array2d(dtype=int),
    n_node: int,
    nz: int,
    transpose: int,
    # Data in:
    diag: wp.array2d(dtype=mat66d), offd: wp.array2d(dtype=mat66d), cpl_col: wp.array3d(dtype=vec6d),
    cpl_row: wp.array3d(dtype=vec6d), border: wp.array3d(dtype=wp.float64),
    # Data out (the factors):
    dg: wp.array2d(dtype=mat66d), cc: wp.array3d(dtype=vec6d), cr: wp.array3d(dtype=vec6d),
    bd: wp.array3d(dtype=wp.float64), lmat: wp.array2d(dtype=mat66d), gm: wp.array3d(dtype=vec6d),
    piv: wp.array2d(dtype=int), apis: wp.array2d(dtype=mat66d),
    status_out: wp.array(dtype=int),
):
    """dim = batch: the elimination of structured_solve_multi without right-hand sides: dg[i] = A_ii^-1 (after
    the updates), lmat, gm, the updated row couplings cr, A_pi (apis) and the border's LU with row pivots piv."""
    b = wp.tid()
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
    for z1 in range(nz):
        for z2 in range(nz):
            if transpose == 1:
                bd[z1, z2, b] = border[z2, z1, b]
            else:
                bd[z1, z2, b] = border[z1, z2, b]
    for k in range(n_node):
        i = elim_order[k]
        p = elim_parent[i]
        ainv, ok = inverse6_swap(dg[i, b])  # inverse6 at compile-time indices (same values but in pivot ties)
        if ok == 0:
            status_out[b] = wp.static(Status.SINGULAR.value)
            return
        dg[i, b] = ainv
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
            apis[i, b] = a_pi
            li = ainv * a_ip
            lmat[i, b] = li
            dg[p, b] = dg[p, b] - a_pi * li
            lt = wp.transpose(li)
            for zi in range(ncol):
                z = elim_cols[i, zi]
                cc[p, z, b] = cc[p, z, b] - a_pi * gm[i, z, b]
                cr[p, z, b] = cr[p, z, b] - lt * cr[i, z, b]
        for zi1 in range(ncol):
            z1 = elim_cols[i, zi1]
            crow = cr[i, z1, b]
            for zi2 in range(ncol):
                z2 = elim_cols[i, zi2]
                bd[z1, z2, b] = bd[z1, z2, b] - wp.dot(crow, gm[i, z2, b])
    if nz > 0:
        if border_factor(bd, piv, b, nz) == 0:
            status_out[b] = wp.static(Status.SINGULAR.value)


@wp.func
def solve_col(elim_order: wp.array(dtype=int), elim_parent: wp.array(dtype=int), elim_ncols: wp.array(dtype=int),
              elim_cols: wp.array2d(dtype=int), n_node: int, nz: int,
              dg: wp.array2d(dtype=mat66d), cr: wp.array3d(dtype=vec6d), bd: wp.array3d(dtype=wp.float64),
              lmat: wp.array2d(dtype=mat66d), gm: wp.array3d(dtype=vec6d), piv: wp.array2d(dtype=int),
              apis: wp.array2d(dtype=mat66d), rhs_in: wp.array3d(dtype=wp.float64), gv: wp.array3d(dtype=vec6d),
              sol_out: wp.array3d(dtype=wp.float64), b: int, r: int):
    """sol[b, :, r] = A^-1 rhs[b, :, r] (or A^-T) with the factors of structured_factor."""
    c0 = 6 * n_node
    for i in range(n_node):
        gv[i, r, b] = read_x6(rhs_in, b, 6 * i, r)
    for z in range(nz):
        sol_out[b, c0 + z, r] = rhs_in[b, c0 + z, r]
    for k in range(n_node):
        i = elim_order[k]
        p = elim_parent[i]
        g = dg[i, b] * gv[i, r, b]
        gv[i, r, b] = g
        if p >= 0:
            gv[p, r, b] = gv[p, r, b] - apis[i, b] * g
        for zi in range(elim_ncols[i]):
            z = elim_cols[i, zi]
            sol_out[b, c0 + z, r] = sol_out[b, c0 + z, r] - wp.dot(cr[i, z, b], g)
    for k in range(nz):  # P x (rows swapped in the factor's order), then L y = P x, then U z = y
        p = piv[k, b]
        if p != k:
            t = sol_out[b, c0 + k, r]
            sol_out[b, c0 + k, r] = sol_out[b, c0 + p, r]
            sol_out[b, c0 + p, r] = t
    for k in range(nz):
        for i in range(k + 1, nz):
            sol_out[b, c0 + i, r] = sol_out[b, c0 + i, r] - bd[i, k, b] * sol_out[b, c0 + k, r]
    for kk in range(nz):
        k = nz - 1 - kk
        acc = sol_out[b, c0 + k, r]
        for j in range(k + 1, nz):
            acc = acc - bd[k, j, b] * sol_out[b, c0 + j, r]
        sol_out[b, c0 + k, r] = acc / bd[k, k, b]
    for kk in range(n_node):
        ni = elim_order[n_node - 1 - kk]
        np_ = elim_parent[ni]
        x = gv[ni, r, b]
        if np_ >= 0:
            x = x - lmat[ni, b] * read_x6(sol_out, b, 6 * np_, r)
        for zk in range(elim_ncols[ni]):
            zb = elim_cols[ni, zk]
            x = x - gm[ni, zb, b] * sol_out[b, c0 + zb, r]
        for c in range(6):
            sol_out[b, 6 * ni + c, r] = x[c]


@wp.kernel
def refined_solve(
    # Model (elimination plan, matrix pattern):
    elim_order: wp.array(dtype=int),
    elim_parent: wp.array(dtype=int),
    elim_ncols: wp.array(dtype=int),
    elim_cols: wp.array2d(dtype=int),
    elem_node: wp.array2d(dtype=int),
    n_node: int,
    n_aug: int,
    nz: int,
    transpose: int,
    n_refine: int,
    # Data in (structured_factor of the blocks below):
    dg: wp.array2d(dtype=mat66d), cr: wp.array3d(dtype=vec6d), bd: wp.array3d(dtype=wp.float64),
    lmat: wp.array2d(dtype=mat66d), gm: wp.array3d(dtype=vec6d), piv: wp.array2d(dtype=int),
    apis: wp.array2d(dtype=mat66d), status_in: wp.array(dtype=int),
    diag: wp.array2d(dtype=mat66d), offd: wp.array2d(dtype=mat66d), cpl_col: wp.array3d(dtype=vec6d),
    cpl_row: wp.array3d(dtype=vec6d), border: wp.array3d(dtype=wp.float64),
    rhs_in: wp.array3d(dtype=wp.float64),
    # Scratch:
    gv: wp.array3d(dtype=vec6d), res: wp.array3d(dtype=wp.float64), dx: wp.array3d(dtype=wp.float64),
    # Data out:
    sol_out: wp.array3d(dtype=wp.float64),
):
    """dim = (batch, k): sol = A^-1 rhs (transpose: A^-T rhs) by the factored elimination, then n_refine steps of
    iterative refinement sol += A^-1 (rhs - A sol) (the elimination pivots only inside the 6x6 blocks)."""
    b, r = wp.tid()
    if status_in[b] != wp.static(Status.OK.value):
        return
    n = 6 * n_node + nz
    solve_col(elim_order, elim_parent, elim_ncols, elim_cols, n_node, nz, dg, cr, bd, lmat, gm, piv, apis, rhs_in,
              gv, sol_out, b, r)
    for _it in range(n_refine):
        for i in range(n):
            res[b, i, r] = wp.float64(0.0)
        matvec_col(elem_node, n_node, n_aug, nz, 0, transpose, 0, 0, diag, offd, cpl_col, cpl_row, border,
                   sol_out, res, b, r)
        for i in range(n):
            res[b, i, r] = rhs_in[b, i, r] - res[b, i, r]
        solve_col(elim_order, elim_parent, elim_ncols, elim_cols, n_node, nz, dg, cr, bd, lmat, gm, piv, apis, res,
                  gv, dx, b, r)
        for i in range(n):
            sol_out[b, i, r] = sol_out[b, i, r] + dx[b, i, r]
