"""SE(3) and SO(3) operators in float64 (formulation.md, Sec. 1).

Conventions: twist x = [U; W] (translation first), right-trivialised (body-frame) velocities,
right perturbations H <- H exp(tilde(dx)). Configurations are 4x4 homogeneous matrices (mat44d).
Scalar coefficient functions switch to their 6-term series below phi = 0.25 (Sec. 1.2).
"""
import warp as wp

vec6d = wp.types.vector(6, wp.float64)
vec12d = wp.types.vector(12, wp.float64)
mat66d = wp.types.matrix((6, 6), wp.float64)
mat63d = wp.types.matrix((6, 3), wp.float64)

SERIES_SWITCH = wp.constant(wp.float64(0.25))
ZERO = wp.constant(wp.float64(0.0))
ONE = wp.constant(wp.float64(1.0))
TWO = wp.constant(wp.float64(2.0))
HALF = wp.constant(wp.float64(0.5))

# series coefficients in phi^2 (Sec. 1.2 table); module constants keep full float64 precision

_ALPHA0 = wp.constant(wp.float64(1.0))
_ALPHA1 = wp.constant(wp.float64(-1.0 / 6.0))
_ALPHA2 = wp.constant(wp.float64(1.0 / 120.0))
_ALPHA3 = wp.constant(wp.float64(-1.0 / 5040.0))
_ALPHA4 = wp.constant(wp.float64(1.0 / 362880.0))
_ALPHA5 = wp.constant(wp.float64(-1.0 / 39916800.0))
_BETA0 = wp.constant(wp.float64(1.0))
_BETA1 = wp.constant(wp.float64(-1.0 / 12.0))
_BETA2 = wp.constant(wp.float64(1.0 / 360.0))
_BETA3 = wp.constant(wp.float64(-1.0 / 20160.0))
_BETA4 = wp.constant(wp.float64(1.0 / 1814400.0))
_BETA5 = wp.constant(wp.float64(-1.0 / 239500800.0))
_B20 = wp.constant(wp.float64(1.0 / 6.0))
_B21 = wp.constant(wp.float64(-1.0 / 120.0))
_B22 = wp.constant(wp.float64(1.0 / 5040.0))
_B23 = wp.constant(wp.float64(-1.0 / 362880.0))
_B24 = wp.constant(wp.float64(1.0 / 39916800.0))
_B25 = wp.constant(wp.float64(-1.0 / 6227020800.0))
_C0 = wp.constant(wp.float64(1.0 / 12.0))
_C1 = wp.constant(wp.float64(1.0 / 720.0))
_C2 = wp.constant(wp.float64(1.0 / 30240.0))
_C3 = wp.constant(wp.float64(1.0 / 1209600.0))
_C4 = wp.constant(wp.float64(1.0 / 47900160.0))
_C5 = wp.constant(wp.float64(691.0 / 1307674368000.0))
_A20 = wp.constant(wp.float64(1.0 / 360.0))
_A21 = wp.constant(wp.float64(1.0 / 7560.0))
_A22 = wp.constant(wp.float64(1.0 / 201600.0))
_A23 = wp.constant(wp.float64(1.0 / 5987520.0))
_A24 = wp.constant(wp.float64(691.0 / 130767436800.0))
_A25 = wp.constant(wp.float64(1.0 / 6227020800.0))
_K30 = wp.constant(wp.float64(1.0 / 12.0))
_K31 = wp.constant(wp.float64(-1.0 / 180.0))
_K32 = wp.constant(wp.float64(1.0 / 6720.0))
_K33 = wp.constant(wp.float64(-1.0 / 453600.0))
_K34 = wp.constant(wp.float64(1.0 / 47900160.0))
_K35 = wp.constant(wp.float64(-1.0 / 7264857600.0))
_K40 = wp.constant(wp.float64(-1.0 / 60.0))
_K41 = wp.constant(wp.float64(1.0 / 1260.0))
_K42 = wp.constant(wp.float64(-1.0 / 60480.0))
_K43 = wp.constant(wp.float64(1.0 / 4989600.0))
_K44 = wp.constant(wp.float64(-1.0 / 622702080.0))
_K45 = wp.constant(wp.float64(1.0 / 108972864000.0))
_DA20 = wp.constant(wp.float64(1.0 / 3780.0))
_DA21 = wp.constant(wp.float64(1.0 / 50400.0))
_DA22 = wp.constant(wp.float64(1.0 / 997920.0))
_DA23 = wp.constant(wp.float64(691.0 / 16345929600.0))
_DA24 = wp.constant(wp.float64(1.0 / 622702080.0))
_DA25 = wp.constant(wp.float64(3617.0 / 63515612160000.0))


