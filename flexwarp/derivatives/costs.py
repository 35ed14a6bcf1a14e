"""Costs of a rollout's outputs with their gradients (docs/derivatives_adjoint.md §5): J (B,) per instance and
dJ/dy (B, N, m), for adjoint.gradient."""
from __future__ import annotations

import numpy as np


class TrackingCost:
    """J = sum_n w_n |y_n - target_n|^2 over the selected output columns, plus terminal * |y_N - target_N|^2.

    target: (m,), (N, m) or (B, N, m) (over `columns`, all outputs if None); weights: scalar or (N,)."""

    def __init__(self, target, columns=None, weights=1.0, terminal=0.0):
        self.target = np.asarray(target, float)
        self.columns = None if columns is None else np.asarray(columns, int)
        self.weights = weights
        self.terminal = float(terminal)

    def __call__(self, y):
        cols = slice(None) if self.columns is None else self.columns
        b, n, _ = y.shape
        w = np.broadcast_to(np.asarray(self.weights, float), (n,)).copy()
        w[-1] += self.terminal
        d = y[:, :, cols] - self.target
        j = np.einsum("n,bnm->b", w, d * d)
        gy = np.zeros_like(y)
        gy[:, :, cols] = 2.0 * w[None, :, None] * d
        return j, gy


def point_distance_cost(target_point, first_column=0, weights=1.0, terminal=0.0):
    """Squared distance of a NodePoint output (3 columns from first_column) to a target point, summed over steps."""
    return TrackingCost(np.asarray(target_point, float), columns=range(first_column, first_column + 3),
                        weights=weights, terminal=terminal)
