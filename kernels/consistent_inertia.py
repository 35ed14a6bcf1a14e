"""Consistent, configuration-dependent inertia of the two-node SE(3) beam (formulation Sec. 2.4 (c)).

Sonneville, Cardona, Bruls 2014: v(s) = Q(s, d) [v_A; v_B], Q = [I - T*, T*], T* = sig T(sig d) T^-1(d),
sig = s/L (Sec. 2.4). With dv = v_B - v_A and y = T^-1(d) dv, Q v = v_A + sig T(sig d) y and
ddot = P(d) v = y + hat(d) v_A (Sec. 2.2, T^-1(-d) = T^-1(d) - hat(d)). Differentiating along ddot
(d/dt T^-1 = -T^-1 (dT) T^-1) gives the analytic, bilinear

    Qdot v = sig^2 DT(sig d)[ddot] y - T*(sig) DT(d)[ddot] y,

where DT(x)[a] is the directional derivative of T_SE3 (Sec. 1.4) at x along a, in closed form below.

Quadrature: 5-point Gauss-Legendre. At the straight reference the integrands are polynomials in sig of
degree <= 6 (mass: 4; gyroscopic and Qdot terms: 5-6), so 4 points would be exact there; for bent
elements the integrand is trigonometric in sig*phi; at 1 rad of relative rotation per element the
quadrature error of M(d) is ~1e-10..1e-9 of max|M| with 5 points (3 points: 3e-5, 4 points: 6e-8).
"""
import numpy as np
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False})

vec5d = wp.types.vector(5, wp.float64)

_gx, _gw = np.polynomial.legendre.leggauss(5)
GAUSS_S = wp.constant(vec5d(*[float(v) for v in 0.5 * (_gx + 1.0)]))  # points on [0, 1]
GAUSS_W = wp.constant(vec5d(*[float(v) for v in 0.5 * _gw]))  # weights, sum 1

# k5 = k3'(phi)/phi, k6 = k4'(phi)/phi (series in phi^2; entire functions). Series below phi = 0.5:
# 6-term truncation < 1e-15 relative there; the closed forms cancel (~1e-12 relative at 0.5).
K56_SWITCH = wp.constant(wp.float64(0.5))
_K50 = wp.constant(wp.float64(-1.0 / 90.0))
_K51 = wp.constant(wp.float64(1.0 / 1680.0))
_K52 = wp.constant(wp.float64(-1.0 / 75600.0))
_K53 = wp.constant(wp.float64(1.0 / 5987520.0))
_K54 = wp.constant(wp.float64(-1.0 / 726485760.0))
_K55 = wp.constant(wp.float64(1.0 / 124540416000.0))
_K60 = wp.constant(wp.float64(1.0 / 630.0))
_K61 = wp.constant(wp.float64(-1.0 / 15120.0))
_K62 = wp.constant(wp.float64(1.0 / 831600.0))
_K63 = wp.constant(wp.float64(-1.0 / 77837760.0))
_K64 = wp.constant(wp.float64(1.0 / 10897286400.0))
_K65 = wp.constant(wp.float64(-1.0 / 2117187072000.0))


@wp.func
def coef_k5k6(p2: wp.float64):
    """k5 = (beta/2 - b2 - 4 k3)/phi^2, k6 = -(k3 + 5 k4)/phi^2 (derivatives of k3, k4 over phi)."""
    if p2 < K56_SWITCH * K56_SWITCH:
        k5 = lie.horner6(p2, _K50, _K51, _K52, _K53, _K54, _K55)
        k6 = lie.horner6(p2, _K60, _K61, _K62, _K63, _K64, _K65)
        return k5, k6
    a, b = lie.coef_alpha_beta(p2)
    b2 = lie.coef_b2(p2)
    k3, k4 = lie.coef_k3k4(p2)
    return (lie.HALF * b - b2 - lie.f64(4.0) * k3) / p2, -(k3 + lie.f64(5.0) * k4) / p2


@wp.func
def tuw_apply(u: wp.vec3d, w: wp.vec3d, z: wp.vec3d, hb: wp.float64, b2: wp.float64, k3: wp.float64, k4: wp.float64):
    """T_UW+(u, W) z (Sec. 1.4), hb = beta/2; T_UW^T z with hb -> -hb, k3 -> -k3; also = D_W T_SO3(W)[u] z, since
    d(beta/2)/dphi/phi = -k3, db2/dphi/phi = k4."""
    wz = wp.cross(w, z)
    return (
        -hb * wp.cross(u, z)
        + b2 * (wp.cross(u, wz) + wp.cross(w, wp.cross(u, z)))
        + wp.dot(w, u) * (k3 * wz + k4 * wp.cross(w, wz))
    )


