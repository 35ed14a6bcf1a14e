"""Linear solvers of the Newton step on the block-stored iteration matrix: a per-instance structured elimination
(6x6 node blocks eliminated leaves-first along the beam forest, bordered by the joint coordinates and multipliers)
and the dense LU reference (scattered from the same blocks). One thread per instance; no host round trips.

Block arrays are stored batch-last ([node, instance], [node, z, instance]) so that neighbouring threads
(instances) touch neighbouring memory on a GPU.

Structured path, with S = [[A, D], [C, Z]] (A: node blocks, Z: border), per node i in elimination order with
parent p (the neighbour eliminated later):  g_i = A_ii^-1 r_i, G_i = A_ii^-1 D_i, L_i = A_ii^-1 A_ip;
A_pp -= A_pi L_i, D_p -= A_pi G_i, r_p -= A_pi g_i, C_p -= C_i L_i, Z -= C_i G_i, r_z -= C_i g_i.
Only the structurally non-zero border columns of D_i, C_i are visited. Then Z z = r_z (dense LU, partial
pivoting) and x_i = g_i - L_i x_p - G_i z in reverse order.
"""
import warp as wp

from flexwarp.kernels.arrays import read6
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


@wp.func
def inverse6(m: mat66d):
    """Gauss-Jordan inverse with partial pivoting; returns (inverse, ok)."""
    a = m
    inv = wp.identity(n=6, dtype=wp.float64)
    ok = int(1)
    for k in range(6):
        p = int(k)
        best = wp.abs(a[k, k])
        for i in range(k + 1, 6):
            if wp.abs(a[i, k]) > best:
                best = wp.abs(a[i, k])
                p = i
        if not (best > wp.float64(0.0)) or not wp.isfinite(best):
            ok = 0
        else:
            if p != k:
                for j in range(6):
                    t = a[k, j]
                    a[k, j] = a[p, j]
                    a[p, j] = t
                    t = inv[k, j]
                    inv[k, j] = inv[p, j]
                    inv[p, j] = t
            piv = wp.float64(1.0) / a[k, k]
            for j in range(6):
                a[k, j] = a[k, j] * piv
                inv[k, j] = inv[k, j] * piv
            for i in range(6):
                if i != k:
                    f = a[i, k]
                    if f != wp.float64(0.0):
                        for j in range(6):
                            a[i, j] = a[i, j] - f * a[k, j]
                            inv[i, j] = inv[i, j] - f * inv[k, j]
    return inv, ok


