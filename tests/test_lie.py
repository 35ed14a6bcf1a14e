"""SE(3) operators against matrix exponentials, series and finite differences (formulation Sec. 1, 8.1)."""
import math

import numpy as np
from lie_probe import run_lie, run_so3_log
from scipy.linalg import expm
from se3ref import hat, skew, tilde

ANGLES = [1e-9, 1e-5, 0.1, 0.2, 0.249, 0.251, 0.3, 1.0, 2.5, 3.0]


def tan_series(x, terms=60):
    """T(x) = sum_k (-hat x)^k / (k+1)!"""
    h = -hat(x)
    out = np.zeros((6, 6))
    p = np.eye(6)
    for k in range(terms):
        out += p / math.factorial(k + 1)
        p = p @ h
    return out


def samples(rng, angles=ANGLES, per=3):
    xs = []
    for phi in angles:
        for _ in range(per):
            w = rng.normal(size=3)
            w *= phi / np.linalg.norm(w)
            u = rng.normal(size=3)
            xs.append(np.concatenate([u, w]))
    xs = np.array(xs)
    return xs, rng.normal(size=xs.shape)


def test_exp_matches_matrix_exponential(rng, device):
    xs, fs = samples(rng)
    out = run_lie(device, xs, fs)
    for x, h in zip(xs, out["exp"]):
        np.testing.assert_allclose(h, expm(tilde(x)), atol=1e-14, rtol=0)


def test_log_inverts_exp(rng, device):
    xs, fs = samples(rng)
    out = run_lie(device, xs, fs)
    np.testing.assert_allclose(out["log"], xs, atol=1e-11, rtol=0)


def test_so3_log_near_pi(rng, device):
    rots, ws = [], []
    for phi in [np.pi - 1e-12, np.pi - 1e-7, np.pi - 1e-3, 3.0, 1.5, 1.49, 1e-5]:
        w = rng.normal(size=3)
        w *= phi / np.linalg.norm(w)
        rots.append(expm(skew(w)))
        ws.append(w)
    got = run_so3_log(device, np.array(rots))
    for w, g in zip(ws, got):
        np.testing.assert_allclose(expm(skew(g)), expm(skew(w)), atol=1e-12)
        assert np.linalg.norm(g) <= np.pi + 1e-12
        if np.linalg.norm(w) < np.pi - 1e-6:
            np.testing.assert_allclose(g, w, atol=1e-9)


def test_tangent_closed_form_vs_series_and_inverse(rng, device):
    xs, fs = samples(rng)
    out = run_lie(device, xs, fs)
    for x, t, ti in zip(xs, out["tan"], out["tan_inv"]):
        np.testing.assert_allclose(t, tan_series(x), atol=1e-13)
        np.testing.assert_allclose(ti @ t, np.eye(6), atol=1e-12)
        # T^{-1}(-x) = T^{-1}(x) - hat(x)
    xm = run_lie(device, -xs, fs)
    for x, ti, tim in zip(xs, out["tan_inv"], xm["tan_inv"]):
        np.testing.assert_allclose(tim, ti - hat(x), atol=1e-12)


def test_tangent_is_differential_of_exp(rng, device):
    """exp(x + e dx) = exp(x) exp(e T(x) dx) + O(e^2), checked by central differences."""
    xs, fs = samples(rng, per=1)
    out = run_lie(device, xs, fs)
    e = 1e-6
    for x, h, t in zip(xs, out["exp"], out["tan"]):
        dx = rng.normal(size=6)
        hp, hm = expm(tilde(x + e * dx)), expm(tilde(x - e * dx))
        lhs = np.linalg.inv(h) @ (hp - hm) / (2 * e)
        np.testing.assert_allclose(lhs, tilde(t @ dx), atol=1e-8)


def test_hat_check_adjoint_identities(rng, device):
    xs, fs = samples(rng, per=1)
    out = run_lie(device, xs, fs)
    for x, f, hh, ch, ad, h in zip(xs, fs, out["hat"], out["check"], out["adj"], out["exp"]):
        np.testing.assert_allclose(hh, hat(x), atol=0)
        np.testing.assert_allclose(hh.T @ f, ch @ x, atol=1e-13)
        np.testing.assert_allclose(ch, -ch.T, atol=0)
        y = rng.normal(size=6)
        np.testing.assert_allclose(h @ expm(tilde(y)) @ np.linalg.inv(h), expm(tilde(ad @ y)), atol=1e-11)


def test_derivative_of_tinv_transpose_times_f(rng, device):
    """D(x, f) = d/dx [T^{-1}(x)^T f] against central differences, across the series switch."""
    xs, fs = samples(rng, angles=[1e-5, 0.1, 0.24, 0.26, 1.0, 2.0, 3.0], per=2)
    out = run_lie(device, xs, fs)
    e = 1e-6
    for x, f, d in zip(xs, fs, out["dtinv"]):
        fd = np.zeros((6, 6))
        for j in range(6):
            dx = np.zeros(6)
            dx[j] = e
            pp = run_lie(device, np.array([x + dx]), np.array([f]))["tan_inv"][0]
            mm = run_lie(device, np.array([x - dx]), np.array([f]))["tan_inv"][0]
            fd[:, j] = (pp.T @ f - mm.T @ f) / (2 * e)
        np.testing.assert_allclose(d, fd, atol=1e-7 * (1 + np.abs(fd).max()))
