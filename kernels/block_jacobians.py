"""Kernels of the step Jacobians in block storage (flexwarp.derivatives.structured; docs/derivatives_adjoint.md §7):
the exact iteration matrix J_w = (K + K_g) T + gamma' s C + beta' s M (multiplier columns from K) and E_cfg = K + K_g
from the assembled blocks, the joints' K_g added in place (their node-node blocks into the offd slots of virtual
elements, so that the elimination stays over a forest), block products A x and A^T x with masks, and the
structured elimination of kernels.linear_solvers with k right-hand sides, for A or A^T (the transposed blocks are
read in place: diag^T, offd pairs swapped and transposed, cpl_col <-> cpl_row, border^T). One thread per instance.

Block arrays are indexed batch-last like the Workspace's; vectors (B, n, k) are batch-first."""
import warp as wp

from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False})


@wp.func
def gk_block(gk: wp.array4d(dtype=wp.float64), b: int, j: int, r0: int, c0: int, s: wp.float64):
    m = mat66d()
    for r in range(6):
        for c in range(6):
            m[r, c] = s * gk[b, j, r0 + r, c0 + c]
    return m


@wp.func
def add_joint_gk(j: int, b: int, na: int, nb: int, q0: int, nq: int, slot_ab: int, slot_ba: int,
                 gk: wp.array4d(dtype=wp.float64), s: wp.float64,
                 ediag: wp.array2d(dtype=mat66d), eoffd: wp.array2d(dtype=mat66d), ecol: wp.array3d(dtype=vec6d),
                 erow: wp.array3d(dtype=vec6d), ebord: wp.array3d(dtype=wp.float64)):
    """s K_g of joint j: local blocks (A: 0-5, B: 6-11, q: 12..) added to E_cfg."""
    for xr in range(2):
        nr = na
        if xr == 1:
            nr = nb
        if nr >= 0:
            for yc in range(2):
                ncn = na
                if yc == 1:
                    ncn = nb
                if ncn >= 0:
                    g = gk_block(gk, b, j, 6 * xr, 6 * yc, s)
                    if nr == ncn:
                        ediag[nr, b] = ediag[nr, b] + g
                    else:
                        slot = slot_ab
                        if xr == 1:
                            slot = slot_ba
                        eoffd[slot, b] = eoffd[slot, b] + g
            if q0 >= 0:
                for k in range(nq):
                    col = vec6d()
                    row = vec6d()
                    for r in range(6):
                        col[r] = s * gk[b, j, 6 * xr + r, 12 + k]
                        row[r] = s * gk[b, j, 12 + k, 6 * xr + r]
                    ecol[nr, q0 + k, b] = ecol[nr, q0 + k, b] + col
                    erow[nr, q0 + k, b] = erow[nr, q0 + k, b] + row
    if q0 >= 0:
        for k in range(nq):
            for k2 in range(nq):
                ebord[q0 + k, q0 + k2, b] = ebord[q0 + k, q0 + k2, b] + s * gk[b, j, 12 + k, 12 + k2]


