"""Consistent beam inertia with a cheaper iteration-matrix tangent (issue 16 item 6; formulation Sec. 2.4 (c),
Sec. 2.5, Sec. 5.2): SolverOptions.inertia_tangent = "mass_gyro".

The residual is the one of kernels.beam_inertia_element (same 5 Gauss points, same integrands; equal to round-off),
evaluated without 6x6 matrices: with y = T^-1(d) dv, x = sig d and T* = sig T(x) T^-1(d),

    T* z = sig T(x) (T^-1(d) z),        sum_k w_k T*_k^T r_k = T^-1(d)^T sum_k w_k sig_k T(x_k)^T r_k,

so T(x) is only applied to vectors. The iteration matrix gets, in place of M(d) and the velocity tangent C_T
(inertia_tangent):
  - M(d) = int Q^T M_cs Q ds at 3 Gauss points (exact for an unbent element, d_W = 0, where the integrand is of
    degree 4 in s; ~1e-6 of max |M| at 0.7 rad between the two nodes, tests/test_inertia_tangent.py);
  - the gyroscopic part of C_T, C_g = -int Q^T G(Q v) Q ds, G = d/dv [hat(v)^T M_cs v], at the same points; the
    part from Qdot v (bilinear in ddot and v, small while the element deforms slowly) is left out;
  - no gravity tangent (weight O(beta h^2 |g| / length) against M);
both in one pass over the 3 points (m_scale M_cs - c_scale G, then Q^T (.) Q in 3x3 blocks), at the first Newton
iteration of a step only (ws.iters = 0; also the first of a retried solve) and kept for its later iterations.
C_T weighs O(h |omega|) against M in the iteration matrix (c_scale / m_scale = gamma h), and its gyroscopic part
is most of it: this quasi-Newton matrix takes the same Newton iterations as the full one on the two-link and
tumbling-beam cases (bench/RESULTS.md); converged states move within the Newton tolerance.
GeneralizedAlpha.initialize (one linear solve with M) and solve_static keep the full kernel.
"""
import numpy as np
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.consistent_inertia import GAUSS_S, GAUSS_W, tan_dir_apply, tan_dir_coefs, tuw_apply
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False, "max_unroll": 1})


@wp.func
def tw_apply(w: wp.vec3d, z: wp.vec3d, hb: wp.float64, b2: wp.float64):
    """T_W z = z - (beta/2) W x z + b2 W x (W x z) (Sec. 1.4); T_W^T z with hb -> -hb."""
    wz = wp.cross(w, z)
    return z - hb * wz + b2 * wp.cross(w, wz)


@wp.func
def tse3_apply(x: vec6d, z: vec6d, hb: wp.float64, b2: wp.float64, k3: wp.float64, k4: wp.float64):
    """T_SE3(x) z = [T_W z_U + T_UW z_W; T_W z_W]; T_SE3(x)^T z with (hb, k3) -> (-hb, -k3) and the blocks
    transposed: see tse3_t_apply."""
    u = lie.lin(x)
    w = lie.ang(x)
    zw = lie.ang(z)
    return lie.twist(tw_apply(w, lie.lin(z), hb, b2) + tuw_apply(u, w, zw, hb, b2, k3, k4), tw_apply(w, zw, hb, b2))


@wp.func
def tse3_t_apply(x: vec6d, z: vec6d, hb: wp.float64, b2: wp.float64, k3: wp.float64, k4: wp.float64):
    """T_SE3(x)^T z = [T_W^T z_U; T_UW^T z_U + T_W^T z_W]."""
    u = lie.lin(x)
    w = lie.ang(x)
    zu = lie.lin(z)
    return lie.twist(tw_apply(w, zu, -hb, b2), tuw_apply(u, w, zu, -hb, b2, -k3, k4) + tw_apply(w, lie.ang(z), -hb, b2))


