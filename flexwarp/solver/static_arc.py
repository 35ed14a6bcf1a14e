"""Arc-length continuation of static equilibria with the load factor as unknown (formulation Sec. 14.5-14.6):
a tangent predictor of arc length ds whose direction follows the previous step (so the path turns at limit
points), Riks corrector iterations on the plane normal to the predictor, each a bordered solve of the mixed
Newton matrix for two right-hand sides (S dx_r = -r, S dx_f = -dr/dlambda), and per-instance adaptive ds."""
from __future__ import annotations

import numpy as np

from flexwarp.solver.static_paths import _fail_status, _norm, _Path, newton_line_search
from flexwarp.solver.static_system import StaticSystem


def _load_tangent(sysm: StaticSystem, mask: np.ndarray):
    """Assembles at the state and solves S dx_r = -r and S dx_f = -dr/dlambda; returns (dx_r, dx_f, singular)."""
    sysm.assemble_and_keep(mask)
    sing = sysm.solve(sysm.resid, sysm.sol_r)
    sysm.load_column(mask)
    sing |= sysm.solve(sysm.rows, sysm.sol_f)
    return sysm.sol_r.numpy(), sysm.sol_f.numpy(), sing & mask


def _predict(sysm, run, lam, ds, prev, psi, sign0):
    """Tangent predictor (14.5): dlambda_p = +-ds / sqrt(|dx_f|^2 + psi^2), the sign that of the previous step's
    direction (dx_f . Dx_prev + psi^2 Dlambda_prev), sign0 before any. Moves the state; returns (x_p, dlambda_p,
    singular)."""
    nq, b = sysm.model.nq, sysm.model.batch
    sysm.set_load(lam)
    sysm.update_stress(run, np.zeros(b), sysm.zeros_n)
    _, dxf, sing = _load_tangent(sysm, run)
    nf = np.sqrt(np.sum(dxf[:, :nq] ** 2, axis=1) + psi**2)
    if prev is None:
        sign = sign0
    else:
        dot = np.sum(dxf[:, :nq] * prev[0], axis=1) + psi**2 * prev[1]
        sign = np.where(prev[2], np.sign(dot), sign0)
    dl_p = np.where(run & ~sing & (nf > 0), sign * ds / np.where(nf > 0, nf, 1.0), 0.0)
    sysm.update_stress(run, dl_p, sysm.sol_f)
    sysm.apply(run, dl_p, sysm.sol_f)
    return dl_p[:, None] * dxf[:, :nq], dl_p, sing


def _correct(sysm, run, lam, xp, dl_p, psi, max_iter, tol):
    """Riks corrector (14.6): dx = dx_r + dlambda dx_f with x_p . dx + psi^2 dlambda_p dlambda = 0. Returns
    (converged, failed, lam, accumulated Dx, Dlambda, iterations)."""
    nq, b = sysm.model.nq, sysm.model.batch
    conv = np.zeros(b, bool)
    failed = np.zeros(b, bool)
    iters = np.ones(b, int) * run
    acc, acc_l = xp.copy(), dl_p.copy()
    for _ in range(max_iter):
        act = run & ~conv & ~failed
        if not act.any():
            break
        sysm.set_load(lam)
        dxr, dxf, sing = _load_tangent(sysm, act)
        den = np.sum(xp * dxf[:, :nq], axis=1) + psi**2 * dl_p
        dlam = np.where(act & (den != 0), -np.sum(xp * dxr[:, :nq], axis=1) / np.where(den != 0, den, 1.0), 0.0)
        sysm.combine(act, dlam, sysm.sol_bar)
        sol = sysm.sol_bar.numpy()
        norm = np.where(sing | ~np.isfinite(dlam), np.inf, _norm(sol, nq))
        iters[act] += 1
        failed |= act & ~np.isfinite(norm)
        ok = act & np.isfinite(norm)
        sysm.update_stress(ok, np.ones(b), sysm.sol_bar)
        sysm.apply(ok, np.ones(b), sysm.sol_bar)
        lam = np.where(ok, lam + dlam, lam)
        acc = np.where(ok[:, None], acc + sol[:, :nq], acc)
        acc_l = np.where(ok, acc_l + dlam, acc_l)
        conv |= ok & (norm < tol) & (np.abs(dlam) <= tol * np.maximum(1.0, np.abs(lam)))
    return conv, failed | (run & ~conv), lam, acc, acc_l, iters