@wp.kernel
def structured_solve(
    # Model (elimination plan, host-computed once):
    elim_order: wp.array(dtype=int),
    elim_parent: wp.array(dtype=int),
    elim_ip: wp.array(dtype=int),
    elim_pi: wp.array(dtype=int),
    elim_ncols: wp.array(dtype=int),
    elim_cols: wp.array2d(dtype=int),
    n_node: int,
    nz: int,
    # Data in:
    active_in: wp.array(dtype=int),
    resid_in: wp.array2d(dtype=wp.float64),
    # Data in/out (destroyed):
    diag_io: wp.array2d(dtype=mat66d),
    offd_in: wp.array2d(dtype=mat66d),
    cpl_col_io: wp.array3d(dtype=vec6d),
    cpl_row_io: wp.array3d(dtype=vec6d),
    border_io: wp.array3d(dtype=wp.float64),
    # Scratch:
    lmat: wp.array2d(dtype=mat66d),
    gvec: wp.array2d(dtype=vec6d),
    gmat: wp.array3d(dtype=vec6d),
    # Data out:
    sol_out: wp.array2d(dtype=wp.float64),
    status_out: wp.array(dtype=int),
):
    b = wp.tid()
    if active_in[b] == 0:
        return
    c0 = 6 * n_node
    for z in range(nz):
        sol_out[b, c0 + z] = -resid_in[b, c0 + z]
    # rhs of the nodes lives in gvec until eliminated
    for n0 in range(n_node):
        gvec[n0, b] = -read6(resid_in, b, 6 * n0)
    for k in range(n_node):
        i = elim_order[k]
        p = elim_parent[i]
        ainv, ok = inverse6(diag_io[i, b])
        if ok == 0:
            status_out[b] = wp.static(Status.SINGULAR.value)
            return
        g = ainv * gvec[i, b]
        gvec[i, b] = g
        ncol = elim_ncols[i]  # border columns that can be non-zero in D_i, C_i (structural, host-computed)
        for zi in range(ncol):
            z = elim_cols[i, zi]
            gmat[i, z, b] = ainv * cpl_col_io[i, z, b]
        if p >= 0:
            a_ip = offd_in[elim_ip[i], b]
            a_pi = offd_in[elim_pi[i], b]
            li = ainv * a_ip
            lmat[i, b] = li
            diag_io[p, b] = diag_io[p, b] - a_pi * li
            gvec[p, b] = gvec[p, b] - a_pi * g
            lt = wp.transpose(li)
            for zi in range(ncol):
                z = elim_cols[i, zi]
                cpl_col_io[p, z, b] = cpl_col_io[p, z, b] - a_pi * gmat[i, z, b]
                cpl_row_io[p, z, b] = cpl_row_io[p, z, b] - lt * cpl_row_io[i, z, b]
        for zi1 in range(ncol):
            z1 = elim_cols[i, zi1]
            crow = cpl_row_io[i, z1, b]
            sol_out[b, c0 + z1] = sol_out[b, c0 + z1] - wp.dot(crow, g)
            for zi2 in range(ncol):
                z2 = elim_cols[i, zi2]
                border_io[z1, z2, b] = border_io[z1, z2, b] - wp.dot(crow, gmat[i, z2, b])
    if nz > 0:
        if lu_solve(border_io, sol_out, b, nz, c0) == 0:
            status_out[b] = wp.static(Status.SINGULAR.value)
            return
    for kk in range(n_node):
        ni = elim_order[n_node - 1 - kk]
        np_ = elim_parent[ni]
        x = gvec[ni, b]
        if np_ >= 0:
            x = x - lmat[ni, b] * read6(sol_out, b, 6 * np_)
        for zk in range(elim_ncols[ni]):
            zb = elim_cols[ni, zk]
            x = x - gmat[ni, zb, b] * sol_out[b, c0 + zb]
        for c in range(6):
            sol_out[b, 6 * ni + c] = x[c]


# ---- issue 16: variants of the structured solve (register-resident 6x6 inverses; selected by
# SolverOptions.linear_solver, the default "structured" above stays as it was) ----
PIVOT_RATIO = wp.constant(wp.float64(0.1))  # inverse6_nopivot: a pivot below 0.1 x its column's largest entry


@wp.func
def _swap_rows(a: mat66d, k: int, i: int):
    for j in range(6):
        t = a[k, j]
        a[k, j] = a[i, j]
        a[i, j] = t
    return a


@wp.func
def inverse6_swap(m: mat66d):
    """inverse6 with the partial pivot brought up by conditional exchanges of rows k and i as the column is
    scanned: the same pivot as inverse6 and so the same values, except where two rows below the diagonal tie for
    the largest |a_ik| (the exchanges leave the rows in another order, so the first largest can be another row;
    the inverse then differs at round-off); every index is a compile-time constant once the loops are unrolled, so
    that both matrices can stay in registers on a GPU (a swap with a runtime row index forces them into local
    memory); returns (inverse, ok)."""
    a = m
    inv = wp.identity(n=6, dtype=wp.float64)
    ok = int(1)
    for k in range(6):
        for i in range(6):
            if i > k:
                if wp.abs(a[i, k]) > wp.abs(a[k, k]):
                    a = _swap_rows(a, k, i)
                    inv = _swap_rows(inv, k, i)
        best = wp.abs(a[k, k])
        if not (best > wp.float64(0.0)) or not wp.isfinite(best):
            ok = 0
        else:
            piv = wp.float64(1.0) / a[k, k]
            for j in range(6):
                a[k, j] = a[k, j] * piv
                inv[k, j] = inv[k, j] * piv
            for i in range(6):
                if i != k:
                    f = a[i, k]
                    if f != wp.float64(0.0):
                        for j in range(6):
                            a[i, j] = a[i, j] - f * a[k, j]
                            inv[i, j] = inv[i, j] - f * inv[k, j]
    return inv, ok