@wp.func
def tse3_blocks(x: vec6d, hb: wp.float64, b2: wp.float64, k3: wp.float64, k4: wp.float64):
    """The 3x3 blocks T_W, T_UW of T_SE3(x) (as lie.se3_tan, coefficients given)."""
    wt = lie.skew(lie.ang(x))
    ut = lie.skew(lie.lin(x))
    wt2 = wt * wt
    tw = lie.eye3() - hb * wt + b2 * wt2
    tuw = -hb * ut + b2 * (ut * wt + wt * ut) + wp.dot(lie.ang(x), lie.lin(x)) * (k3 * wt + k4 * wt2)
    return tw, tuw


_g3x, _g3w = np.polynomial.legendre.leggauss(3)
GAUSS3_S = wp.constant(wp.vec3d(*[float(v) for v in 0.5 * (_g3x + 1.0)]))  # 3-point Gauss on [0, 1]
GAUSS3_W = wp.constant(wp.vec3d(*[float(v) for v in 0.5 * _g3w]))  # weights, sum 1


@wp.func
def _coefs(x: vec6d):
    """alpha and the T_SE3 / DT coefficients (beta, b2, k3, k4, k5, k6) at x."""
    al, _ = lie.coef_alpha_beta(wp.dot(lie.ang(x), lie.ang(x)))
    beta, b2, k3, k4, k5, k6 = tan_dir_coefs(x)
    return al, beta, b2, k3, k4, k5, k6


@wp.func
def inertia_residual(d: vec6d, ti: mat66d, length: wp.float64, mcs: mat66d, va: vec6d, vb: vec6d, aa: vec6d,
                     ab: vec6d, gl: wp.vec3d):
    """Inertia force minus consistent gravity of one element, f = int Q^T [M_cs (Q vdot + Qdot v) - hat(Q v)^T M_cs
    Q v - M_cs [R(s)^T g; 0]] ds (Sec. 2.4, 2.5), 5 Gauss points, matrix-free; ti = T^-1(d), gl = R_A^T g.
    Returns fa, fb."""
    wd = lie.ang(d)
    va_u = lie.lin(va)
    va_w = lie.ang(va)
    y = ti * (vb - va)
    dd = y + lie.twist(wp.cross(wd, va_u) + wp.cross(lie.lin(d), va_w), wp.cross(wd, va_w))  # y + hat(d) v_A
    beta, b2, k3, k4, k5, k6 = tan_dir_coefs(d)
    g = tan_dir_apply(d, dd, y, beta, b2, k3, k4, k5, k6)  # DT(d)[ddot] y
    z = ti * (ab - aa - g)  # T*(vdot_B - vdot_A) - T* g = sig T(x) z; Qdot v = sig^2 DT(x)[ddot] y - T* g
    fsum = vec6d()
    ftb = vec6d()  # sum w sig T(x)^T r; f_B = T^-1^T ftb, f_A = sum w r - f_B
    for k in range(5):
        sig = GAUSS_S[k]
        wl = GAUSS_W[k] * length
        x = sig * d
        al, bx, c2, c3, c4, c5, c6 = _coefs(x)
        hb = lie.HALF * bx
        v = va + sig * tse3_apply(x, y, hb, c2, c3, c4)
        acc = aa + sig * tse3_apply(x, z, hb, c2, c3, c4) + (sig * sig) * tan_dir_apply(x, dd, y, bx, c2, c3, c4,
                                                                                          c5, c6)
        mv = mcs * v
        nv = lie.lin(mv)
        # R(s)^T g = exp(x_W)^T R_A^T g: z - alpha W x z + (beta/2) W x (W x z)
        gs = tw_apply(lie.ang(x), gl, al, hb)
        # hat(v)^T M v = check(M v) v = [n x v_W; n x v_U + m x v_W]
        r = mcs * (acc - lie.twist(gs, wp.vec3d())) - lie.twist(
            wp.cross(nv, lie.ang(v)), wp.cross(nv, lie.lin(v)) + wp.cross(lie.ang(mv), lie.ang(v)))
        fsum = fsum + wl * r
        ftb = ftb + (wl * sig) * tse3_t_apply(x, r, hb, c2, c3, c4)
    fb = wp.transpose(ti) * ftb
    return fsum - fb, fb