@wp.func
def f64(x: float):
    """Exact only for literals representable in float32 (integers, halves); use wp.constant otherwise."""
    return wp.float64(x)


@wp.func
def skew(a: wp.vec3d):
    """a~ : a~ b = a x b."""
    return wp.mat33d(ZERO, -a[2], a[1], a[2], ZERO, -a[0], -a[1], a[0], ZERO)


@wp.func
def unskew(m: wp.mat33d):
    return wp.vec3d(m[2, 1], m[0, 2], m[1, 0])


@wp.func
def eye3():
    return wp.identity(n=3, dtype=wp.float64)


@wp.func
def lin(x: vec6d):
    return wp.vec3d(x[0], x[1], x[2])


@wp.func
def ang(x: vec6d):
    return wp.vec3d(x[3], x[4], x[5])


@wp.func
def twist(u: wp.vec3d, w: wp.vec3d):
    return vec6d(u[0], u[1], u[2], w[0], w[1], w[2])


@wp.func
def blocks66(a: wp.mat33d, b: wp.mat33d, c: wp.mat33d, d: wp.mat33d):
    """[[a, b], [c, d]]"""
    m = mat66d()
    for i in range(3):
        for j in range(3):
            m[i, j] = a[i, j]
            m[i, j + 3] = b[i, j]
            m[i + 3, j] = c[i, j]
            m[i + 3, j + 3] = d[i, j]
    return m


@wp.func
def block(m: mat66d, bi: int, bj: int):
    out = wp.mat33d()
    for i in range(3):
        for j in range(3):
            out[i, j] = m[3 * bi + i, 3 * bj + j]
    return out


@wp.func
def hat(x: vec6d):
    """ad_x = [[W~, U~], [0, W~]]."""
    wt = skew(ang(x))
    return blocks66(wt, skew(lin(x)), wp.mat33d(), wt)


@wp.func
def check(f: vec6d):
    """check(f) with hat(x)^T f = check(f) x: [[0, n~], [n~, m~]]."""
    nt = skew(lin(f))
    return blocks66(wp.mat33d(), nt, nt, skew(ang(f)))


# ---- scalar coefficient functions of phi (Sec. 1.2); each returns the value for phi^2 = p2 ----


@wp.func
def horner6(
    p2: wp.float64, c0: wp.float64, c1: wp.float64, c2: wp.float64, c3: wp.float64, c4: wp.float64, c5: wp.float64
):
    return c0 + p2 * (c1 + p2 * (c2 + p2 * (c3 + p2 * (c4 + p2 * c5))))


@wp.func
def coef_alpha_beta(p2: wp.float64):
    """alpha = sin(phi)/phi, beta = 2(1 - cos phi)/phi^2."""
    if p2 < SERIES_SWITCH * SERIES_SWITCH:
        a = horner6(p2, _ALPHA0, _ALPHA1, _ALPHA2, _ALPHA3, _ALPHA4, _ALPHA5)
        b = horner6(p2, _BETA0, _BETA1, _BETA2, _BETA3, _BETA4, _BETA5)
        return a, b
    phi = wp.sqrt(p2)
    return wp.sin(phi) / phi, TWO * (ONE - wp.cos(phi)) / p2


@wp.func
def coef_b2(p2: wp.float64):
    """b2 = (phi - sin phi)/phi^3."""
    if p2 < SERIES_SWITCH * SERIES_SWITCH:
        return horner6(p2, _B20, _B21, _B22, _B23, _B24, _B25)
    phi = wp.sqrt(p2)
    return (phi - wp.sin(phi)) / (p2 * phi)


