"""Stability experiment 4: condition number of the unscaled and scaled iteration matrix (formulation Sec. 4.3) against
h, the error of a float32 solve with each, and float64 Newton iteration counts."""
from __future__ import annotations

import numpy as np

from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions, assemble, dense_matrix


def iteration_matrix(model_name="RR", elements=1, h=1e-3, scaled=True, steps=3, rho_inf=0.5, device="cpu"):
    """Dense iteration matrix of the first Newton iteration after `steps` steps (scaled: D_L S_t D_R)."""
    b, _ = two_link(model=model_name, elements=elements)
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf, scaled=scaled, use_graphs=False))
    sim.initialize(state)
    for _ in range(steps):
        sim.step(state)
    sim._pre(state)
    ws = sim.ws
    assemble(model, ws, state, ws.pose, ws.tan, ws.q, ws.v, ws.vdot, ws.lam, sim.s, sim.s, sim.s * sim.beta_p,
             sim.s * sim.gamma_p, time_offset=h)
    return dense_matrix(model, ws).numpy()[0].copy()


def conditioning(model_name="RR", elements=1, steps_h=(1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6), seed=0, device="cpu"):
    """cond_2 of the unscaled and scaled matrices, and the relative error of a float32 LU solve (partial pivoting)
    of each against float64, per h."""
    import scipy.linalg as sl

    rng = np.random.default_rng(seed)
    out = []
    for h in steps_h:
        row = dict(h=h)
        for name, sc in (("unscaled", False), ("scaled", True)):
            a = iteration_matrix(model_name, elements, h, sc, device=device)
            x0 = rng.normal(size=len(a))
            rhs = a @ x0
            x64 = np.linalg.solve(a, rhs)
            x32 = sl.lu_solve(sl.lu_factor(a.astype(np.float32)), rhs.astype(np.float32)).astype(float)
            row[f"cond_{name}"] = float(np.linalg.cond(a))
            row[f"f32_err_{name}"] = float(np.abs(x32 - x64).max() / np.abs(x64).max())
        out.append(row)
    return out


def newton_counts(model_name="RR", elements=1, h=1e-4, n_steps=50, scaled=True, device="cpu"):
    b, _ = two_link(model=model_name, elements=elements)
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.5, scaled=scaled))
    sim.initialize(state)
    its = []
    for _ in range(n_steps):
        sim.step(state)
        its.append(int(state.newton_iters.numpy()[0]))
        if state.status.numpy()[0]:
            break
    return dict(status=int(state.status.numpy()[0]), mean_iters=float(np.mean(its)), lam=state.lam.numpy()[0].copy())


def slope(xs, ys):
    return float(np.polyfit(np.log10(xs), np.log10(ys), 1)[0])
