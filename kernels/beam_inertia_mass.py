"""Consistent beam inertia with a cheaper iteration-matrix tangent (issue 16 item 6; formulation Sec. 2.4 (c),
Sec. 2.5, Sec. 5.2): SolverOptions.inertia_tangent = "mass_gyro".

The residual is the one of kernels.beam_inertia_element (same 5 Gauss points, same integrands; equal to round-off),
evaluated without 6x6 matrices: with y = T^-1(d) dv, x = sig d and T* = sig T(x) T^-1(d),

    T* z = sig T(x) (T^-1(d) z),        sum_k w_k T*_k^T r_k = T^-1(d)^T sum_k w_k sig_k T(x_k)^T r_k,

so T(x) is only applied to vectors. The iteration matrix gets, instead of M(d) and the velocity tangent C_T:
  - M(d) = int Q^T M_cs Q ds at 3 Gauss points (exact for a straight element, d_W = 0, where Q is quadratic in s;
    relative quadrature error ~3e-5 at 1 rad of bending per element), from the 3x3 blocks of T(x);
  - the gyroscopic tangent of the linearly interpolated velocity, d/dv of -int N^T hat(N v)^T M_cs N v ds with
    N = [(1 - s) I, s I]: the Qdot v part of C_T and the lever-arm (hat(d)) terms of Q in it are left out;
  - no gravity tangent (weight O(beta h^2 |g| / length) against M).
C_T weighs O(h |omega|) against M in the iteration matrix (c_scale / m_scale = gamma h), so this quasi-Newton matrix
converges like the full one on the two-link cases (bench/RESULTS.md); converged states move within the Newton
tolerance. GeneralizedAlpha.initialize (one linear solve with M) and solve_static use the full kernel.
"""
import numpy as np
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.consistent_inertia import GAUSS_S, GAUSS_W, tan_dir_apply, tan_dir_coefs
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False, "max_unroll": 1})


@wp.func
def tw_apply(w: wp.vec3d, z: wp.vec3d, hb: wp.float64, b2: wp.float64):
    """T_W z = z - (beta/2) W x z + b2 W x (W x z) (Sec. 1.4); T_W^T z with hb -> -hb."""
    wz = wp.cross(w, z)
    return z - hb * wz + b2 * wp.cross(w, wz)


