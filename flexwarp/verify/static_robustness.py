"""Robustness cases of the static solvers (issue 17; formulation Sec. 14): a stiff-axial cantilever under a tip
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


# Williams' toggle frame (Williams 1964; the geometry and stiffness used across the arc-length literature, in
# inches and pounds): two clamped members of span a and rise h, rigidly joined at the apex, apex load P
TOGGLE_HALF_SPAN, TOGGLE_RISE, TOGGLE_EA, TOGGLE_EI = 12.943, 0.386, 1.885e6, 9.27e3
TOGGLE_GA = TOGGLE_EA / 2.6


def toggle_load(ws, tol: float = 1e-9) -> np.ndarray:
    """Apex load P(w) of the toggle frame at apex deflections ws (increasing from 0), from the planar Reissner
    beam equations of one member (extensible, shearable; by symmetry the apex neither turns nor moves sideways),
    x' = (1 + eps) cos(th) - gam sin(th), y' = (1 + eps) sin(th) + gam cos(th), th' = M / EI,
    M' = -(x' n_y - y' n_x), eps = n . t / EA, gam = n . n_perp / GA, with the constant internal force n as unknown
    parameters: clamped at (0, 0), apex at (a, h - w) with its initial slope; P = -2 n_y (SciPy solve_bvp,
    continued in w)."""
    from scipy.integrate import solve_bvp

    a, h = TOGGLE_HALF_SPAN, TOGGLE_RISE
    length, th0 = math.hypot(a, h), math.atan2(h, a)

    def rhs(s, u, p):
        c, sn = np.cos(u[2]), np.sin(u[2])
        eps = (p[0] * c + p[1] * sn) / TOGGLE_EA
        gam = (-p[0] * sn + p[1] * c) / TOGGLE_GA
        xp, yp = (1 + eps) * c - gam * sn, (1 + eps) * sn + gam * c
        return np.vstack([xp, yp, u[3] / TOGGLE_EI, -(xp * p[1] - yp * p[0])])

    s = np.linspace(0, length, 101)
    sol = None
    out = []
    for w in ws:
        def bc(u0, u1, p, w=w):
            return np.array([u0[0], u0[1], u0[2] - th0, u1[0] - a, u1[1] - (h - w), u1[2] - th0])
        guess = np.vstack([s * math.cos(th0), s * math.sin(th0), np.full_like(s, th0), np.zeros_like(s)])
        sol = solve_bvp(rhs, bc, s, guess if sol is None else sol.sol(s), np.zeros(2) if sol is None else sol.p,
                        tol=tol, bc_tol=1e-12, max_nodes=100000)
        if not sol.success:
            raise RuntimeError(f"toggle BVP did not converge at w = {w}: {sol.message}")
        out.append(-2 * sol.p[1])
    return np.array(out)


def toggle_frame(elements: int, p: float):
    """The toggle frame of SE(3) beams: `elements` per member, clamped (rigid joints to the ground), welded at the
    apex (a rigid joint), apex dead load p along -y. Returns (builder, apex node)."""
    a, h = TOGGLE_HALF_SPAN, TOGGLE_RISE
    b = SceneBuilder(gravity=(0, 0, 0))
    sec = Section.user(np.diag([TOGGLE_EA, TOGGLE_GA, TOGGLE_GA, 1e4, TOGGLE_EI, TOGGLE_EI]), np.eye(6))
    left = b.add_beam((-a, 0, 0), (0, h, 0), elements, sec, None)
    right = b.add_beam((a, 0, 0), (0, h, 0), elements, sec, None)
    b.add_joint("rigid", None, left.first, position=(-a, 0, 0))
    b.add_joint("rigid", None, right.first, position=(a, 0, 0))
    b.add_joint("rigid", left.last, right.last, position=(0, h, 0))
    b.add_load(left.last, force=(0, -p, 0))
    return b, left.last