@wp.func
def coef_c(p2: wp.float64):
    """c = (1 - alpha/beta)/phi^2."""
    if p2 < SERIES_SWITCH * SERIES_SWITCH:
        return horner6(p2, _C0, _C1, _C2, _C3, _C4, _C5)
    a, b = coef_alpha_beta(p2)
    return (ONE - a / b) / p2


@wp.func
def coef_a2(p2: wp.float64):
    """a2 = (1 + alpha - 2 beta)/(beta phi^4)."""
    if p2 < SERIES_SWITCH * SERIES_SWITCH:
        return horner6(p2, _A20, _A21, _A22, _A23, _A24, _A25)
    a, b = coef_alpha_beta(p2)
    return (ONE + a - TWO * b) / (b * p2 * p2)


@wp.func
def coef_k3k4(p2: wp.float64):
    """k3 = (beta - alpha)/phi^2, k4 = (beta/2 - 3(1 - alpha)/phi^2)/phi^2."""
    if p2 < SERIES_SWITCH * SERIES_SWITCH:
        k3 = horner6(p2, _K30, _K31, _K32, _K33, _K34, _K35)
        k4 = horner6(p2, _K40, _K41, _K42, _K43, _K44, _K45)
        return k3, k4
    a, b = coef_alpha_beta(p2)
    return (b - a) / p2, (HALF * b - f64(3.0) * (ONE - a) / p2) / p2


@wp.func
def coef_da2(p2: wp.float64):
    """da2 = a2'(phi)/phi."""
    if p2 < SERIES_SWITCH * SERIES_SWITCH:
        return horner6(p2, _DA20, _DA21, _DA22, _DA23, _DA24, _DA25)
    phi = wp.sqrt(p2)
    a, b = coef_alpha_beta(p2)
    da = (wp.cos(phi) - a) / phi
    db = (TWO * a - TWO * b) / phi
    num = ONE + a - TWO * b
    den = b * p2 * p2
    dnum = da - TWO * db
    dden = db * p2 * p2 + f64(4.0) * b * p2 * phi
    return (dnum * den - num * dden) / (den * den) / phi


# ---- SO(3) ----


@wp.func
def so3_exp(w: wp.vec3d):
    a, b = coef_alpha_beta(wp.dot(w, w))
    wt = skew(w)
    return eye3() + a * wt + (HALF * b) * (wt * wt)


@wp.func
def so3_log(r: wp.mat33d):
    """Rotation vector of r; robust up to and including phi = pi (Sec. 1.3). The large-angle axis column is picked
    by branches, not by a runtime index (which would put the matrix in local memory on a GPU)."""
    s = HALF * unskew(r - wp.transpose(r))
    cphi = wp.clamp(HALF * (r[0, 0] + r[1, 1] + r[2, 2] - ONE), -ONE, ONE)
    sn = wp.length(s)
    phi = wp.atan2(sn, cphi)
    if phi < f64(1.0e-4):
        return (ONE + phi * phi / f64(6.0)) * s
    if phi < f64(1.5):
        return (phi / sn) * s
    # large angle: axis from the symmetric part, a a^T = (sym(R) - cos I)/(1 - cos), its largest diagonal column
    sym = HALF * (r + wp.transpose(r))
    col = wp.vec3d(sym[0, 0] - cphi, sym[1, 0], sym[2, 0])
    if sym[1, 1] > sym[0, 0]:
        col = wp.vec3d(sym[0, 1], sym[1, 1] - cphi, sym[2, 1])
        if sym[2, 2] > sym[1, 1]:
            col = wp.vec3d(sym[0, 2], sym[1, 2], sym[2, 2] - cphi)
    elif sym[2, 2] > sym[0, 0]:
        col = wp.vec3d(sym[0, 2], sym[1, 2], sym[2, 2] - cphi)
    axis = wp.normalize(col)
    if wp.dot(axis, s) < ZERO:
        axis = -axis
    return phi * axis