@wp.func
def _dtuw_apply(
    u: wp.vec3d,
    w: wp.vec3d,
    b: wp.vec3d,
    z: wp.vec3d,
    b2: wp.float64,
    k3: wp.float64,
    k4: wp.float64,
    k5: wp.float64,
    k6: wp.float64,
):
    """(D_W T_UW+(U, W)[b]) z."""
    wb = wp.dot(w, b)
    wz = wp.cross(w, z)
    wwz = wp.cross(w, wz)
    uz = wp.cross(u, z)
    bz = wp.cross(b, z)
    return (
        (k3 * wb) * uz
        + (k4 * wb) * (wp.cross(u, wz) + wp.cross(w, uz))
        + b2 * (wp.cross(u, bz) + wp.cross(b, uz))
        + wp.dot(b, u) * (k3 * wz + k4 * wwz)
        + wp.dot(w, u) * ((k5 * wb) * wz + k3 * bz + (k6 * wb) * wwz + k4 * (wp.cross(b, wz) + wp.cross(w, bz)))
    )


@wp.func
def tan_dir_coefs(x: vec6d):
    p2 = wp.dot(lie.ang(x), lie.ang(x))
    a, beta = lie.coef_alpha_beta(p2)
    b2 = lie.coef_b2(p2)
    k3, k4 = lie.coef_k3k4(p2)
    k5, k6 = coef_k5k6(p2)
    return beta, b2, k3, k4, k5, k6


@wp.func
def tan_dir_apply(
    x: vec6d,
    y: vec6d,
    z: vec6d,
    beta: wp.float64,
    b2: wp.float64,
    k3: wp.float64,
    k4: wp.float64,
    k5: wp.float64,
    k6: wp.float64,
):
    """DT(x)[y] z: directional derivative of T_SE3 at x along y, applied to z (coefs from tan_dir_coefs(x))."""
    u = lie.lin(x)
    w = lie.ang(x)
    zu = lie.lin(z)
    zw = lie.ang(z)
    hb = lie.HALF * beta
    # DT_SO3(W)[b] = T_UW+(b, W); D T_UW+ [a, b] = T_UW+(a, W) + D_W T_UW+(U, W)[b]
    tb_zw = tuw_apply(lie.ang(y), w, zw, hb, b2, k3, k4)
    top = (
        tuw_apply(lie.ang(y), w, zu, hb, b2, k3, k4)
        + tuw_apply(lie.lin(y), w, zw, hb, b2, k3, k4)
        + _dtuw_apply(u, w, lie.ang(y), zw, b2, k3, k4, k5, k6)
    )
    return lie.twist(top, tb_zw)


@wp.func
def tan_dir(x: vec6d, y: vec6d, z: vec6d):
    """Returns DT(x)[y] (6x6, acting on z) and J(x, z) = d/dx [T(x) z] (6x6, acting on the direction).

    Block form of tan_dir_apply (which is bilinear in y and z): DT(x)[y] = [[A, B], [0, A]] with A = T_UW+(y_W, W),
    B = T_UW+(y_U, W) + D_W T_UW+(U, W)[y_W]; J(x, z) columns: [T_UW+(e, W) z_W; 0] along U and
    [T_UW+(e, W) z_U + D_W T_UW+(U, W)[e] z_W; T_UW+(e, W) z_W] along W (18 3-vector applications, not 48)."""
    beta, b2, k3, k4, k5, k6 = tan_dir_coefs(x)
    hb = lie.HALF * beta
    u = lie.lin(x)
    w = lie.ang(x)
    yu = lie.lin(y)
    yw = lie.ang(y)
    zu = lie.lin(z)
    zw = lie.ang(z)
    m_dir = mat66d()
    m_jac = mat66d()
    for k in range(3):
        e = wp.vec3d()
        e[k] = lie.ONE
        a = tuw_apply(yw, w, e, hb, b2, k3, k4)
        bc = tuw_apply(yu, w, e, hb, b2, k3, k4) + _dtuw_apply(u, w, yw, e, b2, k3, k4, k5, k6)
        t_zw = tuw_apply(e, w, zw, hb, b2, k3, k4)
        top = tuw_apply(e, w, zu, hb, b2, k3, k4) + _dtuw_apply(u, w, e, zw, b2, k3, k4, k5, k6)
        for i in range(3):
            m_dir[i, k] = a[i]
            m_dir[i, 3 + k] = bc[i]
            m_dir[3 + i, 3 + k] = a[i]
            m_jac[i, k] = t_zw[i]
            m_jac[i, 3 + k] = top[i]
            m_jac[3 + i, 3 + k] = t_zw[i]
    return m_dir, m_jac