@wp.func
def mul_tri(x: mat66d, a: wp.mat33d, b: wp.mat33d):
    """x [[a, b], [0, a]] in 3x3 blocks."""
    x11 = lie.block(x, 0, 0)
    x21 = lie.block(x, 1, 0)
    return lie.blocks66(x11 * a, x11 * b + lie.block(x, 0, 1) * a, x21 * a, x21 * b + lie.block(x, 1, 1) * a)


@wp.func
def tri_t_mul(a: wp.mat33d, b: wp.mat33d, x: mat66d):
    """[[a, b], [0, a]]^T x in 3x3 blocks."""
    at = wp.transpose(a)
    bt = wp.transpose(b)
    x11 = lie.block(x, 0, 0)
    x12 = lie.block(x, 0, 1)
    return lie.blocks66(at * x11, at * x12, bt * x11 + at * lie.block(x, 1, 0), bt * x12 + at * lie.block(x, 1, 1))


@wp.func
def gyro_matrix(m11: wp.mat33d, m12: wp.mat33d, m21: wp.mat33d, m22: wp.mat33d, v: vec6d):
    """d/dv [hat(v)^T M v] = hat(v)^T M + check(M v) = [[-W m11, -W m12 + N], [-U m11 - W m21 + N, -U m12 - W m22
    + Mm]] with U, W, N, Mm the skew matrices of v_U, v_W and of the halves of M v (M = [[m11, m12], [m21, m22]])."""
    ws = lie.skew(lie.ang(v))
    us = lie.skew(lie.lin(v))
    ns = lie.skew(m11 * lie.lin(v) + m12 * lie.ang(v))
    ms = lie.skew(m21 * lie.lin(v) + m22 * lie.ang(v))
    return lie.blocks66(-(ws * m11), ns - ws * m12, ns - us * m11 - ws * m21, ms - us * m12 - ws * m22)


@wp.func
def inertia_tangent(d: vec6d, ti: mat66d, length: wp.float64, mcs: mat66d, va: vec6d, y: vec6d,
                    m_scale: wp.float64, c_scale: wp.float64):
    """m_scale M(d) + c_scale C_g with M = int Q^T M_cs Q ds and C_g = -int Q^T G(Q v) Q ds the gyroscopic part of
    C_T (G = gyro_matrix; the Qdot v part left out), 3 Gauss points (exact for M when d_W = 0, integrand of degree 4).
    With X = m_scale M_cs - c_scale G and T* = sig T(x) T^-1:
    K_bb = int T*^T X T*, K_ab = int X T* - K_bb, K_ba = int T*^T X - K_bb,
    K_aa = int X - K_ab - K_ba - K_bb (Q_A = I - T*), products in the 3x3 blocks of T* = [[a, c], [0, a]].
    y = T^-1 (v_B - v_A). Returns k_aa, k_ab, k_ba, k_bb."""
    m11 = lie.block(mcs, 0, 0)
    m12 = lie.block(mcs, 0, 1)
    m21 = lie.block(mcs, 1, 0)
    m22 = lie.block(mcs, 1, 1)
    p = lie.block(ti, 0, 0)
    rr = lie.block(ti, 0, 1)
    sx = mat66d()
    k_ab = mat66d()  # int X T*, then minus K_bb
    k_ba = mat66d()  # int T*^T X, then minus K_bb
    k_bb = mat66d()
    for k in range(3):
        sig = GAUSS3_S[k]
        wl = GAUSS3_W[k] * length
        x = sig * d
        p2 = wp.dot(lie.ang(x), lie.ang(x))
        _, bx = lie.coef_alpha_beta(p2)
        k3, k4 = lie.coef_k3k4(p2)
        b2 = lie.coef_b2(p2)
        hb = lie.HALF * bx
        tw, tuw = tse3_blocks(x, hb, b2, k3, k4)
        a = sig * (tw * p)  # T* = sig T(x) T^-1 = [[a, c], [0, a]]
        c = sig * (tw * rr + tuw * p)
        v = va + sig * tse3_apply(x, y, hb, b2, k3, k4)  # Q v
        xm = wl * (m_scale * mcs - c_scale * gyro_matrix(m11, m12, m21, m22, v))
        xt = mul_tri(xm, a, c)
        sx = sx + xm
        k_ab = k_ab + xt
        k_ba = k_ba + tri_t_mul(a, c, xm)
        k_bb = k_bb + tri_t_mul(a, c, xt)
    k_ab = k_ab - k_bb
    k_ba = k_ba - k_bb
    return sx - k_ab - k_ba - k_bb, k_ab, k_ba, k_bb