def solve_arc_length(sysm: StaticSystem, load_steps: int, max_iter: int, tol: float, max_steps: int | None = None,
                     psi: float = 0.0, target_iterations: int = 5, part: np.ndarray | None = None):
    """Follows the equilibrium path from load factor 0 to the state's load factor (the target), through limit
    points, by arc length: the first ds is that of the load increment target/load_steps along the initial
    tangent, and the largest (the path's resolution); after each step ds *= clip(sqrt(target_iterations /
    iterations), 0.5, 2), a failed step is retried
    from the last converged point with ds/2 (down to 1e-4 of the first). The first point past the target is
    brought back to it by the line-search Newton at fixed load. At most max_steps (default 50 load_steps) steps.
    part: the instances to solve (default all); the others are left untouched (converged False in the result)."""
    s = sysm.state
    target = s.load_factor.numpy().copy()
    b = len(target)
    part = np.ones(b, bool) if part is None else np.asarray(part, bool)
    max_steps = 50 * load_steps if max_steps is None else int(max_steps)
    lam = np.where(part, 0.0, target)
    sysm.set_load(lam)
    conv0, dead, _ = newton_line_search(sysm, part, max_iter, tol)
    status = _fail_status(dead, np.zeros(b, int))
    dead |= ~part
    path = _Path(sysm, lam)
    done = (target == 0) & ~dead
    sign0 = np.sign(target)
    ds, ds_min, ds_max, prev = None, None, None, None
    for _ in range(max_steps):
        run = ~done & ~dead
        if not run.any():
            break
        snap, lam_n = sysm.snapshot(), lam.copy()
        if ds is None:
            sysm.set_load(lam)
            _, dxf, _ = _load_tangent(sysm, run)
            ds = np.sqrt(np.sum(dxf[:, : sysm.model.nq] ** 2, axis=1)) * np.abs(target) / load_steps
            ds_min, ds_max = 1e-4 * ds, ds.copy()
            unloaded = run & (ds == 0)  # no node loads: the equilibrium at 0 holds at every load factor
            if unloaded.any():
                lam = np.where(unloaded, target, lam)
                path.add(unloaded, lam, np.zeros(b, int))
                done |= unloaded
                run &= ~unloaded
                if not run.any():
                    break
        xp, dl_p, sing = _predict(sysm, run, lam, ds, prev, psi, sign0)
        lam = np.where(run, lam + dl_p, lam)
        conv, failed, lam, acc, acc_l, iters = _correct(sysm, run & ~sing, lam, xp, dl_p, psi, max_iter, tol)
        failed |= run & sing
        sysm.restore(snap, failed)
        lam = np.where(failed, lam_n, lam)
        path.add(conv, lam, iters)
        grow = np.clip(np.sqrt(target_iterations / np.maximum(iters, 1)), 0.5, 2.0)
        ds = np.where(failed, 0.5 * ds, np.where(conv, np.minimum(ds * grow, ds_max), ds))
        if prev is None:
            prev = [np.zeros_like(acc), np.zeros(b), np.zeros(b, bool)]
        prev = [np.where(conv[:, None], acc, prev[0]), np.where(conv, acc_l, prev[1]), prev[2] | conv]
        newly_dead = failed & (ds < ds_min)
        dead |= newly_dead
        status = _fail_status(newly_dead, status)
        crossed = conv & ((lam - target) * sign0 >= 0)
        if crossed.any():
            sysm.set_load(np.where(crossed, target, lam))
            snap = sysm.snapshot()
            c2, f2, it2 = newton_line_search(sysm, crossed, max_iter, tol)
            sysm.restore(snap, f2)
            lam = np.where(c2, target, lam)
            path.add(c2, lam, it2)
            done |= c2
            dead |= f2
            status = _fail_status(f2, status)
    status = _fail_status(~done & ~dead, status)
    sysm.set_load(lam)
    return path.result("arc_length", done & part, status)
