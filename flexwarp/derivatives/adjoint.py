"""Discrete adjoint of a rollout: the vector-Jacobian product of the outputs with respect to every step's inputs and
the parameters, one transposed solve per step, backward (docs/derivatives_adjoint.md §4; Sonneville & Bruls
2014, the adjoint method on the Lie group).

With mu_{n+1} = dJ/dx_{n+1} (B, nx) in the state tangent (outputs' contributions added at each step):
  J_w^T nu = [Q^T mu_{n+1}; 0],   dJ/du_n = -G_u^T nu,   dJ/dtheta += -G_theta^T nu,
  mu_n = C_y(x_n)^T gy_n + P^T (mu_{n+1} - E^T nu),
and, with initialize=True, dJ/dtheta += -(dR0/dtheta)^T A0^{-T} [mu_vdot + mu_a; 0] (consistent initialisation).
States come from the tape: stored, or recomputed one checkpoint segment at a time.
"""
from __future__ import annotations

import numpy as np

from flexwarp.derivatives.blas import single_thread_blas
from flexwarp.derivatives.outputs import output_jacobian, state_size
from flexwarp.derivatives.rollout import Rollout, Tape, identity_where
from flexwarp.errors import InputError


def _initial_vjp(rollout: Rollout, init_rec, mu, failed) -> np.ndarray:
    m = rollout.model
    xp = rollout.jac.xp
    a0, r0 = rollout.jac.initial(init_rec)
    a0 = identity_where(xp, a0, failed)
    nq = m.nq
    rhs = np.zeros((m.batch, m.n, 1))
    rhs[:, :nq, 0] = mu[:, 2 * nq : 3 * nq] + mu[:, 3 * nq :]
    lam = xp.solve(xp.mt(a0), xp.asarray(rhs))
    return -xp.to_numpy(xp.matmul(xp.mt(r0), lam))[:, :, 0]


@single_thread_blas()
def vjp(rollout: Rollout, tape: Tape, gy, mu_final=None, s0=None):
    """Backward pass: gy = dJ/dy (B, N, m) of a scalar J -> (dJ/du (B, N, nu), dJ/dtheta (B, P), dJ/dx_0 (B, nx)).
    mu_final (B, nx) adds a terminal cost's gradient in the state tangent of x_N; s0 = dx_0/dtheta (B, nx, P) of
    the initial state (static_sensitivity) adds s0^T dJ/dx_0."""
    m = rollout.model
    gy = np.asarray(gy, float)
    n_steps = tape.inputs.shape[1]
    if gy.shape != (m.batch, n_steps, rollout.n_outputs):
        raise InputError(f"gy must have shape {(m.batch, n_steps, rollout.n_outputs)}, got {gy.shape}")
    nq, xp = m.nq, rollout.jac.xp
    rollout.jac.invalidate()
    failed = tape.failed if tape.failed is not None else np.zeros(m.batch, bool)
    gy = np.where(failed[:, None, None], 0.0, gy)  # a failed instance's NaN outputs stay out of every product
    mu = np.zeros((m.batch, state_size(m), 1)) if mu_final is None else np.asarray(mu_final, float)[:, :, None]
    mu = np.where(failed[:, None, None], 0.0, mu)
    mu = xp.asarray(mu)
    gu = np.zeros_like(tape.inputs)
    gth = np.zeros((m.batch, rollout.n_params))
    for start in sorted(range(0, n_steps, tape.every), reverse=True):
        recs = rollout.segment(tape, start)
        for k in range(len(recs) - 1, -1, -1):
            n, rec = start + k, recs[k]
            cy = output_jacobian(m, rollout.outputs, rec)
            mu = mu + xp.asarray(np.einsum("bmx,bm->bx", cy, gy[:, n])[:, :, None])
            lin = rollout.jac.at(rec)
            rhs = xp.zeros((m.batch, m.n, 1))
            rhs[:, :nq] = lin.apply_q_t(mu)
            nu = lin.solve_t(rhs)
            gu[:, n] = -xp.to_numpy(xp.matmul(xp.mt(lin.g_u), nu))[:, :, 0]
            gth -= xp.to_numpy(xp.matmul(xp.mt(lin.g_theta), nu))[:, :, 0]
            mu = lin.apply_p_t(mu - lin.apply_e_t(nu))
    mu = xp.to_numpy(mu)[:, :, 0]
    if tape.init_record is not None and rollout.n_params:
        gth += _initial_vjp(rollout, tape.init_record, mu, failed)
    if s0 is not None:
        gth += np.einsum("bxp,bx->bp", np.where(failed[:, None, None], 0.0, np.asarray(s0, float)), mu)
    gu[failed], gth[failed], mu[failed] = np.nan, np.nan, np.nan
    return gu, gth, mu


def gradient(rollout: Rollout, state, cost, u=None, theta=None, steps: int | None = None, s0=None):
    """J and its gradients for a cost of the outputs: cost(y) -> (J (B,), dJ/dy (B, N, m)) (costs.py); s0 as in
    vjp. Returns (J (B,), dJ/du (B, N, nu), dJ/dtheta (B, P), y); with on_failure="nan" the failed instances'
    rows are NaN and rollout.failed flags them."""
    y, tape = rollout.run(state, u, theta, steps)
    j, gy = cost(y)
    gu, gth, _ = vjp(rollout, tape, gy, s0=s0)
    return j, gu, gth, y
