"""Consistent SE(3) beam inertia (formulation Sec. 2.4 (c)) against independent NumPy evaluations:
closed forms at the straight reference, expm-based quadrature of int Q^T M Q ds, finite differences,
rigid-body Newton-Euler and the Euler-Lagrange equations of the element kinetic energy."""
import numpy as np
from beam_inertia_probe import run_inertia, run_section
from scipy.linalg import expm
from se3ref import hat, skew, tilde


def adjoint(h):
    r, p = h[:3, :3], h[:3, 3]
    m = np.zeros((6, 6))
    m[:3, :3] = r
    m[:3, 3:] = skew(p) @ r
    m[3:, 3:] = r
    return m


def tan(x):
    """T(x) = sum_k (-hat x)^k/(k+1)! = phi_1(-hat x), from the exponential of an augmented matrix."""
    a = np.zeros((12, 12))
    a[:6, :6] = -hat(x)
    a[:6, 6:] = np.eye(6)
    return expm(a)[:6, 6:]


def q_mat(sig, d):
    ts = sig * tan(sig * d) @ np.linalg.inv(tan(d))
    return np.hstack([np.eye(6) - ts, ts])


def p_mat(d):
    return np.hstack([-np.linalg.inv(tan(-d)), np.linalg.inv(tan(d))])