@wp.kernel
def jw_blocks(
    # Model:
    elem_node: wp.array2d(dtype=int),
    n_node: int,
    n_elem: int,
    n_aug: int,
    nz: int,
    njc: int,
    joint_a: wp.array(dtype=int),
    joint_b: wp.array(dtype=int),
    joint_q0: wp.array(dtype=int),
    joint_nq: wp.array(dtype=int),
    joint_slot: wp.array2d(dtype=int),
    n_joint: int,
    # Data in:
    kdiag: wp.array2d(dtype=mat66d), koffd: wp.array2d(dtype=mat66d), kcol: wp.array3d(dtype=vec6d),
    krow: wp.array3d(dtype=vec6d), kbord: wp.array3d(dtype=wp.float64),
    cdiag: wp.array2d(dtype=mat66d), coffd: wp.array2d(dtype=mat66d), ccol: wp.array3d(dtype=vec6d),
    crow: wp.array3d(dtype=vec6d), cbord: wp.array3d(dtype=wp.float64),
    mdiag: wp.array2d(dtype=mat66d), moffd: wp.array2d(dtype=mat66d), mcol: wp.array3d(dtype=vec6d),
    mrow: wp.array3d(dtype=vec6d), mbord: wp.array3d(dtype=wp.float64),
    tan_in: wp.array2d(dtype=mat66d),
    gk_in: wp.array4d(dtype=wp.float64),
    gp: wp.float64,
    bp: wp.float64,
    s: wp.float64,
    # Data out:
    jdiag: wp.array2d(dtype=mat66d), joffd: wp.array2d(dtype=mat66d), jcol: wp.array3d(dtype=vec6d),
    jrow: wp.array3d(dtype=vec6d), jbord: wp.array3d(dtype=wp.float64),
    ediag: wp.array2d(dtype=mat66d), eoffd: wp.array2d(dtype=mat66d), ecol: wp.array3d(dtype=vec6d),
    erow: wp.array3d(dtype=vec6d), ebord: wp.array3d(dtype=wp.float64),
):
    """dim = batch: J_w and E_cfg blocks (module docstring); joint_slot[j] = offd slots (A rows B cols, B rows A
    cols) of the joint's node pair, joint_q0 its first passive border column (-1: none)."""
    b = wp.tid()
    # E_cfg = K + s K_g
    for i in range(n_node):
        ediag[i, b] = kdiag[i, b]
        for z in range(nz):
            ecol[i, z, b] = kcol[i, z, b]
            erow[i, z, b] = krow[i, z, b]
    for e in range(n_aug):
        if e < n_elem:
            eoffd[2 * e, b] = koffd[2 * e, b]
            eoffd[2 * e + 1, b] = koffd[2 * e + 1, b]
        else:
            eoffd[2 * e, b] = mat66d()
            eoffd[2 * e + 1, b] = mat66d()
    for z1 in range(nz):
        for z2 in range(nz):
            ebord[z1, z2, b] = kbord[z1, z2, b]
    for j in range(n_joint):
        add_joint_gk(j, b, joint_a[j], joint_b[j], joint_q0[j], joint_nq[j], joint_slot[j, 0], joint_slot[j, 1],
                     gk_in, s, ediag, eoffd, ecol, erow, ebord)
    # J_w = E_cfg T (node columns) + (gamma' s C + beta' s M) (dynamic rows x configuration columns)
    for i in range(n_node):
        jdiag[i, b] = ediag[i, b] * tan_in[b, i] + (gp * cdiag[i, b] + bp * mdiag[i, b])
        for z in range(nz):
            jcol[i, z, b] = ecol[i, z, b]
            jrow[i, z, b] = wp.transpose(tan_in[b, i]) * erow[i, z, b]
            if z < njc:
                jcol[i, z, b] = jcol[i, z, b] + (gp * ccol[i, z, b] + bp * mcol[i, z, b])
                jrow[i, z, b] = jrow[i, z, b] + (gp * crow[i, z, b] + bp * mrow[i, z, b])
    for e in range(n_aug):
        na = elem_node[e, 0]
        nb = elem_node[e, 1]
        joffd[2 * e, b] = eoffd[2 * e, b] * tan_in[b, nb]
        joffd[2 * e + 1, b] = eoffd[2 * e + 1, b] * tan_in[b, na]
        if e < n_elem:
            joffd[2 * e, b] = joffd[2 * e, b] + (gp * coffd[2 * e, b] + bp * moffd[2 * e, b])
            joffd[2 * e + 1, b] = joffd[2 * e + 1, b] + (gp * coffd[2 * e + 1, b] + bp * moffd[2 * e + 1, b])
    for z1 in range(nz):
        for z2 in range(nz):
            jbord[z1, z2, b] = ebord[z1, z2, b]
            if z1 < njc and z2 < njc:
                jbord[z1, z2, b] = jbord[z1, z2, b] + (gp * cbord[z1, z2, b] + bp * mbord[z1, z2, b])


@wp.func
def read_x6(x: wp.array3d(dtype=wp.float64), b: int, i0: int, c: int):
    return vec6d(x[b, i0, c], x[b, i0 + 1, c], x[b, i0 + 2, c], x[b, i0 + 3, c], x[b, i0 + 4, c], x[b, i0 + 5, c])


