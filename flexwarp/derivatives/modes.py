"""Natural frequencies and mode shapes of the constrained system at a pose (docs/derivatives.md).

With the linearisation M dvdot + K dx + B^T dlambda = 0, B dx = 0 (drives held, damping left out), the motions
that keep the constraints are dx = N y with N an orthonormal basis of the null space of B; the frequencies solve
the symmetric generalized eigenproblem

    (N^T K N) y = omega^2 (N^T M N) y

(K and M symmetrised; their asymmetry is reported: K is symmetric at an equilibrium). The lowest eigenpairs are
refined by a shift-invert solve, M y = mu (K + sigma M) y with sigma at the scale of the wanted omega^2: the direct
solve's round-off is eps max|omega^2|, and the tiny rotary inertia of slender beam nodes puts the largest
omega^2 some 1e13 above the lowest. |omega^2| <= rigid_tol sigma marks a rigid-body (zero-frequency) mode:
counted in n_rigid and left out of the listed modes unless include_rigid. A negative omega^2 (an unstable
equilibrium) is listed as a negative frequency -sqrt(-omega^2) / (2 pi).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from flexwarp.derivatives.linearize import Linearization, linearize
from flexwarp.errors import InputError
from flexwarp.model import Model, State

RIGID_TOL = 1e-9
"""|omega^2| <= RIGID_TOL sigma (sigma: the shift, at the scale of the listed modes' omega^2) is a rigid-body mode
(round-off leaves rigid modes near 1e-15 sigma)."""


@dataclass
class Modes:
    """Modes of B instances at a pose (module docstring); k = count.

    Attributes:
      frequencies: natural frequencies [Hz], (B, k), ascending; negative = unstable (-sqrt(-omega^2)/(2 pi)); NaN
        where an instance has fewer than k modes.
      omega2: eigenvalues omega^2 [1/s^2], (B, k).
      shapes: mode shapes in the tangent space (node twists [m, rad], then joint coordinates), mass-normalised
        (shape^T M shape = 1), (B, nq, k).
      rigid: True where a listed mode is a rigid-body mode (include_rigid only), (B, k).
      n_rigid: rigid-body modes found per instance, (B,).
      n_dof: degrees of freedom of the constrained system (dimension of the null space of B), (B,).
      residual_norm: max |r| at the pose [N, N m] (not small: the pose is no equilibrium), (B,).
      asymmetry: |N^T K N - (N^T K N)^T| / |N^T K N| (Frobenius), (B,).
      labels: names of the nq unknowns.
    """

    frequencies: np.ndarray
    omega2: np.ndarray
    shapes: np.ndarray
    rigid: np.ndarray
    n_rigid: np.ndarray
    n_dof: np.ndarray
    residual_norm: np.ndarray
    asymmetry: np.ndarray
    labels: list

    def node_shapes(self, n_node: int) -> np.ndarray:
        """Node parts of the mode shapes, (B, k, nn, 6) [dU; dtheta]."""
        b, _, k = self.shapes.shape
        return np.moveaxis(self.shapes[:, : 6 * n_node], 2, 1).reshape(b, k, n_node, 6)

    def table(self, instance: int = 0) -> str:
        """Text table of one instance's modes: number, frequency [Hz], omega [rad/s], dominant unknown."""
        lines = [f"{'mode':>4}  {'f [Hz]':>14}  {'omega [rad/s]':>14}  dominant unknown"]
        for i, f in enumerate(self.frequencies[instance]):
            if np.isnan(f):
                continue
            shape = self.shapes[instance, :, i]
            tag = " (rigid)" if self.rigid[instance, i] else ""
            lines.append(f"{i + 1:>4}  {f:>14.6g}  {2 * np.pi * f:>14.6g}  "
                         f"{self.labels[int(np.argmax(np.abs(shape)))]}{tag}")
        lines.append(f"degrees of freedom {int(self.n_dof[instance])}, rigid-body modes {int(self.n_rigid[instance])}, "
                     f"max |residual| {self.residual_norm[instance]:.3g}")
        return "\n".join(lines)


def _generalized_eigh(kr, mr):
    """All eigenpairs of kr y = w2 mr y, y^T mr y = 1 (eig where mr is singular: infinite eigenvalues dropped)."""
    try:
        return scipy.linalg.eigh(kr, mr)
    except np.linalg.LinAlgError:
        w2, y = scipy.linalg.eig(kr, mr)
        keep = np.isfinite(w2)
        w2, y = w2[keep].real, y[:, keep].real
        y = y / np.sqrt(np.einsum("ik,ij,jk->k", y, mr, y))
        order = np.argsort(w2)
        return w2[order], y[:, order]


def _shift_invert(kr, mr, w2, count):
    """Refines the lowest eigenpairs: mr y = mu (kr + sigma mr) y, w2 = 1/mu - sigma, with sigma at the scale of
    the wanted modes (the direct problem's round-off is eps max|w2|, some 1e13 above the lowest w2 of a slender
    beam with lumped rotary inertia). Returns (w2, y, sigma), or the direct ones where kr + sigma mr is not SPD."""
    low = np.abs(w2[: count + 6])
    sigma = max(float(low.max()) if low.size else 0.0, 2.0 * max(0.0, -float(w2.min(initial=0.0))), 1e-300)
    try:
        mu, y = scipy.linalg.eigh(mr, kr + sigma * mr)
    except np.linalg.LinAlgError:
        return w2, _mass_normalised(_generalized_eigh(kr, mr)[1], mr), sigma
    mu, y = mu[::-1], y[:, ::-1]  # largest mu = lowest w2
    keep = mu > 0
    w2r = 1.0 / mu[keep] - sigma
    return w2r, _mass_normalised(y[:, keep], mr), sigma


def _mass_normalised(y, mr):
    return y / np.sqrt(np.abs(np.einsum("ik,ij,jk->k", y, mr, y)))


def _instance_modes(mass, stiff, jac, count, include_rigid, rigid_tol):
    """(omega2 (k,), shapes (nq, k), rigid (k,), n_rigid, n_dof, asymmetry) of one instance."""
    nq = mass.shape[0]
    basis = scipy.linalg.null_space(jac) if jac.shape[0] else np.eye(nq)
    kr, mr = basis.T @ stiff @ basis, basis.T @ mass @ basis
    asym = np.linalg.norm(kr - kr.T) / max(np.linalg.norm(kr), 1e-300)
    kr, mr = 0.5 * (kr + kr.T), 0.5 * (mr + mr.T)
    w2, y = _generalized_eigh(kr, mr)
    w2, y, sigma = _shift_invert(kr, mr, w2, count)
    order = np.argsort(w2)
    w2, y = w2[order], y[:, order]
    rigid = np.abs(w2) <= rigid_tol * sigma
    sel = np.arange(w2.size) if include_rigid else np.flatnonzero(~rigid)
    sel = sel[:count]
    om = np.full(count, np.nan)
    shapes = np.full((nq, count), np.nan)
    rg = np.zeros(count, bool)
    om[: sel.size] = np.where(rigid[sel], 0.0, w2[sel])
    shapes[:, : sel.size] = basis @ y[:, sel]
    rg[: sel.size] = rigid[sel]
    return om, shapes, rg, int(rigid.sum()), basis.shape[1], asym


def modes_of(lin: Linearization, count: int = 6, include_rigid: bool = False, rigid_tol: float = RIGID_TOL) -> Modes:
    """Modes from a Linearization (see modes)."""
    b = lin.M.shape[0]
    out = [_instance_modes(lin.M[i], lin.K[i], lin.B[i], count, include_rigid, rigid_tol) for i in range(b)]
    om = np.array([o[0] for o in out])
    freq = np.sign(om) * np.sqrt(np.abs(om)) / (2 * np.pi)
    return Modes(frequencies=freq, omega2=om, shapes=np.array([o[1] for o in out]), rigid=np.array([o[2] for o in out]),
                 n_rigid=np.array([o[3] for o in out]), n_dof=np.array([o[4] for o in out]),
                 residual_norm=np.abs(lin.residual).max(axis=1) if lin.residual.size else np.zeros(b),
                 asymmetry=np.array([o[5] for o in out]), labels=lin.labels)


def modes(model: Model, state: State, count: int = 6, include_rigid: bool = False,
          rigid_tol: float = RIGID_TOL) -> Modes:
    """Natural frequencies [Hz] (B, count) and mode shapes of every instance's constrained system at its current
    pose (driven coordinates held; module docstring). Meant for an equilibrium (solve_static first); elsewhere it
    gives the instantaneous tangent frequencies and Modes.residual_norm says how far from equilibrium."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise InputError(f"modes: count must be an integer >= 1, got {count!r}")
    if not (0 <= rigid_tol < 1):
        raise InputError(f"modes: rigid_tol must be in [0, 1), got {rigid_tol!r}")
    return modes_of(linearize(model, state), int(count), include_rigid, rigid_tol)