@wp.func
def tuw_apply(u: wp.vec3d, w: wp.vec3d, z: wp.vec3d, hb: wp.float64, b2: wp.float64, k3: wp.float64, k4: wp.float64):
    """T_UW z (Sec. 1.4); T_UW^T z with hb -> -hb, k3 -> -k3."""
    wz = wp.cross(w, z)
    return (
        -hb * wp.cross(u, z)
        + b2 * (wp.cross(u, wz) + wp.cross(w, wp.cross(u, z)))
        + wp.dot(w, u) * (k3 * wz + k4 * wp.cross(w, wz))
    )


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
def mass_tangent(d: vec6d, ti: mat66d, length: wp.float64, mcs: mat66d):
    """M(d) = int Q^T M_cs Q ds at 3 Gauss points (exact for d_W = 0: the integrand is then of degree 4 in s):
    M_bb = T^-1^T [int sig^2 T^T M_cs T] T^-1, M_ab = M_cs [int sig T]
    T^-1 - M_bb, M_aa = L M_cs - M_ab - M_ab^T - M_bb. Returns m_aa, m_ab, m_bb (m_ba = m_ab^T)."""
    m11 = lie.block(mcs, 0, 0)
    m12 = lie.block(mcs, 0, 1)
    m21 = lie.block(mcs, 1, 0)
    m22 = lie.block(mcs, 1, 1)
    a11 = wp.mat33d()  # int sig^2 T^T M_cs T (symmetric: blocks 11, 12, 22)
    a12 = wp.mat33d()
    a22 = wp.mat33d()
    sw = wp.mat33d()  # int sig T_W, int sig T_UW
    suw = wp.mat33d()
    for k in range(3):
        sig = GAUSS3_S[k]
        wl = GAUSS3_W[k] * length
        x = sig * d
        p2 = wp.dot(lie.ang(x), lie.ang(x))
        _, bx = lie.coef_alpha_beta(p2)
        k3, k4 = lie.coef_k3k4(p2)
        tw, tuw = tse3_blocks(x, lie.HALF * bx, lie.coef_b2(p2), k3, k4)
        # M_cs T = [[m11 T_W, m11 T_UW + m12 T_W], [m21 T_W, m21 T_UW + m22 T_W]]; T^T (M_cs T) is symmetric
        x12 = m11 * tuw + m12 * tw
        s2 = wl * sig * sig
        twt = wp.transpose(tw)
        a11 = a11 + s2 * (twt * (m11 * tw))
        a12 = a12 + s2 * (twt * x12)
        a22 = a22 + s2 * (wp.transpose(tuw) * x12 + twt * (m21 * tuw + m22 * tw))
        sw = sw + (wl * sig) * tw
        suw = suw + (wl * sig) * tuw
    # T^-1 = [[P, R], [0, P]]: M_bb = T^-1^T A T^-1 (symmetric) and M_cs S T^-1, S = [[sw, suw], [0, sw]], in blocks
    p = lie.block(ti, 0, 0)
    rr = lie.block(ti, 0, 1)
    pt = wp.transpose(p)
    x12 = a11 * rr + a12 * p
    x22 = wp.transpose(a12) * rr + a22 * p
    b12 = pt * x12
    m_bb = lie.blocks66(pt * (a11 * p), b12, wp.transpose(b12), wp.transpose(rr) * x12 + pt * x22)
    y1 = sw * p
    y2 = sw * rr + suw * p
    m_ab = lie.blocks66(m11 * y1, m11 * y2 + m12 * y1, m21 * y1, m21 * y2 + m22 * y1) - m_bb
    return length * mcs - m_ab - wp.transpose(m_ab) - m_bb, m_ab, m_bb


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
def gyroscopic_tangent(length: wp.float64, m11: wp.mat33d, m12: wp.mat33d, m21: wp.mat33d, m22: wp.mat33d,
                       va: vec6d, vb: vec6d):
    """d/dv of -int N^T hat(v)^T M_cs v ds with v = N [v_A; v_B] linearly interpolated, N = [(1 - s) I, s I]
    (the gyroscopic part of C_T with Q replaced by N). The integrand is linear in v: c_aa = -L G(v_A/4 + v_B/12),
    c_ab = c_ba = -L G((v_A + v_B)/12), c_bb = -L G(v_A/12 + v_B/4), G = gyro_matrix. Returns c_aa, c_ab, c_bb."""
    q = length / wp.float64(12.0)
    s = q * (va + vb)
    return (-gyro_matrix(m11, m12, m21, m22, s + (lie.TWO * q) * va), -gyro_matrix(m11, m12, m21, m22, s),
            -gyro_matrix(m11, m12, m21, m22, s + (lie.TWO * q) * vb))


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
    res_scale: wp.float64,
    k_scale: wp.float64,
    m_scale: wp.float64,
    c_scale: wp.float64,
    # Data in/out (element slots):
    eres_io: wp.array2d(dtype=vec6d),
    ediag_io: wp.array2d(dtype=mat66d),
    offd_io: wp.array2d(dtype=mat66d),
):
    """As beam_inertia_element.beam_inertia_consistent (same arguments and residual), with the iteration-matrix
    inertia tangent m_scale M(d) + c_scale C_gyro of the module docstring (k_scale and tan_in unused)."""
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
    m_aa, m_ab, m_bb = mass_tangent(d, ti, length, mcs)
    c_aa, c_ab, c_bb = gyroscopic_tangent(length, lie.block(mcs, 0, 0), lie.block(mcs, 0, 1), lie.block(mcs, 1, 0),
                                          lie.block(mcs, 1, 1), va, vb)
    eres_io[2 * e, b] = eres_io[2 * e, b] + res_scale * fa
    eres_io[2 * e + 1, b] = eres_io[2 * e + 1, b] + res_scale * fb
    ediag_io[2 * e, b] = ediag_io[2 * e, b] + m_scale * m_aa + c_scale * c_aa
    ediag_io[2 * e + 1, b] = ediag_io[2 * e + 1, b] + m_scale * m_bb + c_scale * c_bb
    offd_io[2 * e, b] = offd_io[2 * e, b] + m_scale * m_ab + c_scale * c_ab
    offd_io[2 * e + 1, b] = offd_io[2 * e + 1, b] + m_scale * wp.transpose(m_ab) + c_scale * c_ab
