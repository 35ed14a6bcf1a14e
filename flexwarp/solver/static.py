"""Static equilibrium by Newton with load stepping and an increment limiter (formulation Sec. 2.3 caveat),
optionally with passive joint coordinates held at their current values; or by the globalised mixed Newton with a
line search, or by arc length (Sec. 14.3-14.6, flexwarp.solver.static_paths)."""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.kernels import statics
from flexwarp.kernels.codes import DriveKind
from flexwarp.model import Model, State
from flexwarp.solver.newton_system import assemble, linear_solve
from flexwarp.solver.workspace import Workspace


def held_coordinates(model: Model, hold) -> np.ndarray:
    """Border indices z (= passive-coordinate indices) of the coordinates `hold` names: None (none), "passive"
    (every passive joint coordinate) or a sequence of joint indices, each of a passive joint with coordinates."""
    if hold is None:
        return np.zeros(0, np.int32)
    if isinstance(hold, str):
        if hold != "passive":
            raise InputError(f"hold must be None, 'passive' or a sequence of joint indices, got {hold!r}")
        return np.arange(model.n_jcoord, dtype=np.int32)
    try:
        joints = list(hold)
    except TypeError:
        raise InputError(f"hold must be None, 'passive' or a sequence of joint indices, got {hold!r}") from None
    adr = model.joint_coord_adr.numpy()[: model.n_joint]
    ncoord = model.joint_ncoord.numpy()[: model.n_joint]
    drive = model.joint_drive.numpy()[: model.n_joint]
    names = model.names.get("joints", [])
    held = []
    for j in joints:
        if isinstance(j, (bool, np.bool_)) or not isinstance(j, (int, np.integer)) or not 0 <= j < model.n_joint:
            raise InputError(f"hold: joint index must be an integer in 0..{model.n_joint - 1}, got {j!r}")
        name = f"joint {int(j)}" + (f" ({names[j]!r})" if j < len(names) else "")
        if adr[j] < 0:
            what = "has no coordinate" if ncoord[j] == 0 else f"is driven ({DriveKind(int(drive[j])).label})"
            raise InputError(f"hold: {name} {what}; only passive joint coordinates can be held")
        held.extend(range(adr[j], adr[j] + ncoord[j]))
    return np.array(sorted(set(held)), np.int32)


def _load_step(model: Model, ws: Workspace, state: State, held: wp.array, n_held: int, max_iter: int, tol: float,
               max_rotation: float):
    """Newton iterations at the current load factor; returns the iterations used, or None if not converged."""
    dev = model.device
    ws.active.fill_(1)
    for it in range(1, max_iter + 1):
        assemble(model, ws, state, state.pose, ws.identity_tan, state.q, ws.zeros_nq, ws.zeros_nq, state.lam,
                 1.0, 1.0, 0.0, 0.0)
        if n_held:
            wp.launch(statics.hold_coordinates, dim=model.batch, inputs=[held, n_held, model.n_node, ws.nz, ws.active],
                      outputs=[ws.resid, ws.cpl_col, ws.cpl_row, ws.border], device=dev)
        linear_solve(model, ws, "dense")
        sol = ws.sol.numpy()
        done = np.max(np.abs(sol[:, : model.nq]), axis=1) < tol
        wp.launch(statics.static_update, dim=model.batch,
                  inputs=[ws.active, ws.sol, model.n_node, model.nq, wp.float64(max_rotation)],
                  outputs=[state.pose, state.q, state.lam], device=dev)
        if ws.status.numpy().any():
            raise RuntimeError("static solve: singular iteration matrix")
        ws.active.assign(wp.array((~done).astype(np.int32), dtype=int, device=dev))
        if done.all():
            return it
    return None