def gauss01(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def mass_numpy(d, length, mcs, n=24):
    sig, w = gauss01(n)
    out = np.zeros((12, 12))
    for s, wk in zip(sig, w):
        q = q_mat(s, d)
        out += wk * length * q.T @ mcs @ q
    return out


def section_mass(rng):
    """SPD, fully populated 6x6 sectional mass (offset centroid + rotated principal axes)."""
    rho_a = 2.7
    c = np.array([0.0, 0.03, -0.02])
    j = np.diag([0.05, 0.02, 0.03])
    rr = expm(skew(rng.normal(size=3) * 0.3))
    j = rr @ j @ rr.T
    m = np.zeros((6, 6))
    m[:3, :3] = rho_a * np.eye(3)
    m[:3, 3:] = -rho_a * skew(c)
    m[3:, :3] = rho_a * skew(c)
    m[3:, 3:] = j - rho_a * skew(c) @ skew(c)
    return m


def bent(rng, length, phi):
    w = rng.normal(size=3)
    w *= phi / np.linalg.norm(w)
    u = np.array([length, 0.0, 0.0]) + 0.05 * length * rng.normal(size=3)
    return np.concatenate([u, w])


PHIS = [0.0, 1e-3, 0.2, 0.26, 0.49, 0.51, 1.0]


def test_reference_mass_closed_form(rng, device):
    for length in [0.35, 1.0, 2.5]:
        for mcs in [np.diag([2.0, 2.0, 2.0, 0.3, 0.1, 0.2]), section_mass(rng)]:
            d0 = np.array([length, 0, 0, 0, 0, 0.0])
            h0 = hat(d0)
            ref_aa = length * (mcs / 3 - (h0.T @ mcs + mcs @ h0) / 24 + h0.T @ mcs @ h0 / 120)
            ref_ab = length * (mcs / 6 + (mcs @ h0 - h0.T @ mcs) / 24 - h0.T @ mcs @ h0 / 120)
            ref_bb = length * (mcs / 3 + (h0.T @ mcs + mcs @ h0) / 24 + h0.T @ mcs @ h0 / 120)
            _, m, _ = run_inertia(device, d0, length, mcs, rng.normal(size=12), rng.normal(size=12))
            m = m[0]
            scale = np.abs(m).max()
            np.testing.assert_allclose(m[:6, :6], ref_aa, atol=1e-13 * scale, rtol=0)
            np.testing.assert_allclose(m[:6, 6:], ref_ab, atol=1e-13 * scale, rtol=0)
            np.testing.assert_allclose(m[6:, :6], ref_ab.T, atol=1e-13 * scale, rtol=0)
            np.testing.assert_allclose(m[6:, 6:], ref_bb, atol=1e-13 * scale, rtol=0)


def test_mass_matches_numpy_quadrature(rng, device):
    length = 1.3
    mcs = section_mass(rng)
    for phi in PHIS:
        d = bent(rng, length, phi)
        _, m, _ = run_inertia(device, d, length, mcs, rng.normal(size=12), rng.normal(size=12))
        # same 5-point Gauss-Legendre rule: the implementation (to roundoff)
        ref5 = mass_numpy(d, length, mcs, n=5)
        np.testing.assert_allclose(m[0], ref5, atol=1e-14 * np.abs(ref5).max(), rtol=0)
        # converged 24-point integral: the 5-point quadrature error, ~1e-9 of max |M| at 1 rad
        ref = mass_numpy(d, length, mcs)
        np.testing.assert_allclose(m[0], ref, atol=3e-9 * np.abs(ref).max(), rtol=0)
        np.testing.assert_allclose(m[0], m[0].T, atol=1e-14 * np.abs(ref).max(), rtol=0)
        assert np.linalg.eigvalsh(0.5 * (m[0] + m[0].T)).min() > 0


def test_force_derivatives_finite_difference(rng, device):
    """df/dvdot = M (f is linear in vdot) and C_T = df/dv (f is quadratic in v: central FD is exact)."""
    length = 0.9
    mcs = section_mass(rng)
    n = len(PHIS)
    ds = np.array([bent(rng, length, phi) for phi in PHIS])
    v = rng.normal(size=(n, 12))
    a = rng.normal(size=(n, 12))
    f0, m0, c0 = run_inertia(device, ds, length, mcs, v, a)
    h = 1e-3
    dv_plus, dv_minus, da_plus, da_minus = [], [], [], []
    for i in range(n):
        for k in range(12):
            e = np.zeros(12)
            e[k] = h
            dv_plus.append((ds[i], v[i] + e, a[i]))
            dv_minus.append((ds[i], v[i] - e, a[i]))
            da_plus.append((ds[i], v[i], a[i] + e))
            da_minus.append((ds[i], v[i], a[i] - e))
    batch = dv_plus + dv_minus + da_plus + da_minus
    fb, _, _ = run_inertia(device, np.array([b[0] for b in batch]), length, mcs,
                           np.array([b[1] for b in batch]), np.array([b[2] for b in batch]))
    nk = 12 * n
    fd_v = (fb[:nk] - fb[nk:2 * nk]) / (2 * h)
    fd_a = (fb[2 * nk:3 * nk] - fb[3 * nk:]) / (2 * h)
    for i in range(n):
        jac_v = fd_v[12 * i:12 * (i + 1)].T
        jac_a = fd_a[12 * i:12 * (i + 1)].T
        np.testing.assert_allclose(jac_a, m0[i], atol=1e-10 * np.abs(m0[i]).max(), rtol=0)
        np.testing.assert_allclose(c0[i], jac_v, atol=1e-10 * np.abs(jac_v).max(), rtol=0)


def test_rigid_motion_newton_euler(rng, device):
    """ddot = 0: v_B = Ad_{exp(-d)} v_A, vdot_B = Ad_{exp(-d)} vdot_A. The element moves rigidly and the
    nodal forces, reduced to node A, equal M_A vdot_A - hat(v_A)^T M_A v_A with M_A the rigid mass matrix
    of the curved element about frame A, from the section poses exp(sig d) (quadrature, 40 points)."""
    length = 1.1
    mcs = section_mass(rng)
    for phi in PHIS:
        d = bent(rng, length, phi)
        ad_ba = adjoint(expm(-tilde(d)))  # Ad_{exp(-d)}
        va, aa = rng.normal(size=6), rng.normal(size=6)
        v = np.concatenate([va, ad_ba @ va])
        a = np.concatenate([aa, ad_ba @ aa])
        f, _, _ = run_inertia(device, d, length, mcs, v, a)
        f = f[0]
        got = f[:6] + ad_ba.T @ f[6:]
        # 5 points: same rule as the element (identity holds section by section); 40: converged
        # (difference = 5-point quadrature error, ~1e-9 at 1 rad)
        for npts, tol in [(5, 1e-13), (40, 3e-9)]:
            sig, w = gauss01(npts)
            m_a = np.zeros((6, 6))
            for s, wk in zip(sig, w):
                ad_s = adjoint(expm(-tilde(s * d)))  # section velocity = Ad_{exp(-sig d)} v_A
                m_a += wk * length * ad_s.T @ mcs @ ad_s
            ref = m_a @ aa - hat(va).T @ m_a @ va
            np.testing.assert_allclose(got, ref, atol=tol * np.abs(ref).max(), rtol=0)
        # each section has zero strain rate: Qdot v = 0 everywhere
        sig = np.linspace(0.0, 1.0, 5)
        _, qdv = run_section(device, sig, np.tile(d, (5, 1)), np.tile(v, (5, 1)))
        assert np.abs(qdv).max() < 1e-13 * np.abs(v).max()


def test_qdot_v_time_finite_difference(rng, device):
    """Qdot v = d/dt [Q(sig, d + t ddot) v] at t = 0, ddot = P(d) v (4th-order central FD, NumPy Q)."""
    length = 1.2
    h = 1e-3
    sigs = np.array([0.0, 0.05, 0.3, 0.5, 0.77, 1.0])
    for phi in PHIS:
        d = bent(rng, length, phi)
        v = rng.normal(size=12)
        dd = p_mat(d) @ v
        q, qdv = run_section(device, sigs, np.tile(d, (len(sigs), 1)), np.tile(v, (len(sigs), 1)))
        for i, s in enumerate(sigs):
            qv = [q_mat(s, d + t * dd) @ v for t in (-2 * h, -h, h, 2 * h)]
            ref = (qv[0] - 8 * qv[1] + 8 * qv[2] - qv[3]) / (12 * h)
            np.testing.assert_allclose(q[i], q_mat(s, d), atol=1e-13, rtol=0)
            # FD truncation/roundoff ~1e-12 relative; the analytic Qdot v agrees to that level
            np.testing.assert_allclose(qdv[i], ref, atol=1e-10 * np.abs(v).max(), rtol=0)


def test_euler_lagrange_of_kinetic_energy(rng, device):
    """f_iner = d/dt(M(d) v) - diag(hat(v_A), hat(v_B))^T M v - P(d)^T dK/dd with K = v^T M(d) v / 2,
    M(d) from the NumPy quadrature, d-derivatives by 4th-order central FD. The identity holds section by
    section, hence for any quadrature rule: the NumPy M uses the element's 5-point rule, so the check is
    not blurred by the quadrature error (checked in test_mass_matches_numpy_quadrature)."""
    length = 0.8
    mcs = section_mass(rng)
    h = 1e-3
    for phi in [0.0, 0.3, 1.0, 1.5]:
        d = bent(rng, length, phi)
        v, a = rng.normal(size=12), rng.normal(size=12)
        f, _, _ = run_inertia(device, d, length, mcs, v, a)

        def dmass(direction, d=d):
            ms = [mass_numpy(d + t * direction, length, mcs, n=5) for t in (-2 * h, -h, h, 2 * h)]
            return (ms[0] - 8 * ms[1] + 8 * ms[2] - ms[3]) / (12 * h)

        pm = p_mat(d)
        m = mass_numpy(d, length, mcs, n=5)
        mdot = dmass(pm @ v)
        grad = np.array([0.5 * v @ dmass(e) @ v for e in np.eye(6)])
        hv = np.zeros((12, 12))
        hv[:6, :6] = hat(v[:6])
        hv[6:, 6:] = hat(v[6:])
        ref = m @ a + mdot @ v - hv.T @ m @ v - pm.T @ grad
        np.testing.assert_allclose(f[0], ref, atol=1e-10 * np.abs(ref).max(), rtol=0)
        # power balance: v . f = dK/dt
        assert abs(v @ f[0] - (v @ m @ a + 0.5 * v @ mdot @ v)) < 1e-10 * np.abs(ref).max() * np.abs(v).max()
