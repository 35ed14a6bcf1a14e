"""Forward (direct) sensitivities of a rollout's outputs to parameters (docs/derivatives_adjoint.md §3;
Sonneville & Bruls 2014, the direct method on the Lie group).

Per step, with the step's Jacobians (step_jacobians.py) and S_n = dx_n/dtheta (B, nx, P) in the state tangent:
  dw = -J_w^{-1} (E P S_n + G_theta),   S_{n+1} = P S_n + Q dw[:nq],   dy_{n+1}/dtheta = C_y(x_{n+1}) S_{n+1},
one dense solve with P right-hand sides per step (one factorisation of J_w shared by the P columns).
"""
from __future__ import annotations

import numpy as np

from flexwarp.derivatives.blas import single_thread_blas
from flexwarp.derivatives.outputs import output_jacobian, output_values, state_size
from flexwarp.derivatives.rollout import Rollout, identity_where
from flexwarp.errors import InputError


def initial_sensitivity(rollout: Rollout, init_rec) -> np.ndarray:
    """dx_0/dtheta (B, nx, P): zero, or through the consistent initial accelerations when initialize=True."""
    m = rollout.model
    s0 = np.zeros((m.batch, state_size(m), rollout.n_params))
    if init_rec is None or not rollout.n_params:
        return s0
    xp = rollout.jac.xp
    a0, r0 = rollout.jac.initial(init_rec)
    a0 = identity_where(xp, a0, rollout.failed)
    dz = xp.to_numpy(-xp.solve(a0, r0))
    nq = m.nq
    s0[:, 2 * nq : 3 * nq] = dz[:, :nq]
    s0[:, 3 * nq :] = dz[:, :nq]
    return s0


@single_thread_blas()
def sensitivities(rollout: Rollout, state, u=None, theta=None, steps: int | None = None, s0=None):
    """Outputs y (B, N, m) and their derivatives dy/dtheta (B, N, m, P) by the direct method, in one forward run.

    s0: dx_0/dtheta (B, nx, P) of the initial state, e.g. static_sensitivity() of a static start (added to the
    consistent initialisation's part). Also returns dx_N/dtheta (B, nx, P), the final state's tangent sensitivity."""
    if not rollout.n_params:
        raise InputError("sensitivities need at least one parameter (Rollout(..., params=[...]))")
    if u is None:
        if steps is None:
            raise InputError("sensitivities need inputs u (B, N, nu) or a number of steps")
        u = rollout.default_inputs(state, steps)
    u = np.asarray(u, float)
    m = rollout.model
    theta, base, init_rec = rollout._start(state, theta)
    sx = initial_sensitivity(rollout, init_rec)
    if s0 is not None:
        sx = sx + np.asarray(s0, float)
    xp = rollout.jac.xp
    sx = xp.asarray(np.where(rollout.failed[:, None, None], 0.0, sx))
    nq, n_steps = m.nq, u.shape[1]
    y = np.zeros((m.batch, n_steps, rollout.n_outputs))
    dy = np.zeros((m.batch, n_steps, rollout.n_outputs, rollout.n_params))
    for n in range(n_steps):
        rec = rollout.step(n, u[:, n], base)
        lin = rollout.jac.at(rec)
        px = lin.apply_p(sx)
        dw = -lin.solve(lin.apply_e(px) + lin.g_theta)
        sx = px + lin.apply_q(dw[:, :nq])
        y[:, n] = output_values(m, rollout.outputs, rec)
        dy[:, n] = xp.to_numpy(xp.matmul(xp.asarray(output_jacobian(m, rollout.outputs, rec)), sx))
        y[rollout.failed, n] = np.nan
    sx = xp.to_numpy(sx).copy()
    dy[rollout.failed], sx[rollout.failed] = np.nan, np.nan  # on_failure="nan": flagged in rollout.failed
    return y, dy, sx
