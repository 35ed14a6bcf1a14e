"""Residual and dense matrices of instance 0 of a model at a given configuration, through flexwarp's own
kernels: the building block of the explicit integrator and the linearised-frequency check."""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.solver import Workspace, assemble, dense_matrix


class Assembled:
    """Residual and dense matrices of instance 0 of a model at (pose, q, v), through flexwarp's own kernels.
    Scales as in the kernels (kernels/__init__.py): (res_scale, k_scale, m_scale, c_scale)."""

    def __init__(self, model, state):
        self.model, self.state = model, state
        self.ws = Workspace(model)
        self.ws.active.fill_(1)
        dev = model.device
        self.pose = wp.zeros((1, model.n_node), dtype=wp.mat44d, device=dev)
        self.q = wp.zeros((1, max(model.n_jcoord, 1)), dtype=wp.float64, device=dev)
        self.v = wp.zeros((1, model.nq), dtype=wp.float64, device=dev)
        self.vdot = wp.zeros((1, model.nq), dtype=wp.float64, device=dev)
        self.lam = wp.zeros((1, max(model.nc, 1)), dtype=wp.float64, device=dev)

    def eval(self, pose, q, v, t, scales, acc_level=0, vdot=None):
        m, ws = self.model, self.ws
        self.pose.assign(pose[None])
        self.q.assign(np.atleast_1d(q)[None])
        self.v.assign(v[None])
        self.vdot.assign(np.zeros((1, m.nq)) if vdot is None else vdot[None])
        self.state.time.assign(np.array([t]))
        ws.active.fill_(1)
        assemble(m, ws, self.state, self.pose, ws.identity_tan, self.q, self.v, self.vdot, self.lam, *scales,
                 acc_level=acc_level)
        return ws.resid.numpy()[0].copy(), dense_matrix(m, ws).numpy()[0].copy()

    def accelerations(self, pose, q, v, t):
        """[[M, B^T], [B, 0]] [vdot; lam] = -[g(q, v, t); d2Phi/dt2 terms] (the initialisation system, Sec. 5.2)."""
        r, a = self.eval(pose, q, v, t, (1.0, 0.0, 1.0, 0.0), acc_level=1)
        x = np.linalg.solve(a, -r)
        return x[: self.model.nq], x[self.model.nq :]
