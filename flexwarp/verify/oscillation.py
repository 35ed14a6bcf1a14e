"""Stability experiment 5: rho_inf = 1 with constraints keeps a period-2h oscillation of accelerations and
multipliers (formulation Sec. 5.3); rho_inf < 1 damps it."""
from __future__ import annotations

import numpy as np

from flexwarp.solver import GeneralizedAlpha, SolverOptions


def oscillation_run(builder, h=1e-2, t_end=20.0, rho_inf=1.0, device="cpu"):
    """Runs and measures the period-2h content of accelerations and multipliers: the second difference
    |x_{n+1} - 2 x_n + x_{n-1}| relative to max |x|, in the first and the last quarter of the run."""
    model, state = builder.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    lam, acc = [], []
    n = int(round(t_end / h))
    for _ in range(n):
        sim.step(state)
        if state.status.numpy()[0]:
            break
        lam.append(state.lam.numpy()[0].copy())
        acc.append(state.vdot.numpy()[0].copy())
    st = int(state.status.numpy()[0])
    lam, acc = np.array(lam), np.array(acc)
    out = dict(status=st, steps=len(lam), t_fail=float(state.fail_time.numpy()[0]) if st else None, lam=lam, acc=acc,
               t=np.arange(1, len(lam) + 1) * h)
    if len(lam) >= 8:
        q = len(lam) // 4
        for name, x in (("lam", lam), ("acc", acc)):
            d2 = np.abs(x[2:] - 2 * x[1:-1] + x[:-2]).max(axis=1) / max(np.abs(x).max(), 1e-300)
            out[f"{name}_osc_first"] = float(d2[:q].max())
            out[f"{name}_osc_last"] = float(d2[-q:].max())
    return out