@wp.func
def inverse6_nopivot(m: mat66d):
    """Gauss-Jordan inverse without row exchanges, unrolled (compile-time indices; the columns of the
    eliminated part are not carried); where a pivot is not finite or below PIVOT_RATIO times the largest entry
    left in its column (threshold pivoting), falls back to inverse6_swap (which also reports a singular block);
    returns (inverse, ok)."""
    a = m
    good = int(1)
    for k in range(6):
        best = wp.abs(a[k, k])
        big = best
        for i in range(6):
            if i > k:
                big = wp.max(big, wp.abs(a[i, k]))
        if not (best > PIVOT_RATIO * big) or not wp.isfinite(big):
            good = 0
        else:
            # in place: column k of a becomes column k of the inverse (a[k, k] = 1 / pivot, a[i, k] = -f / pivot)
            piv = wp.float64(1.0) / a[k, k]
            for j in range(6):
                if j != k:
                    a[k, j] = a[k, j] * piv
            for i in range(6):
                if i != k:
                    f = a[i, k]
                    for j in range(6):
                        if j != k:
                            a[i, j] = a[i, j] - f * a[k, j]
                    a[i, k] = -f * piv
            a[k, k] = piv
    if good == 0:
        return inverse6_swap(m)
    return a, int(1)


@wp.func
def eliminate_node(
    ainv: mat66d, i: int, p: int, ip: int, pi: int, ncol: int, elim_cols: wp.array2d(dtype=int), c0: int, b: int,
    diag_io: wp.array2d(dtype=mat66d), offd_in: wp.array2d(dtype=mat66d), cpl_col_io: wp.array3d(dtype=vec6d),
    cpl_row_io: wp.array3d(dtype=vec6d), border_io: wp.array3d(dtype=wp.float64), lmat: wp.array2d(dtype=mat66d),
    gvec: wp.array2d(dtype=vec6d), gmat: wp.array3d(dtype=vec6d), sol_out: wp.array2d(dtype=wp.float64),
):
    """One node of structured_solve's elimination with A_ii^-1 given (same algebra, module docstring); the
    update of A_pp is done column by column so that A_pi, L_i and A_pp are never all live as 6x6 temporaries."""
    g = ainv * gvec[i, b]
    gvec[i, b] = g
    for zi in range(ncol):
        z = elim_cols[i, zi]
        gmat[i, z, b] = ainv * cpl_col_io[i, z, b]
    if p >= 0:
        li = ainv * offd_in[ip, b]
        lmat[i, b] = li
        a_pi = offd_in[pi, b]
        dp = diag_io[p, b]
        diag_io[p, b] = dp - a_pi * li
        gvec[p, b] = gvec[p, b] - a_pi * g
        for zi in range(ncol):
            z = elim_cols[i, zi]
            cpl_col_io[p, z, b] = cpl_col_io[p, z, b] - a_pi * gmat[i, z, b]
            cpl_row_io[p, z, b] = cpl_row_io[p, z, b] - wp.transpose(li) * cpl_row_io[i, z, b]
    for zi1 in range(ncol):
        z1 = elim_cols[i, zi1]
        crow = cpl_row_io[i, z1, b]
        sol_out[b, c0 + z1] = sol_out[b, c0 + z1] - wp.dot(crow, g)
        for zi2 in range(ncol):
            z2 = elim_cols[i, zi2]
            border_io[z1, z2, b] = border_io[z1, z2, b] - wp.dot(crow, gmat[i, z2, b])