@wp.kernel
def beam_inertia_mass_gyro(
    # Model:
    elem_node: wp.array2d(dtype=int),
    elem_length: wp.array2d(dtype=wp.float64),
    elem_mass: wp.array2d(dtype=mat66d),
    gravity: wp.vec3d,
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    v_in: wp.array2d(dtype=wp.float64),
    vdot_in: wp.array2d(dtype=wp.float64),
    iters_in: wp.array(dtype=int),
    res_scale: wp.float64,
    k_scale: wp.float64,
    m_scale: wp.float64,
    c_scale: wp.float64,
    # Data in/out (element slots):
    eres_io: wp.array2d(dtype=vec6d),
    ediag_io: wp.array2d(dtype=mat66d),
    offd_io: wp.array2d(dtype=mat66d),
    tangent_io: wp.array2d(dtype=mat66d),
):
    """As beam_inertia_element.beam_inertia_consistent (same residual), with the iteration-matrix inertia tangent
    m_scale M(d) + c_scale C_g of inertia_tangent (k_scale and tan_in unused), evaluated at the first Newton
    iteration of a step (iters_in[b] == 0) and kept in tangent_io (4 n_elem, B) for the later ones."""
    e, b = wp.tid()
    if active_in[b] == 0:
        return
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    ra = 6 * na
    rb = 6 * nb
    ha = pose_in[b, na]
    d = lie.se3_log(lie.se3_inv(ha) * pose_in[b, nb])
    length = elem_length[b % elem_length.shape[0], e]
    mcs = elem_mass[b % elem_mass.shape[0], e]
    va = read6(v_in, b, ra)
    vb = read6(v_in, b, rb)
    ti = lie.se3_tan_inv(d)
    fa, fb = inertia_residual(d, ti, length, mcs, va, vb, read6(vdot_in, b, ra), read6(vdot_in, b, rb),
                              wp.transpose(lie.rot(ha)) * gravity)
    if iters_in[b] == 0:
        k_aa, k_ab, k_ba, k_bb = inertia_tangent(d, ti, length, mcs, va, ti * (vb - va), m_scale, c_scale)
        tangent_io[4 * e, b] = k_aa
        tangent_io[4 * e + 1, b] = k_ab
        tangent_io[4 * e + 2, b] = k_ba
        tangent_io[4 * e + 3, b] = k_bb
    k_aa = tangent_io[4 * e, b]
    k_ab = tangent_io[4 * e + 1, b]
    k_ba = tangent_io[4 * e + 2, b]
    k_bb = tangent_io[4 * e + 3, b]
    eres_io[2 * e, b] = eres_io[2 * e, b] + res_scale * fa
    eres_io[2 * e + 1, b] = eres_io[2 * e + 1, b] + res_scale * fb
    ediag_io[2 * e, b] = ediag_io[2 * e, b] + k_aa
    ediag_io[2 * e + 1, b] = ediag_io[2 * e + 1, b] + k_bb
    offd_io[2 * e, b] = offd_io[2 * e, b] + k_ab
    offd_io[2 * e + 1, b] = offd_io[2 * e + 1, b] + k_ba
