"""Robustness cases of the static solvers (issue 17; formulation Sec. 11): a stiff-axial cantilever under a tip
dead force against the elastica (Bisshopp & Drucker 1945, computed with SciPy's solve_bvp), and the snap-through
of a pin-jointed von Mises truss against its closed form. tests/test_static_globalized.py and
bench/static_robustness.py use the same scenes and references."""
from __future__ import annotations

import math

import numpy as np

from flexwarp.builder import SceneBuilder
from flexwarp.sections import Section


def elastica_tip(alpha: float, continuation: int = 8) -> np.ndarray:
    """Tip (x, y) / L of the inextensible, unshearable elastica clamped at s = 0 under a transverse tip dead force
    alpha = P L^2 / EI (along -y): theta'' = alpha cos(theta), theta(0) = 0, theta'(1) = 0, x' = cos(theta),
    y' = sin(theta), by solve_bvp continued in alpha."""
    from scipy.integrate import solve_bvp

    s = np.linspace(0, 1, 201)
    guess = np.vstack([np.zeros_like(s), np.zeros_like(s), s, np.zeros_like(s)])
    sol = None
    for a in np.linspace(alpha / continuation, alpha, continuation):
        sol = solve_bvp(lambda s, u, a=a: np.vstack([u[1], a * np.cos(u[0]), np.cos(u[0]), np.sin(u[0])]),
                        lambda u0, u1: np.array([u0[0], u1[1], u0[2], u0[3]]), s,
                        guess if sol is None else sol.sol(s), tol=1e-9, bc_tol=1e-12, max_nodes=100000)
        if not sol.success:
            raise RuntimeError(f"elastica BVP did not converge at alpha = {a}: {sol.message}")
    return np.array([sol.y[2, -1], sol.y[3, -1]])


def stiff_cantilever(elements: int, p: float = 10.0, ratio: float = 1e7):
    """Clamped cantilever, L = 1 m along x, EI = 1 N m^2, EA = ratio N (GA = EA / 2.6, GJ = 1), tip dead force
    p N along -y (so P L^2 / EI = p). Returns (builder, beam)."""
    b = SceneBuilder(gravity=(0, 0, 0))
    k = np.diag([ratio, ratio / 2.6, ratio / 2.6, 1.0, 1.0, 1.0])
    beam = b.add_beam((0, 0, 0), (1.0, 0, 0), elements, Section.user(k, np.eye(6)), None)
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    b.add_load(beam.last, force=(0, -p, 0))
    return b, beam


TRUSS_HALF_SPAN, TRUSS_RISE, TRUSS_EA = 1.0, 0.1, 1e4  # m, m, N
TRUSS_BAR = math.hypot(TRUSS_HALF_SPAN, TRUSS_RISE)


def truss_load(w):
    """Apex load [N] of the two-bar von Mises truss in equilibrium at apex deflection w [m] (bars of constant
    axial stiffness in engineering strain, the SE(3) element's measure for a straight bar):
    P = 2 EA (L0 - L) / L0 (h - w) / L, L = sqrt(a^2 + (h - w)^2)."""
    ln = np.hypot(TRUSS_HALF_SPAN, TRUSS_RISE - np.asarray(w))
    return 2 * TRUSS_EA * (TRUSS_BAR - ln) / TRUSS_BAR * (TRUSS_RISE - np.asarray(w)) / ln


def truss_limit():
    """(w, P) of the truss's first limit point (dP/dw = 0)."""
    from scipy.optimize import brentq

    w = brentq(lambda w: truss_load(w + 1e-7) - truss_load(w - 1e-7), 1e-3 * TRUSS_RISE, TRUSS_RISE)
    return w, float(truss_load(w))


def truss_far_branch(p: float) -> float:
    """Apex deflection [m] on the far (inverted) branch where the load is p > 0."""
    from scipy.optimize import brentq

    return brentq(lambda w: truss_load(w) - p, 2 * TRUSS_RISE, 50 * TRUSS_RISE)


def von_mises_truss(p: float):
    """Two bars (one SE(3) element each) from the pinned supports (-a, 0), (a, 0) to the apex (0, h), pinned to
    each other there (revolute joints about z), apex dead load p N along -y. Returns (builder, apex node)."""
    a, h = TRUSS_HALF_SPAN, TRUSS_RISE
    b = SceneBuilder(gravity=(0, 0, 0))
    sec = Section.user(np.diag([TRUSS_EA, TRUSS_EA, TRUSS_EA, 1.0, 1.0, 1.0]), np.eye(6))
    left = b.add_beam((-a, 0, 0), (0, h, 0), 1, sec, None)
    right = b.add_beam((a, 0, 0), (0, h, 0), 1, sec, None)
    b.add_joint("revolute", None, left.first, position=(-a, 0, 0))
    b.add_joint("revolute", None, right.first, position=(a, 0, 0))
    b.add_joint("revolute", left.last, right.last, position=(0, h, 0))
    b.add_load(left.last, force=(0, -p, 0))
    return b, left.last