def solve_static(model: Model, state: State, load_steps: int = 1, max_iter: int = 50, tol: float = 1e-10,
                 max_rotation: float = 0.3, hold=None, method: str = "newton", **options):
    """Static equilibrium under gravity and node loads by Newton with load stepping (load_factor k/N) and an
    increment limiter (Sec. 2.3 caveat). hold: None, "passive" or a sequence of joint indices; the passive
    coordinates of those joints keep their current values (their Newton increments are zero), as if they were
    driven there. Returns the iterations used per load step; raises if not converged.

    method: "newton" (the above), "line_search" or "arc_length" (Sec. 14; flexwarp.solver.static_paths): the
    mixed Newton with a per-instance line search and adaptive load steps, or the arc-length path from load
    factor 0 to the state's load factor through limit points. These return a StaticResult (converged, status,
    the load-deflection path) and do not raise: an instance that fails keeps its last converged state and gets a
    Status code in state.status. max_rotation applies to "newton" only. options: mixed (True); for
    "line_search" continuation (True: instances whose load steps fail, as past a limit point, are solved again
    from their initial state by arc length); for "arc_length" max_steps, psi, target_iterations
    (flexwarp.solver.static_arc.solve_arc_length)."""
    if method != "newton":
        return _solve_globalised(model, state, load_steps, max_iter, tol, hold, method, options)
    if options:
        raise InputError(f"solve_static: options {sorted(options)} need method 'line_search' or 'arc_length'")
    held = held_coordinates(model, hold)
    ws = Workspace(model)
    dev = model.device
    held_arr = wp.array(held if held.size else np.zeros(1, np.int32), dtype=int, device=dev)
    base = state.load_factor.numpy().copy()
    iters = []
    for k in range(1, load_steps + 1):
        state.load_factor.assign(wp.array(base * k / load_steps, dtype=wp.float64, device=dev))
        used = _load_step(model, ws, state, held_arr, int(held.size), max_iter, tol, max_rotation)
        if used is None:
            raise RuntimeError(f"static solve did not converge at load step {k}/{load_steps} (method='line_search' "
                               "globalises Newton, method='arc_length' follows limit points)")
        iters.append(used)
    return iters


# ---- globalised statics (issue 17; formulation Sec. 14) ----
METHODS = ("newton", "line_search", "arc_length")


def _solve_globalised(model, state, load_steps, max_iter, tol, hold, method, options):
    from flexwarp.solver.static_arc import solve_arc_length
    from flexwarp.solver.static_paths import merge_results, solve_line_search
    from flexwarp.solver.static_system import StaticSystem

    if method not in METHODS:
        raise InputError(f"solve_static: method must be one of {list(METHODS)}, got {method!r}")
    if not (isinstance(load_steps, (int, np.integer)) and load_steps >= 1):
        raise InputError(f"solve_static: load_steps must be an integer >= 1, got {load_steps!r}")
    _check_numbers(load_steps=load_steps, max_iter=max_iter, tol=tol, **options)
    mixed = options.pop("mixed", True)
    continuation = options.pop("continuation", True) if method == "line_search" else False
    allowed = {"line_search": set(), "arc_length": {"max_steps", "psi", "target_iterations"}}[method]
    if set(options) - allowed:
        raise InputError(f"solve_static: unknown options {sorted(set(options) - allowed)} for method {method!r}")
    system = StaticSystem(model, state, held_coordinates(model, hold), mixed=mixed)
    if method == "line_search":
        start, target = system.snapshot(), state.load_factor.numpy().copy()
        result = solve_line_search(system, load_steps, max_iter, tol)
        retry = ~result.converged
        if continuation and retry.any():  # past a limit point load control has no path: arc length from the start
            system.restore(start, retry)
            system.set_load(np.where(retry, target, state.load_factor.numpy()))
            result = merge_results(result, solve_arc_length(system, load_steps, max_iter, tol, part=retry), retry)
    else:
        result = solve_arc_length(system, load_steps, max_iter, tol, **options)
    state.status.assign(wp.array(result.status.astype(np.int32), dtype=int, device=model.device))
    return result


def _check_numbers(**given):
    """One-line refusals of the globalised solvers' settings (Q3): counts are integers >= 1 (no bool or float),
    tol a finite number > 0, psi a finite number >= 0, mixed and continuation bools."""
    for key, v in given.items():
        if key == "max_steps" and v is None:
            continue
        if key in ("load_steps", "max_iter", "max_steps", "target_iterations"):
            ok = isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) and v >= 1
            want = "an integer >= 1"
        elif key in ("tol", "psi"):
            ok = (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
                  and np.isfinite(v) and (v > 0 if key == "tol" else v >= 0))
            want = "a finite number > 0" if key == "tol" else "a finite number >= 0"
        elif key in ("mixed", "continuation"):
            ok, want = isinstance(v, (bool, np.bool_)), "True or False"
        else:
            continue
        if not ok:
            raise InputError(f"solve_static: {key} must be {want}, got {v!r}")
