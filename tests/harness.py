"""Helpers that evaluate the assembled residual and iteration matrix of a scene at chosen states."""
import numpy as np
import warp as wp

from flexwarp import se3np
from flexwarp.kernels.lie import mat66d
from flexwarp.solver import Workspace, assemble, dense_matrix


class Evaluator:
    def __init__(self, model, state):
        self.model, self.state = model, state
        self.ws = Workspace(model)

    def eval(self, pose, q, v, vdot, lam, scales, time_offset=0.0):
        """Returns (residual (n,), matrix (n, n)) of instance 0. scales = (res, k, m, c)."""
        m, ws, dev = self.model, self.ws, self.model.device
        ws.active.fill_(1)
        p = wp.array(pose[None], dtype=wp.mat44d, device=dev)
        tan = wp.array(np.tile(np.eye(6), (1, m.n_node, 1, 1)), dtype=mat66d, device=dev)
        qa = wp.array(np.atleast_1d(q)[None] if m.n_jcoord else np.zeros((1, 1)), dtype=wp.float64, device=dev)
        va = wp.array(v[None], dtype=wp.float64, device=dev)
        aa = wp.array(vdot[None], dtype=wp.float64, device=dev)
        la = wp.array(np.atleast_1d(lam)[None], dtype=wp.float64, device=dev)
        assemble(m, ws, self.state, p, tan, qa, va, aa, la, *scales, time_offset=time_offset)
        return ws.resid.numpy()[0].copy(), dense_matrix(m, ws).numpy()[0].copy()


def perturb(pose, q, node_or_coord, k, eps, n_node):
    pose = pose.copy()
    q = np.array(q, dtype=float).copy()
    if node_or_coord < n_node:
        dx = np.zeros(6)
        dx[k] = eps
        pose[node_or_coord] = pose[node_or_coord] @ se3np.exp(dx)
    else:
        q[node_or_coord - n_node] += eps
    return pose, q


def config_jacobian_fd(ev: Evaluator, pose, q, v, vdot, lam, eps=1e-6):
    """Central differences of [r; Phi] w.r.t. right perturbations of every node and passive coordinate."""
    m = ev.model
    cols = []
    for i in range(m.n_node):
        for k in range(6):
            rp, _ = ev.eval(*perturb(pose, q, i, k, eps, m.n_node), v, vdot, lam, (1.0, 1.0, 0.0, 0.0))
            rm, _ = ev.eval(*perturb(pose, q, i, k, -eps, m.n_node), v, vdot, lam, (1.0, 1.0, 0.0, 0.0))
            cols.append((rp - rm) / (2 * eps))
    for c in range(m.n_jcoord):
        rp, _ = ev.eval(*perturb(pose, q, m.n_node + c, 0, eps, m.n_node), v, vdot, lam, (1.0, 1.0, 0.0, 0.0))
        rm, _ = ev.eval(*perturb(pose, q, m.n_node + c, 0, -eps, m.n_node), v, vdot, lam, (1.0, 1.0, 0.0, 0.0))
        cols.append((rp - rm) / (2 * eps))
    return np.array(cols).T


def vector_jacobian_fd(ev: Evaluator, pose, q, v, vdot, lam, which, eps=1e-3):
    """Residuals are at most quadratic in v and linear in vdot, lambda: central differences are exact up to
    round-off, so a large step is used."""
    m = ev.model
    cols = []
    n = m.nq if which in ("v", "vdot") else m.nc
    for j in range(n):
        args = {"v": v.copy(), "vdot": vdot.copy(), "lam": np.array(lam, dtype=float).copy()}
        ap = {k: x.copy() for k, x in args.items()}
        am = {k: x.copy() for k, x in args.items()}
        ap[which][j] += eps
        am[which][j] -= eps
        rp, _ = ev.eval(pose, q, ap["v"], ap["vdot"], ap["lam"], (1.0, 1.0, 0.0, 0.0))
        rm, _ = ev.eval(pose, q, am["v"], am["vdot"], am["lam"], (1.0, 1.0, 0.0, 0.0))
        cols.append((rp - rm) / (2 * eps))
    return np.array(cols).T


def random_rotation(rng, scale=1.0):
    return se3np.so3_exp(rng.normal(size=3) * scale)
