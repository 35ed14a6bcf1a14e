"""Globalised statics (formulation Sec. 14.3-14.6): the mixed (MIP) Newton with a per-instance line search on
the natural level function ||S_k^-1 r|| in the Lie-group increment H exp(alpha dx), adaptive load stepping, and
an arc-length continuation with the load factor as unknown that follows limit points. Each instance has its own
step length, load increment and arc length; an instance that fails keeps its last converged state and never
touches the others."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexwarp.kernels.codes import Status
from flexwarp.solver.static_system import StaticSystem


@dataclass
class StaticResult:
    """Outcome of solve_static(method="line_search" | "arc_length").

    Attributes:
      method: the method used.
      converged: instances that reached the target load factor, (B,) bool.
      status: Status code of each instance (kernels.codes), (B,) int.
      iterations: Newton iterations of each instance per accepted step, list of (B,) int (0 where an instance
        took no part in that step).
      load_factor: the path's load factors, (K + 1, B) (the start first; NaN once an instance has stopped).
      positions: node positions along the path [m], (K + 1, B, nn, 3) (NaN once an instance has stopped).
      q: passive joint coordinates along the path [rad or m], (K + 1, B, max(njc, 1)).
      assemblies: iteration matrices assembled for each instance, failed steps and rejected trials included, (B,).
    """

    method: str
    converged: np.ndarray
    status: np.ndarray
    iterations: list = field(default_factory=list)
    load_factor: np.ndarray = None
    positions: np.ndarray = None
    q: np.ndarray = None
    assemblies: np.ndarray = None

    @property
    def steps(self) -> np.ndarray:
        """Accepted steps of each instance, (B,)."""
        return np.sum(np.array(self.iterations) > 0, axis=0) if self.iterations else np.zeros(len(self.converged))


class _Path:
    """Records the converged points of each instance."""

    def __init__(self, system: StaticSystem, lam0: np.ndarray):
        self.system, self.lam, self.pos, self.q, self.iters = system, [], [], [], []
        self.add(np.ones(len(lam0), bool), lam0, np.zeros(len(lam0), int))

    def add(self, mask, lam, iters):
        s = self.system.state
        pos = s.pose.numpy()[:, :, :3, 3].copy()
        q = s.q.numpy().copy()
        pos[~mask], q[~mask] = np.nan, np.nan
        self.lam.append(np.where(mask, lam, np.nan))
        self.pos.append(pos)
        self.q.append(q)
        if len(self.lam) > 1:
            self.iters.append(np.where(mask, iters, 0))

    def result(self, method, converged, status) -> StaticResult:
        return StaticResult(method, converged, status, self.iters, np.array(self.lam), np.array(self.pos),
                            np.array(self.q), self.system.assemblies.copy())


def _norm(sol: np.ndarray, nq: int) -> np.ndarray:
    """max |dx| over the configuration unknowns (m, rad), inf where not finite (the convergence measure)."""
    v = np.abs(sol[:, :nq]).max(axis=1) if nq else np.zeros(len(sol))
    return np.where(np.isfinite(v), v, np.inf)


def _newton_step(sysm: StaticSystem, mask: np.ndarray, trial: bool = False):
    """Assembles at the state (or the trial point) and solves for dx into sol_bar; returns max |dx| (inf where
    singular or not finite)."""
    sysm.assemble_and_keep(mask, trial)
    singular = sysm.solve(sysm.resid, sysm.sol_bar)
    norm = _norm(sysm.sol_bar.numpy(), sysm.model.nq)
    return np.where(singular, np.inf, norm)


def newton_line_search(sysm: StaticSystem, run: np.ndarray, max_iter: int, tol: float, max_halvings: int = 10):
    """Mixed Newton at the current load factors for the instances in `run`. A step dx_k is damped, alpha halved
    from 1, until the Newton increment at the trial point H exp(alpha dx_k) (with the sectional forces
    extrapolated by alpha, 14.4) passes ||dx_(k+1)|| <= (1 - alpha/4) ||dx_k|| (14.3); an accepted trial's
    increment is the next step. Returns (converged, failed, iterations = assemblies), each (B,)."""
    b = sysm.model.batch
    conv = np.zeros(b, bool)
    iters = np.zeros(b, int)
    sysm.update_stress(run, np.zeros(b), sysm.zeros_n)
    norm0 = _newton_step(sysm, run)
    sol = sysm.sol_bar.numpy().copy()
    iters[run] += 1
    failed = run & ~np.isfinite(norm0)
    while True:
        act = run & ~conv & ~failed
        if not act.any():
            break
        sysm.sol_r.assign(sol)
        done = act & (norm0 < tol)
        sysm.apply(done, np.ones(b), sysm.sol_r)
        conv |= done
        searching = act & ~done & (iters < max_iter)
        failed |= act & ~done & ~searching
        alpha = np.ones(b)
        for _ in range(max_halvings):
            if not searching.any():
                break
            sysm.update_stress(searching, alpha, sysm.sol_r)
            sysm.make_trial(searching, alpha, sysm.sol_r)
            moved = searching & sysm.trial_contact_ok(searching)  # contact step bound (13.6)
            norm = _newton_step(sysm, moved, trial=True)
            iters[moved] += 1
            ok = moved & (norm <= (1.0 - alpha / 4.0) * norm0)
            sysm.apply(ok, alpha, sysm.sol_r)
            sol = np.where(ok[:, None], sysm.sol_bar.numpy(), sol)
            norm0 = np.where(ok, norm, norm0)
            searching &= ~ok
            alpha = np.where(searching, 0.5 * alpha, alpha)
        failed |= searching
    return conv, failed | (run & ~conv), iters


def _fail_status(failed, status):
    return np.where(failed & (status == Status.OK), int(Status.NOT_CONVERGED), status)


def solve_line_search(sysm: StaticSystem, load_steps: int, max_iter: int, tol: float, min_fraction: float = 1e-3):
    """Load stepping of newton_line_search from load factor 0 to the state's load factor (the target) in
    `load_steps` equal increments; an increment that fails is halved for that instance (down to min_fraction of
    the nominal one) and retried from its last converged state, and grows back after a success."""
    s = sysm.state
    target = s.load_factor.numpy().copy()
    b = len(target)
    nominal = target / load_steps
    lam = np.zeros(b)
    inc = nominal.copy()
    status = np.zeros(b, int)
    done = np.zeros(b, bool)
    dead = np.zeros(b, bool)
    path = _Path(sysm, lam)
    while not (done | dead).all():
        run = ~done & ~dead
        snap = sysm.snapshot()
        trial = lam + inc
        trial = np.where((trial - target) * np.sign(nominal) >= -1e-12 * np.abs(target), target, trial)
        trial = np.where(run, trial, lam)
        sysm.set_load(np.where(run, trial, np.where(done, target, lam)))
        conv, failed, iters = newton_line_search(sysm, run, max_iter, tol)
        sysm.restore(snap, failed)
        lam = np.where(conv, trial, lam)
        path.add(conv, lam, iters)
        inc = np.where(failed, 0.5 * inc, np.where(conv, np.minimum(2.0 * inc, nominal), inc))
        newly_dead = failed & ((np.abs(inc) < min_fraction * np.abs(nominal)) | (nominal == 0))
        dead |= newly_dead
        status = _fail_status(newly_dead, status)
        done |= conv & (lam == target)
    sysm.set_load(np.where(done, target, lam))
    return path.result("line_search", done, status)


def merge_results(first: StaticResult, second: StaticResult, mask: np.ndarray) -> StaticResult:
    """`first` with the instances in mask replaced by `second` (paths padded with NaN, iterations with 0)."""
    def pad(a, k, fill):
        if a.shape[0] >= k:
            return a
        return np.concatenate([a, np.full((k - a.shape[0],) + a.shape[1:], fill, dtype=a.dtype)])

    k = max(len(first.load_factor), len(second.load_factor))
    paths = {}
    for name in ("load_factor", "positions", "q"):
        a, b = pad(getattr(first, name), k, np.nan), pad(getattr(second, name), k, np.nan)
        sel = mask.reshape((1, -1) + (1,) * (a.ndim - 2))
        paths[name] = np.where(sel, b, a)
    ia = pad(np.array(first.iterations, int).reshape(-1, len(mask)), k - 1, 0)
    ib = pad(np.array(second.iterations, int).reshape(-1, len(mask)), k - 1, 0)
    iters = list(np.where(mask[None, :], ib, ia))
    method = f"{first.method}+{second.method}"
    return StaticResult(method, np.where(mask, second.converged, first.converged),
                        np.where(mask, second.status, first.status), iters, **paths,
                        assemblies=second.assemblies)