@wp.func
def eliminate_node_cols(
    ainv: mat66d, i: int, p: int, ip: int, pi: int, ncol: int, elim_cols: wp.array2d(dtype=int), c0: int, b: int,
    diag_io: wp.array2d(dtype=mat66d), offd_in: wp.array2d(dtype=mat66d), cpl_col_io: wp.array3d(dtype=vec6d),
    cpl_row_io: wp.array3d(dtype=vec6d), border_io: wp.array3d(dtype=wp.float64), lmat: wp.array2d(dtype=mat66d),
    gvec: wp.array2d(dtype=vec6d), gmat: wp.array3d(dtype=vec6d), sol_out: wp.array2d(dtype=wp.float64),
):
    """eliminate_node with L_i formed one column at a time (l_j = A_ii^-1 a_ip[:, j]) and used at once: column j of
    A_pp -= A_pi l_j, entry j of each C_p -= l_j . C_i, so that only A_ii^-1 stays live as a 6x6 value (A_ip, A_pi,
    A_pp and L_i are read and written in memory element by element)."""
    g = ainv * gvec[i, b]
    gvec[i, b] = g
    for zi in range(ncol):
        z = elim_cols[i, zi]
        gmat[i, z, b] = ainv * cpl_col_io[i, z, b]
    if p >= 0:
        gvec[p, b] = gvec[p, b] - offd_in[pi, b] * g
        for zi in range(ncol):
            z = elim_cols[i, zi]
            cpl_col_io[p, z, b] = cpl_col_io[p, z, b] - offd_in[pi, b] * gmat[i, z, b]
        for j in range(6):  # unrolled: compile-time element indices
            aj = vec6d(offd_in[ip, b][0, j], offd_in[ip, b][1, j], offd_in[ip, b][2, j], offd_in[ip, b][3, j],
                       offd_in[ip, b][4, j], offd_in[ip, b][5, j])
            lj = ainv * aj
            for r in range(6):
                lmat[i, b][r, j] = lj[r]
            for r in range(6):  # (A_pi l_j)[r], A_pi read from memory (cached), not held
                ur = wp.float64(0.0)
                for q in range(6):
                    ur = ur + offd_in[pi, b][r, q] * lj[q]
                diag_io[p, b][r, j] = diag_io[p, b][r, j] - ur
            for zi in range(ncol):
                z = elim_cols[i, zi]
                cpl_row_io[p, z, b][j] = cpl_row_io[p, z, b][j] - wp.dot(lj, cpl_row_io[i, z, b])
    for zi1 in range(ncol):
        z1 = elim_cols[i, zi1]
        crow = cpl_row_io[i, z1, b]
        sol_out[b, c0 + z1] = sol_out[b, c0 + z1] - wp.dot(crow, g)
        for zi2 in range(ncol):
            z2 = elim_cols[i, zi2]
            border_io[z1, z2, b] = border_io[z1, z2, b] - wp.dot(crow, gmat[i, z2, b])


@wp.func
def back_substitute(
    elim_order: wp.array(dtype=int), elim_parent: wp.array(dtype=int), elim_ncols: wp.array(dtype=int),
    elim_cols: wp.array2d(dtype=int), n_node: int, c0: int, b: int, lmat: wp.array2d(dtype=mat66d),
    gvec: wp.array2d(dtype=vec6d), gmat: wp.array3d(dtype=vec6d), sol_out: wp.array2d(dtype=wp.float64),
):
    """x_i = g_i - L_i x_p - G_i z in reverse elimination order (structured_solve's last loop)."""
    for kk in range(n_node):
        ni = elim_order[n_node - 1 - kk]
        np_ = elim_parent[ni]
        x = gvec[ni, b]
        if np_ >= 0:
            x = x - lmat[ni, b] * read6(sol_out, b, 6 * np_)
        for zk in range(elim_ncols[ni]):
            zb = elim_cols[ni, zk]
            x = x - gmat[ni, zb, b] * sol_out[b, c0 + zb]
        for c in range(6):
            sol_out[b, 6 * ni + c] = x[c]