@wp.func
def add_x6(y: wp.array3d(dtype=wp.float64), b: int, i0: int, c: int, v: vec6d):
    for r in range(6):
        y[b, i0 + r, c] = y[b, i0 + r, c] + v[r]


@wp.func
def matvec_col(elem_node: wp.array2d(dtype=int), n_node: int, n_aug: int, nz: int, njc: int, transpose: int,
               col_cfg: int, row_dyn: int, diag: wp.array2d(dtype=mat66d), offd: wp.array2d(dtype=mat66d),
               cpl_col: wp.array3d(dtype=vec6d), cpl_row: wp.array3d(dtype=vec6d),
               border: wp.array3d(dtype=wp.float64), x_in: wp.array3d(dtype=wp.float64),
               y_out: wp.array3d(dtype=wp.float64), b: int, c: int):
    """y[b, :, c] += A x[b, :, c] (block_matvec)."""
    c0 = 6 * n_node
    for i in range(n_node):
        d = diag[i, b]
        if transpose == 1:
            d = wp.transpose(d)
        add_x6(y_out, b, 6 * i, c, d * read_x6(x_in, b, 6 * i, c))
    for e in range(n_aug):
        na = elem_node[e, 0]
        nb = elem_node[e, 1]
        if transpose == 0:
            add_x6(y_out, b, 6 * na, c, offd[2 * e, b] * read_x6(x_in, b, 6 * nb, c))
            add_x6(y_out, b, 6 * nb, c, offd[2 * e + 1, b] * read_x6(x_in, b, 6 * na, c))
        else:
            add_x6(y_out, b, 6 * nb, c, wp.transpose(offd[2 * e, b]) * read_x6(x_in, b, 6 * na, c))
            add_x6(y_out, b, 6 * na, c, wp.transpose(offd[2 * e + 1, b]) * read_x6(x_in, b, 6 * nb, c))
    for i in range(n_node):
        xi = read_x6(x_in, b, 6 * i, c)
        for z in range(nz):
            cc = cpl_col[i, z, b]
            cr = cpl_row[i, z, b]
            if transpose == 1:
                cc = cpl_row[i, z, b]
                cr = cpl_col[i, z, b]
            if col_cfg == 0 or z < njc:
                add_x6(y_out, b, 6 * i, c, cc * x_in[b, c0 + z, c])
            if row_dyn == 0 or z < njc:
                y_out[b, c0 + z, c] = y_out[b, c0 + z, c] + wp.dot(cr, xi)
    for z1 in range(nz):
        if row_dyn == 0 or z1 < njc:
            acc = wp.float64(0.0)
            for z2 in range(nz):
                if col_cfg == 0 or z2 < njc:
                    a = border[z1, z2, b]
                    if transpose == 1:
                        a = border[z2, z1, b]
                    acc = acc + a * x_in[b, c0 + z2, c]
            y_out[b, c0 + z1, c] = y_out[b, c0 + z1, c] + acc


@wp.kernel
def block_matvec(
    # Model:
    elem_node: wp.array2d(dtype=int),
    n_node: int,
    n_aug: int,
    nz: int,
    njc: int,
    transpose: int,
    col_cfg: int,
    row_dyn: int,
    # Data in:
    diag: wp.array2d(dtype=mat66d), offd: wp.array2d(dtype=mat66d), cpl_col: wp.array3d(dtype=vec6d),
    cpl_row: wp.array3d(dtype=vec6d), border: wp.array3d(dtype=wp.float64),
    x_in: wp.array3d(dtype=wp.float64),
    # Data out (accumulated):
    y_out: wp.array3d(dtype=wp.float64),
):
    """dim = (batch, k): y += A x (transpose = 1: A^T x) for the block matrix A; col_cfg: the border entries
    z >= njc of x (multipliers) read as 0; row_dyn: the border rows z >= njc of y left alone."""
    b, c = wp.tid()
    matvec_col(elem_node, n_node, n_aug, nz, njc, transpose, col_cfg, row_dyn, diag, offd, cpl_col, cpl_row, border,
               x_in, y_out, b, c)