@wp.func
def so3_tan(w: wp.vec3d):
    """T_SO3(W) = I - (beta/2) W~ + b2 W~^2."""
    p2 = wp.dot(w, w)
    a, b = coef_alpha_beta(p2)
    wt = skew(w)
    return eye3() - (HALF * b) * wt + coef_b2(p2) * (wt * wt)


@wp.func
def so3_tan_inv(w: wp.vec3d):
    """T_SO3^{-1}(W) = I + W~/2 + c W~^2."""
    wt = skew(w)
    return eye3() + HALF * wt + coef_c(wp.dot(w, w)) * (wt * wt)


# ---- SE(3) ----


@wp.func
def se3(r: wp.mat33d, p: wp.vec3d):
    return wp.mat44d(
        r[0, 0], r[0, 1], r[0, 2], p[0],
        r[1, 0], r[1, 1], r[1, 2], p[1],
        r[2, 0], r[2, 1], r[2, 2], p[2],
        ZERO, ZERO, ZERO, ONE,
    )


@wp.func
def rot(h: wp.mat44d):
    return wp.mat33d(h[0, 0], h[0, 1], h[0, 2], h[1, 0], h[1, 1], h[1, 2], h[2, 0], h[2, 1], h[2, 2])


@wp.func
def pos(h: wp.mat44d):
    return wp.vec3d(h[0, 3], h[1, 3], h[2, 3])


@wp.func
def se3_inv(h: wp.mat44d):
    rt = wp.transpose(rot(h))
    return se3(rt, -(rt * pos(h)))


@wp.func
def se3_exp(x: vec6d):
    """exp(tilde(x)) = [[exp_SO3(W), T_SO3(W)^T U], [0, 1]]."""
    w = ang(x)
    return se3(so3_exp(w), wp.transpose(so3_tan(w)) * lin(x))


@wp.func
def se3_log(h: wp.mat44d):
    """W = log_SO3(R), U = T_SO3^{-T}(W) p."""
    w = so3_log(rot(h))
    u = wp.transpose(so3_tan_inv(w)) * pos(h)
    return twist(u, w)


@wp.func
def adjoint(h: wp.mat44d):
    """Ad_H = [[R, p~ R], [0, R]]."""
    r = rot(h)
    return blocks66(r, skew(pos(h)) * r, wp.mat33d(), r)


@wp.func
def se3_tan(x: vec6d):
    """T_SE3(x), right-trivialised differential of exp (Sec. 1.4)."""
    u = lin(x)
    w = ang(x)
    p2 = wp.dot(w, w)
    a, b = coef_alpha_beta(p2)
    b2 = coef_b2(p2)
    k3, k4 = coef_k3k4(p2)
    wt = skew(w)
    ut = skew(u)
    wt2 = wt * wt
    tw = eye3() - (HALF * b) * wt + b2 * wt2
    tuw = -(HALF * b) * ut + b2 * (ut * wt + wt * ut) + wp.dot(w, u) * (k3 * wt + k4 * wt2)
    return blocks66(tw, tuw, wp.mat33d(), tw)


@wp.func
def se3_tan_inv(x: vec6d):
    """T_SE3^{-1}(x) in closed form (Sec. 1.4)."""
    w = ang(x)
    p2 = wp.dot(w, w)
    return se3_tan_inv_c(x, coef_c(p2), coef_a2(p2))


@wp.func
def se3_tan_inv_c(x: vec6d, c: wp.float64, a2: wp.float64):
    """T_SE3^{-1}(x) with its coefficients c, a2 given (they are even in phi: shared by x and -x)."""
    u = lin(x)
    w = ang(x)
    wt = skew(w)
    ut = skew(u)
    wt2 = wt * wt
    tw = eye3() + HALF * wt + c * wt2
    tuw = HALF * ut + c * (ut * wt + wt * ut) + (a2 * wp.dot(w, u)) * wt2
    return blocks66(tw, tuw, wp.mat33d(), tw)


