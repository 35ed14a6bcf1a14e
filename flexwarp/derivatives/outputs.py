"""Outputs of a differentiated rollout: functions y(x) of the state after each step with their derivative in the
tangent space of the state (docs/derivatives_adjoint.md §1, §4).

The state tangent delta x = (d_H (6 nn, right-trivialised: H exp(d_H)), dq (njc), dv (nq), dvdot (nq), da (nq)),
size nx = 4 nq. An output spec gives its values (B, m) and its Jacobian dy/dx (B, m, nx) from the state arrays.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexwarp.se3np import skew


def state_size(model) -> int:
    """nx = 4 nq: pose/coordinate tangent, v, vdot, a."""
    return 4 * model.nq


@dataclass
class NodePoint:
    """Inertial position of a point at `offset` [m] in the frame of `node` (a tip: node + offset), 3 values.
    d p = R d_u - R [offset]x d_w for H -> H exp((d_u, d_w))."""

    node: int
    offset: tuple = (0.0, 0.0, 0.0)

    def size(self, model) -> int:
        return 3

    def value(self, model, st) -> np.ndarray:
        h = st["pose"][:, self.node]
        return h[:, :3, 3] + h[:, :3, :3] @ np.asarray(self.offset, float)

    def jacobian(self, model, st) -> np.ndarray:
        r = st["pose"][:, self.node, :3, :3]
        jac = np.zeros((r.shape[0], 3, state_size(model)))
        c = 6 * self.node
        jac[:, :, c : c + 3] = r
        jac[:, :, c + 3 : c + 6] = -r @ skew(np.asarray(self.offset, float))
        return jac


@dataclass
class JointCoord:
    """Passive joint coordinates q[index] [rad or m] (index into State.q; model.joint_coord_adr gives a joint's
    first one)."""

    index: tuple

    def size(self, model) -> int:
        return len(np.atleast_1d(self.index))

    def value(self, model, st) -> np.ndarray:
        return st["q"][:, np.atleast_1d(self.index)]

    def jacobian(self, model, st) -> np.ndarray:
        idx = np.atleast_1d(self.index)
        jac = np.zeros((st["q"].shape[0], len(idx), state_size(model)))
        for r, i in enumerate(idx):
            jac[:, r, 6 * model.n_node + i] = 1.0
        return jac


@dataclass
class Velocity:
    """Entries of the velocity vector v[index] (body-frame node twists, then joint rates)."""

    index: tuple

    def size(self, model) -> int:
        return len(np.atleast_1d(self.index))

    def value(self, model, st) -> np.ndarray:
        return st["v"][:, np.atleast_1d(self.index)]

    def jacobian(self, model, st) -> np.ndarray:
        idx = np.atleast_1d(self.index)
        jac = np.zeros((st["v"].shape[0], len(idx), state_size(model)))
        for r, i in enumerate(idx):
            jac[:, r, model.nq + i] = 1.0
        return jac


def output_values(model, outputs, st) -> np.ndarray:
    """Concatenated outputs (B, m)."""
    if not outputs:
        return np.zeros((st["pose"].shape[0], 0))
    return np.concatenate([o.value(model, st) for o in outputs], axis=1)


def output_jacobian(model, outputs, st) -> np.ndarray:
    """Concatenated output Jacobians (B, m, nx)."""
    if not outputs:
        return np.zeros((st["pose"].shape[0], 0, state_size(model)))
    return np.concatenate([o.jacobian(model, st) for o in outputs], axis=1)


def output_size(model, outputs) -> int:
    return sum(o.size(model) for o in outputs)
