"""Sensitivity of a static equilibrium (solver.solve_static) to the parameters (docs/derivatives_adjoint.md §3):
the starting state of a rollout that begins at rest under gravity depends on theta too.

At R(x; theta) = 0 (v = vdot = 0, unscaled rows, tangent = identity):
  [K + K_g, B^T; B, 0] [d_x; d_lambda] = -dR/dtheta,
with K, B from the assembly (res = k = 1, m = c = 0), K_g the joints' geometric stiffness (step_jacobians.py) and
dR/dtheta by residual differences (parameters.py). Held coordinates (solve_static's `hold`) keep d_q = 0.
Pass the result as `s0` to sensitivities(), and add `einsum(dx0, dJ/dx_0)` (vjp's third result) to an adjoint
gradient.
"""
from __future__ import annotations

import numpy as np

from flexwarp.derivatives.blas import single_thread_blas
from flexwarp.derivatives.joint_stiffness import add_joint_stiffness, launch_joint_stiffness
from flexwarp.derivatives.outputs import output_jacobian, output_values, state_size
from flexwarp.derivatives.rollout import STATE_KEYS, Rollout
from flexwarp.kernels.codes import Status, status_text
from flexwarp.solver.static import held_coordinates


def _static_system(rollout: Rollout, state):
    """The static tangent (B, n, n) with K_g and dR/dtheta (B, n, P) at `state` (in the rollout's model)."""
    jac, m = rollout.jac, rollout.model
    rec = {k: getattr(state, k).numpy() for k in STATE_KEYS + ("time", "joint_force", "drive_target", "load_factor",
                                                   "tendon_tension", "strain_input")}
    rec["v"] = np.zeros_like(rec["v"])
    rec["vdot"] = np.zeros_like(rec["vdot"])
    jac._load(rec)
    jac._assemble(m, 1.0, 1.0, 0.0, 0.0, 0.0, jac.mats[0], jac.res[0])
    for k, mk in enumerate(rollout.pset.shifted_models()):
        jac._assemble(mk, 1.0, 1.0, 0.0, 0.0, 0.0, res_out=jac.res[k + 1])
    mat = jac.mats[0].numpy().copy()
    if m.n_joint:
        ws, st = jac.ws, jac.st
        launch_joint_stiffness(m, ws.pose, ws.q, ws.lam, st.time, 0.0, st.drive_target, jac.gk, jac.bq)
        add_joint_stiffness(mat, jac.gk.numpy(), jac._gk_maps)
    res = [r.numpy() for r in jac.res]
    g = np.stack([r - res[0] for r in res[1:]], axis=2) if len(res) > 1 else np.zeros((m.batch, m.n, 0))
    return mat, g


@single_thread_blas()
def static_sensitivity(rollout: Rollout, state, hold=None):
    """dx/dtheta (B, nx, P) of the static equilibrium `state` (solved with solve_static on rollout.model at the
    rollout's theta, same `hold`): configuration part only (v, vdot, a stay zero), and dy/dtheta (B, m, P) of the
    rollout's outputs there."""
    m = rollout.model
    bad = np.nonzero((state.status.numpy() != Status.OK) | (state.frozen.numpy() != 0))[0]
    if bad.size:  # a failed static solve leaves a state off equilibrium: its sensitivity would be silently wrong
        raise RuntimeError(f"static_sensitivity: instance(s) {bad.tolist()} failed "
                           f"({status_text(state.status.numpy()[bad[0]])}); it needs a converged equilibrium")
    mat, g = _static_system(rollout, state)
    for z in held_coordinates(m, hold):
        row = 6 * m.n_node + z
        mat[:, row, :] = 0.0
        mat[:, row, row] = 1.0
        g[:, row, :] = 0.0
    dz = -np.linalg.solve(mat, g)
    dx = np.zeros((m.batch, state_size(m), rollout.n_params))
    dx[:, : m.nq] = dz[:, : m.nq]
    st = {k: getattr(state, k).numpy() for k in STATE_KEYS}
    return dx, np.einsum("bmx,bxp->bmp", output_jacobian(m, rollout.outputs, st), dx), \
        output_values(m, rollout.outputs, st)
