"""Damped (complex) modes of the constrained system at a pose (docs/derivatives.md): with dx = N y on the null space
of B (drives held),

    (N^T M N) y'' + (N^T C N) y' + (N^T K N) y = 0,   y = z exp(s t),

so s are the eigenvalues of the pencil A - s E with A = [[0, I], [-K_r, -C_r]], E = [[I, 0], [0, M_r]]. C holds
the joints' viscous damping and the gyroscopic terms of a moving state. The pencil is solved shifted and inverted,
E z = mu (A - shift E) z, s = shift + 1/mu, with the real shift -sqrt(sigma) of the undamped solve (modes.py), so
that the lowest modes keep their relative accuracy. Each complex pair is listed once (Im s > 0); a real s (an
overdamped or purely decaying motion) is listed as it is. frequency = |s| / (2 pi) (the undamped natural frequency
of a mode), damping ratio = -Re s / |s|.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from flexwarp.derivatives.linearize import Linearization, linearize
from flexwarp.derivatives.modes import RIGID_TOL, _generalized_eigh, _shift_invert
from flexwarp.errors import InputError
from flexwarp.model import Model, State


@dataclass
class DampedModes:
    """Damped modes of B instances (module docstring); k = count, ascending |s|.

    Attributes:
      eigenvalues: s [1/s], complex (B, k); NaN where an instance has fewer than k modes.
      frequencies: |s| / (2 pi) [Hz], (B, k).
      damping_ratio: -Re s / |s| [-], (B, k) (0 undamped, 1 a real, decaying s; negative: growing).
      shapes: displacement part of the modes in the tangent space, complex (B, nq, k).
      n_rigid: modes with |s| <= sqrt(rigid_tol sigma) (free rigid motions), left out, (B,).
    """

    eigenvalues: np.ndarray
    frequencies: np.ndarray
    damping_ratio: np.ndarray
    shapes: np.ndarray
    n_rigid: np.ndarray


def _reduced(lin: Linearization, i):
    jac = lin.B[i]
    basis = scipy.linalg.null_space(jac) if jac.shape[0] else np.eye(lin.nq)
    return basis, [basis.T @ a[i] @ basis for a in (lin.M, lin.C, lin.K)]


def _instance(lin: Linearization, i, count, rigid_tol):
    basis, (mr, cr, kr) = _reduced(lin, i)
    r = mr.shape[0]
    sym = lambda a: 0.5 * (a + a.T)  # noqa: E731
    w2, _ = _generalized_eigh(sym(kr), sym(mr))
    sigma = _shift_invert(sym(kr), sym(mr), w2, count)[2]
    shift = -np.sqrt(sigma)
    a = np.block([[np.zeros((r, r)), np.eye(r)], [-kr, -cr]])
    e = np.block([[np.eye(r), np.zeros((r, r))], [np.zeros((r, r)), mr]])
    mu, z = scipy.linalg.eig(e, a - shift * e)
    keep = np.isfinite(mu) & (np.abs(mu) > 1e-300)
    s, z = shift + 1.0 / mu[keep], z[:, keep]
    rigid = np.abs(s) <= np.sqrt(rigid_tol * sigma)
    listed = ~rigid & (s.imag >= -1e-12 * np.abs(s))
    idx = np.flatnonzero(listed)
    idx = idx[np.argsort(np.abs(s[idx]), kind="stable")][:count]
    ev = np.full(count, np.nan + 0j)
    shapes = np.full((lin.nq, count), np.nan + 0j)
    ev[: idx.size] = s[idx]
    shapes[:, : idx.size] = basis @ z[:r, idx]
    return ev, shapes, int(rigid.sum())


def damped_modes_of(lin: Linearization, count: int = 6, rigid_tol: float = RIGID_TOL) -> DampedModes:
    """Damped modes from a Linearization (see damped_modes)."""
    out = [_instance(lin, i, count, rigid_tol) for i in range(lin.M.shape[0])]
    s = np.array([o[0] for o in out])
    mag = np.abs(s)
    return DampedModes(eigenvalues=s, frequencies=mag / (2 * np.pi), damping_ratio=-s.real / mag,
                       shapes=np.array([o[1] for o in out]), n_rigid=np.array([o[2] for o in out]))


def damped_modes(model: Model, state: State, count: int = 6, rigid_tol: float = RIGID_TOL) -> DampedModes:
    """Complex eigenvalues, natural frequencies [Hz], damping ratios and shapes of every instance's constrained
    system at its current state (module docstring)."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise InputError(f"damped_modes: count must be an integer >= 1, got {count!r}")
    return damped_modes_of(linearize(model, state), int(count), rigid_tol)