@wp.func
def _section(sig: wp.float64, d: vec6d, ti: mat66d, y: vec6d, dd: vec6d, dt_d: mat66d, g: vec6d):
    """T*(sig), Qdot v, DT(sig d)[ddot] and J(sig d, y) at one section (Sec. 2.4)."""
    x = sig * d
    tstar = sig * (lie.se3_tan(x) * ti)
    dt_s, j_s = tan_dir(x, dd, y)
    qdv = (sig * sig) * (dt_s * y) - tstar * g
    return tstar, qdv, dt_s, j_s


@wp.func
def section_velocity(sig: wp.float64, d: vec6d, va: vec6d, vb: vec6d):
    """Q_A(sig), Q_B(sig) and Qdot v at sig = s/L (exposed for tests)."""
    ti = lie.se3_tan_inv(d)
    dv = vb - va
    y = ti * dv
    dd = y + lie.hat(d) * va
    dt_d, j_d = tan_dir(d, dd, y)
    tstar, qdv, dt_s, j_s = _section(sig, d, ti, y, dd, dt_d, dt_d * y)
    return wp.identity(n=6, dtype=wp.float64) - tstar, tstar, qdv


@wp.func
def consistent_inertia(d: vec6d, length: wp.float64, mcs: mat66d, va: vec6d, vb: vec6d, aa: vec6d, ab: vec6d):
    """Inertia force, mass matrix M(d) and velocity tangent C_T of one element (Sec. 2.4, option (c)).

    Returns fa, fb, m_aa, m_ab, m_ba, m_bb, c_aa, c_ab, c_ba, c_bb:
    f = int Q^T [M_cs (Q vdot + Qdot v) - hat(Q v)^T M_cs Q v] ds, M = int Q^T M_cs Q ds,
    C_T = df/d[v_A; v_B] at fixed d, vdot (exact: Qdot v is bilinear in (ddot, v)).
    """
    ti = lie.se3_tan_inv(d)
    hd = lie.hat(d)
    dv = vb - va
    y = ti * dv
    dd = y + hd * va  # ddot = P(d) [v_A; v_B]
    dt_d, j_d = tan_dir(d, dd, y)
    g = dt_d * y

    fa = vec6d()
    fb = vec6d()
    m_ab = mat66d()
    m_bb = mat66d()
    c_a = mat66d()  # int Q_A^T r_A + int Q_B^T r_A = int r_A (Q_A + Q_B = I), likewise for b
    c_b = mat66d()
    c_ba = mat66d()
    c_bb = mat66d()
    for k in range(5):
        sig = GAUSS_S[k]
        wl = GAUSS_W[k] * length
        tstar, qdv, dt_s, j_s = _section(sig, d, ti, y, dd, dt_d, g)
        tt = wp.transpose(tstar)
        v = va + tstar * dv
        mv = mcs * v
        # section acceleration and gyroscopic term: hat(v)^T M v = check(M v) v
        r = mcs * (aa + tstar * (ab - aa) + qdv) - lie.check(mv) * v
        fb = fb + wl * (tt * r)
        fa = fa + wl * r  # Q_A^T r = r - T*^T r; the T*^T r part is subtracted once below
        # M: Q_A = I - T*, Q_B = T*: with MT = M_cs T*, m_bb = T*^T MT, m_ab = MT - m_bb, m_aa from the sums
        mt = mcs * tstar
        tmt = tt * mt
        m_ab = m_ab + wl * (mt - tmt)
        m_bb = m_bb + wl * tmt
        # d(Qdot v)/dv = [d/d(ddot)] P + [d/dy] dy/dv: dq_B = (a1 + a2) T^-1, dq_A = a1 hat(d) - dq_B
        a1 = (sig * sig) * j_s - tstar * j_d
        a2 = (sig * sig) * dt_s - tstar * dt_d
        mdqb = mcs * ((a1 + a2) * ti)
        gyr = wp.transpose(lie.hat(v)) * mcs + lie.check(mv)  # d/dv [hat(v)^T M v]
        gt = gyr * tstar
        ra = mcs * (a1 * hd) - mdqb - gyr + gt
        rb = mdqb - gt
        c_a = c_a + wl * ra
        c_b = c_b + wl * rb
        c_ba = c_ba + wl * (tt * ra)
        c_bb = c_bb + wl * (tt * rb)
    # int M_cs ds = L M_cs (weights sum to 1); m_aa = int (I - T*)^T M (I - T*) = L M - m_ab - m_ab^T - m_bb
    m_aa = length * mcs - m_ab - wp.transpose(m_ab) - m_bb
    # m_ba = m_ab^T (M_cs symmetric); Q_A^T = I - T*^T
    return fa - fb, fb, m_aa, m_ab, wp.transpose(m_ab), m_bb, c_a - c_ba, c_b - c_bb, c_ba, c_bb