def make_structured_solve(inverse, name: str, eliminate=eliminate_node, **kernel_options):
    """structured_solve with the 6x6 inverse `inverse` (a wp.func returning (inverse, ok)) and the node update
    `eliminate` (eliminate_node or eliminate_node_cols); kernel_options go to wp.kernel (launch_bounds,
    enable_cuda_smem_spilling, module). Same parameters as structured_solve."""

    def kernel(
        # Model (elimination plan, host-computed once):
        elim_order: wp.array(dtype=int), elim_parent: wp.array(dtype=int), elim_ip: wp.array(dtype=int),
        elim_pi: wp.array(dtype=int), elim_ncols: wp.array(dtype=int), elim_cols: wp.array2d(dtype=int),
        n_node: int, nz: int,
        # Data in:
        active_in: wp.array(dtype=int), resid_in: wp.array2d(dtype=wp.float64),
        # Data in/out (destroyed):
        diag_io: wp.array2d(dtype=mat66d), offd_in: wp.array2d(dtype=mat66d), cpl_col_io: wp.array3d(dtype=vec6d),
        cpl_row_io: wp.array3d(dtype=vec6d), border_io: wp.array3d(dtype=wp.float64),
        # Scratch:
        lmat: wp.array2d(dtype=mat66d), gvec: wp.array2d(dtype=vec6d), gmat: wp.array3d(dtype=vec6d),
        # Data out:
        sol_out: wp.array2d(dtype=wp.float64), status_out: wp.array(dtype=int),
    ):
        b = wp.tid()
        if active_in[b] == 0:
            return
        c0 = 6 * n_node
        for z in range(nz):
            sol_out[b, c0 + z] = -resid_in[b, c0 + z]
        for n0 in range(n_node):
            gvec[n0, b] = -read6(resid_in, b, 6 * n0)
        for k in range(n_node):
            i = elim_order[k]
            ainv, ok = inverse(diag_io[i, b])
            if ok == 0:
                status_out[b] = wp.static(Status.SINGULAR.value)
                return
            eliminate(ainv, i, elim_parent[i], elim_ip[i], elim_pi[i], elim_ncols[i], elim_cols, c0, b, diag_io,
                           offd_in, cpl_col_io, cpl_row_io, border_io, lmat, gvec, gmat, sol_out)
        if nz > 0:
            if lu_solve(border_io, sol_out, b, nz, c0) == 0:
                status_out[b] = wp.static(Status.SINGULAR.value)
                return
        back_substitute(elim_order, elim_parent, elim_ncols, elim_cols, n_node, c0, b, lmat, gvec, gmat, sol_out)

    kernel_options.setdefault("module", VARIANT_MODULE)
    k = wp.kernel(kernel, name=name, enable_backward=False, **kernel_options)
    wp.set_module_options({"enable_backward": False}, module=k.module)  # no adjoints of the functions either
    return k


VARIANT_MODULE = __name__ + "_variants"  # apart: the default path does not compile (or wait for) the variants


SMEM_BLOCK = 128  # threads per block of the shared-memory-spilling variant (its launch bound)
STRUCTURED_VARIANTS = {
    "structured_pivot": (make_structured_solve(inverse6, "structured_solve_pivot"), 256),
    "structured_swap": (make_structured_solve(inverse6_swap, "structured_solve_swap"), 256),
    "structured_nopivot": (make_structured_solve(inverse6_nopivot, "structured_solve_nopivot"), 256),
    "structured_nopivot_cols": (make_structured_solve(inverse6_nopivot, "structured_solve_nopivot_cols",
                                                      eliminate=eliminate_node_cols), 256),
    "structured_swap_cols": (make_structured_solve(inverse6_swap, "structured_solve_swap_cols",
                                                   eliminate=eliminate_node_cols), 256),
    # column-wise update, at most 128 registers (4 blocks of 128 threads per SM: 4x the occupancy), spills to
    # shared memory where the CUDA toolkit can (a module of its own: a launch at another block size compiles its
    # whole module again)
    "structured_nopivot_cols_lb4": (make_structured_solve(inverse6_nopivot, "structured_solve_nopivot_cols_lb4",
                                                          eliminate=eliminate_node_cols, module="unique",
                                                          launch_bounds=(SMEM_BLOCK, 4),
                                                          enable_cuda_smem_spilling=True), SMEM_BLOCK),
    # column-wise update, at most 168 registers (3 blocks of 128 threads per SM)
    "structured_nopivot_cols_lb3": (make_structured_solve(inverse6_nopivot, "structured_solve_nopivot_cols_lb3",
                                                          eliminate=eliminate_node_cols, module="unique",
                                                          launch_bounds=(SMEM_BLOCK, 3)), SMEM_BLOCK),
}
"""linear_solver name -> (kernel, threads per block): "structured_pivot" is the default's algebra split into
functions (the reference of the split), the others change the 6x6 inverse (and the register budget)."""