@wp.func
def _g_helper(w: wp.vec3d, v: wp.vec3d, c: wp.float64, a2: wp.float64):
    """d/dW [T_SO3^{-T}(W) v] = v~/2 + c[(W.v) I + W v^T - 2 v W^T] + a2 (W~^2 v) W^T."""
    wt = skew(w)
    return HALF * skew(v) + c * (wp.dot(w, v) * eye3() + wp.outer(w, v) - TWO * wp.outer(v, w)) + a2 * wp.outer(
        wt * (wt * v), w
    )


@wp.func
def se3_tan_inv_t_deriv(x: vec6d, f: vec6d):
    """D(x, f) = d/dx [T_SE3^{-1}(x)^T f] (Sec. 1.5)."""
    w = ang(x)
    p2 = wp.dot(w, w)
    return se3_tan_inv_t_deriv_c(x, f, coef_c(p2), coef_a2(p2), coef_da2(p2))


@wp.func
def se3_tan_inv_t_deriv_c(x: vec6d, f: vec6d, c: wp.float64, a2: wp.float64, da2: wp.float64):
    """D(x, f) with its coefficients given."""
    u = lin(x)
    w = ang(x)
    n = lin(f)
    m = ang(f)
    wt = skew(w)
    ut = skew(u)
    nt = skew(n)
    wu = wp.dot(w, u)
    wn = wp.dot(w, n)
    w2n = wt * (wt * n)
    d01 = _g_helper(w, n, c, a2)
    d10 = HALF * nt - c * (wt * nt + skew(wt * n)) + a2 * wp.outer(w2n, w)
    d11 = (
        -c * skew(ut * n)
        - c * (ut * nt)
        + a2 * (wp.outer(w2n, u) + wu * (wn * eye3() + wp.outer(w, n) - TWO * wp.outer(n, w)))
        + a2 * wp.outer((wt * ut + ut * wt) * n, w)
        + (da2 * wu) * wp.outer(w2n, w)
        + _g_helper(w, m, c, a2)
    )
    return blocks66(wp.mat33d(), d01, d10, d11)


# ---- issue 16: D(x, f) applied to a vector with vector operations only (no 6x6 D held; beam_elements_cols) ----
@wp.func
def _g_helper_apply(w: wp.vec3d, v: wp.vec3d, y: wp.vec3d, c: wp.float64, a2: wp.float64):
    """_g_helper(w, v, c, a2) y with vector operations only."""
    wy = wp.dot(w, y)
    return HALF * wp.cross(v, y) + c * (wp.dot(w, v) * y + wp.dot(v, y) * w - (TWO * wy) * v) + (a2 * wy) * wp.cross(
        w, wp.cross(w, v)
    )


@wp.func
def se3_tan_inv_t_deriv_apply(x: vec6d, f: vec6d, y: vec6d, c: wp.float64, a2: wp.float64, da2: wp.float64):
    """D(x, f) y (se3_tan_inv_t_deriv_c applied to y, Sec. 1.5) with vector operations only, no 3x3 or 6x6
    temporaries: [d01 y_w; d10 y_u + d11 y_w]."""
    u = lin(x)
    w = ang(x)
    n = lin(f)
    m = ang(f)
    yu = lin(y)
    yw = ang(y)
    wu = wp.dot(w, u)
    wn = wp.dot(w, n)
    w2n = wp.cross(w, wp.cross(w, n))
    wyw = wp.dot(w, yw)
    top = _g_helper_apply(w, n, yw, c, a2)
    d10 = HALF * wp.cross(n, yu) - c * (wp.cross(w, wp.cross(n, yu)) + wp.cross(wp.cross(w, n), yu)) + (
        a2 * wp.dot(w, yu)
    ) * w2n
    d11 = (
        -c * wp.cross(wp.cross(u, n), yw)
        - c * wp.cross(u, wp.cross(n, yw))
        + a2 * (wp.dot(u, yw) * w2n + wu * (wn * yw + wp.dot(n, yw) * w - (TWO * wyw) * n))
        + (a2 * wyw) * (wp.cross(w, wp.cross(u, n)) + wp.cross(u, wp.cross(w, n)))
        + (da2 * wu * wyw) * w2n
        + _g_helper_apply(w, m, yw, c, a2)
    )
    return twist(top, d10 + d11)
