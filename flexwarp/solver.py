"""Lie-group generalized-alpha integrator with Newton iterations on the scaled iteration matrix
(Bruls, Cardona, Arnold 2012; formulation Sec. 4.3 and 5), and a static Newton solver with load stepping.

Every launch covers the whole batch; each instance has its own convergence test and status flag. A failed
instance is frozen at its last good state and never touches the others.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.io.schema import REQUIRED, Field, check_fields
from flexwarp.kernels import assembly, blocks, integrator
from flexwarp.kernels.lie import mat66d, vec6d
from flexwarp.kernels.codes import CHARTED_JOINTS, DriveKind
from flexwarp.model import Model, State

STATUS_NAMES = {0: "ok", 1: "newton did not converge", 2: "non-finite state", 3: "singular iteration matrix"}


def alpha_coefficients(rho_inf: float):
    """alpha_m = (2 rho - 1)/(rho + 1), alpha_f = rho/(rho + 1), gamma = 1/2 + alpha_f - alpha_m,
    beta = (gamma + 1/2)^2 / 4 (Sec. 5.1)."""
    am = (2 * rho_inf - 1) / (rho_inf + 1)
    af = rho_inf / (rho_inf + 1)
    gamma = 0.5 + af - am
    beta = 0.25 * (gamma + 0.5) ** 2
    return am, af, gamma, beta


SOLVER_FIELDS = (
    Field("dt", "float", "s", REQUIRED, low=0.0, low_open=True, high=1e3, doc="time step h"),
    Field("rho_inf", "float", "-", 0.5, low=0.0, high=1.0, doc="spectral radius at infinite frequency (numerical damping)"),
    Field("max_iter", "int", "-", 25, low=1, high=1000, doc="Newton iterations per step before an instance fails"),
    Field("atol", "float", "m, rad", 1e-10, low=0.0, low_open=True, doc="absolute increment tolerance"),
    Field("rtol", "float", "-", 1e-8, low=0.0, doc="relative increment tolerance"),
    Field("scaled", "bool", "", True, doc="Bottasso scaling of the iteration matrix (Sec. 4.3)"),
    Field("linear_solver", "choice", "", "auto", choices=("auto", "structured", "dense"),
          doc="structured elimination (auto: unless beam elements form a cycle) or the dense LU reference"),
    Field("use_graphs", "bool", "", True, doc="replay the step from captured graphs after the first one"),
)
"""SolverOptions' fields, declared once: scene files ([solver]) and sweep configs read the same declarations."""


@dataclass
class SolverOptions:
    """Options of the generalized-alpha solver; fields, units and bounds in SOLVER_FIELDS."""

    dt: float
    rho_inf: float = 0.5
    max_iter: int = 25
    atol: float = 1e-10
    rtol: float = 1e-8
    scaled: bool = True
    linear_solver: str = "auto"
    use_graphs: bool = True

    def __post_init__(self):
        if isinstance(self.dt, np.floating):
            self.dt = float(self.dt)
        check_fields("SolverOptions", SOLVER_FIELDS, self)


def elimination_plan(model: Model):
    """Leaves-first elimination order of the node blocks along the beam forest (None if the element graph has a
    cycle). Returns dict of int arrays: order, parent, ip, pi (offd indices of A_ip, A_pi), ncols/cols (the border
    columns each node's coupling blocks can fill)."""
    nn = model.n_node
    en = model.elem_node.numpy()[: model.n_elem] if model.n_elem else np.zeros((0, 2), int)
    adj = [[] for _ in range(nn)]
    for e, (a, b) in enumerate(en):
        adj[a].append((b, e))
        adj[b].append((a, e))
    order, parent, via = [], np.full(nn, -1), np.full(nn, -1)
    seen = np.zeros(nn, bool)
    for root in range(nn - 1, -1, -1):
        if seen[root]:
            continue
        stack, visit = [root], []
        seen[root] = True
        while stack:
            i = stack.pop()
            visit.append(i)
            for j, e in adj[i]:
                if e == via[i]:
                    continue
                if seen[j]:
                    return None  # cycle among beam elements
                seen[j] = True
                parent[j], via[j] = i, e
                stack.append(j)
        order.extend(reversed(visit))  # children before parents
    ip, pi = np.zeros(nn, int), np.zeros(nn, int)
    for i in range(nn):
        e = via[i]
        if e >= 0:
            a = en[e][0]
            ip[i], pi[i] = (2 * e, 2 * e + 1) if a == i else (2 * e + 1, 2 * e)
    # border columns (multipliers of the joints on a node, plus the fill from its eliminated children)
    cols = [set() for _ in range(nn)]
    jp, jc = model.joint_parent.numpy()[: model.n_joint], model.joint_child.numpy()[: model.n_joint]
    for j in range(model.n_joint):
        for n in (jp[j], jc[j]):
            if n >= 0:
                cols[n].update(model.n_jcoord + 6 * j + k for k in range(6))
    for i in order:
        if parent[i] >= 0:
            cols[parent[i]] |= cols[i]
    width = max(1, max(len(c) for c in cols))
    col_arr = np.zeros((nn, width), int)
    for i, c in enumerate(cols):
        col_arr[i, : len(c)] = sorted(c)
    return dict(order=np.array(order), parent=parent, ip=ip, pi=pi, ncols=np.array([len(c) for c in cols]),
                cols=col_arr)


def block_array(shape, dtype, device):
    """Array indexed batch-last [..., instance]. On a GPU it is stored batch-last (coalesced across threads); on
    the CPU, where one thread walks one instance's blocks, it is stored batch-first and viewed transposed."""
    if wp.get_device(device).is_cuda:
        return wp.zeros(shape, dtype=dtype, device=device)
    nd = len(shape)
    base = wp.zeros((shape[-1],) + tuple(shape[:-1]), dtype=dtype, device=device)
    view = base.transpose(tuple(range(1, nd)) + (0,))
    view.storage = base  # contiguous storage, for memsets (graph capture zeroes contiguous arrays only)
    return view


def zero(arr):
    getattr(arr, "storage", arr).zero_()


class Workspace:
    """Scratch arrays of the Newton loop (kept out of State; allocated once)."""

    def __init__(self, model: Model):
        b, dev = model.batch, model.device
        z = lambda *s: wp.zeros(s, dtype=wp.float64, device=dev)  # noqa: E731
        self.pose = wp.zeros((b, model.n_node), dtype=wp.mat44d, device=dev)
        self.tan = wp.array(np.tile(np.eye(6), (b, model.n_node, 1, 1)), dtype=mat66d, device=dev)
        self.identity_tan = wp.clone(self.tan)
        self.q = z(b, max(model.n_jcoord, 1))
        self.v = z(b, model.nq)
        self.vdot = z(b, model.nq)
        self.a_star = z(b, model.nq)
        self.dq = z(b, model.nq)
        self.lam = z(b, max(model.nc, 1))
        nz = model.n - 6 * model.n_node
        self.nz = nz
        self.resid = z(b, model.n)
        # block storage, indexed batch-last (see kernels.blocks)
        self.diag = block_array((model.n_node, b), mat66d, dev)
        self.offd = block_array((max(2 * model.n_elem, 1), b), mat66d, dev)
        self.ediag = block_array((max(2 * model.n_elem, 1), b), mat66d, dev)
        self.eres = block_array((max(2 * model.n_elem, 1), b), vec6d, dev)
        # element slots of each node ([2e] = node A of element e, [2e + 1] = node B)
        en = model.elem_node.numpy()[: model.n_elem]
        slots = [[] for _ in range(model.n_node)]
        for e, (na, nb) in enumerate(en):
            slots[na].append(2 * e)
            slots[nb].append(2 * e + 1)
        width = max([1] + [len(s) for s in slots])
        sl = np.zeros((model.n_node, width), np.int32)
        for i, s in enumerate(slots):
            sl[i, : len(s)] = s
        self.node_nslot = wp.array(np.array([len(s) for s in slots], np.int32), dtype=int, device=dev)
        self.node_slot = wp.array(sl, dtype=int, device=dev)
        self.cpl_col = block_array((model.n_node, max(nz, 1), b), vec6d, dev)
        self.cpl_row = block_array((model.n_node, max(nz, 1), b), vec6d, dev)
        self.border = block_array((max(nz, 1), max(nz, 1), b), wp.float64, dev)
        self.sol = z(b, model.n)
        self.mat = None  # dense matrix, allocated by the dense path only
        self.plan = None
        self.lmat = self.gvec = self.gmat = None
        self.active = wp.zeros(b, dtype=int, device=dev)
        self.status = wp.zeros(b, dtype=int, device=dev)
        self.iters = wp.zeros(b, dtype=int, device=dev)
        self.n_active = wp.zeros(1, dtype=int, device=dev)
        self.zeros_nq = z(b, model.nq)
        self.zeros_lam = z(b, max(model.nc, 1))


def assemble(model: Model, ws: Workspace, state: State, pose, tan, q, v, vdot, lam, res_scale, k_scale, m_scale,
             c_scale, time_offset=0.0, acc_level=0, fd_eps=2e-4):
    """Residual (dynamic rows times res_scale) and block iteration matrix of every active instance."""
    dev = model.device
    b = model.batch
    f = wp.float64
    # diag, offd and the element slots are overwritten by the kernels; the couplings and border are sparse
    for arr in (ws.resid, ws.cpl_col, ws.cpl_row, ws.border):
        zero(arr)
    g = wp.vec3d(*model.gravity)
    if model.n_elem:
        wp.launch(assembly.beam_elements, dim=(model.n_elem, b),
                  inputs=[model.elem_node, model.elem_length, model.elem_d0, model.elem_stiffness, ws.active, pose, tan,
                          f(res_scale), f(k_scale)],
                  outputs=[ws.eres, ws.ediag, ws.offd], device=dev)
        if model.inertia == "consistent":
            from flexwarp.kernels import inertia

            wp.launch(inertia.beam_inertia_consistent, dim=(model.n_elem, b),
                      inputs=[model.elem_node, model.elem_length, model.elem_mass, g, ws.active, pose, tan, v, vdot,
                              f(res_scale), f(k_scale), f(m_scale), f(c_scale)],
                      outputs=[ws.eres, ws.ediag, ws.offd], device=dev)
    wp.launch(assembly.nodes, dim=(model.n_node, b),
              inputs=[model.node_mass, model.node_load, ws.node_nslot, ws.node_slot, g, ws.active, ws.eres, ws.ediag,
                      pose, tan, v, vdot, state.load_factor,
                      f(res_scale), f(k_scale), f(m_scale), f(c_scale)],
              outputs=[ws.resid, ws.diag], device=dev)
    if model.n_joint:
        wp.launch(assembly.joints, dim=(model.n_joint, b),
                  inputs=[model.joint_parent, model.joint_child, model.joint_ncoord, model.joint_coord_adr,
                          model.joint_drive, model.joint_frame_parent, model.joint_frame_child, model.joint_axes,
                          model.joint_damping, model.drive_params, model.n_node, model.nq, model.n_jcoord, ws.active,
                          pose, tan, q, v, lam, state.time, f(time_offset), state.joint_force, state.drive_target,
                          f(res_scale), f(c_scale), acc_level, f(fd_eps)],
                  outputs=[ws.resid, ws.cpl_col, ws.cpl_row, ws.border], device=dev)


def dense_matrix(model: Model, ws: Workspace):
    """Scatters the block matrix into ws.mat (B, n, n) (reference path and tests)."""
    if ws.mat is None:
        ws.mat = wp.zeros((model.batch, model.n, model.n), dtype=wp.float64, device=model.device)
    wp.launch(blocks.scatter_dense, dim=(model.batch, model.n),
              inputs=[ws.active, model.elem_node, model.n_node, model.n_elem, ws.diag, ws.offd, ws.cpl_col,
                      ws.cpl_row, ws.border, ws.nz], outputs=[ws.mat], device=model.device)
    return ws.mat


def linear_solve(model: Model, ws: Workspace, method: str = "auto"):
    """Newton step S x = -r of every active instance: structured elimination when the beam graph is a forest
    ("auto"), else (or "dense") the dense LU reference."""
    if method != "dense" and ws.plan is None:
        plan = elimination_plan(model)
        if plan is None:
            if method == "structured":
                raise InputError("linear_solver 'structured' needs beam elements without cycles; use 'dense'")
            method = "dense"
        else:
            dev = model.device
            ws.plan = {k: wp.array(v.astype(np.int32), dtype=int, device=dev) for k, v in plan.items()}
            ws.lmat = block_array((model.n_node, model.batch), mat66d, dev)
            ws.gvec = block_array((model.n_node, model.batch), vec6d, dev)
            ws.gmat = block_array((model.n_node, max(ws.nz, 1), model.batch), vec6d, dev)
    if method == "dense" or ws.plan is None:
        mat = dense_matrix(model, ws)
        wp.launch(blocks.dense_solve, dim=model.batch, inputs=[ws.active, ws.resid, mat.transpose((1, 2, 0))],
                  outputs=[ws.sol, ws.status], device=model.device)
        return
    p = ws.plan
    wp.launch(blocks.structured_solve, dim=model.batch,
              inputs=[p["order"], p["parent"], p["ip"], p["pi"], p["ncols"], p["cols"], model.n_node, ws.nz, ws.active,
                      ws.resid,
                      ws.diag, ws.offd, ws.cpl_col, ws.cpl_row, ws.border, ws.lmat, ws.gvec, ws.gmat],
              outputs=[ws.sol, ws.status], device=model.device)


class GeneralizedAlpha:
    """Lie-group generalized-alpha time integrator for a batched Model.

    Usage: sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2)); sim.initialize(state); sim.step(state).
    """

    def __init__(self, model: Model, options: SolverOptions):
        self.model = model
        self.options = options
        self.ws = Workspace(model)
        self.am, self.af, self.gamma, self.beta = alpha_coefficients(options.rho_inf)
        h = options.dt
        self.beta_p = (1 - self.am) / (h * h * self.beta * (1 - self.af))
        self.gamma_p = self.gamma / (h * self.beta)
        self.s = self.beta * h * h if options.scaled else 1.0
        self.use_graphs = options.use_graphs
        self._graph_state = None
        jt, jd = model.joint_type.numpy()[: model.n_joint], model.joint_drive.numpy()[: model.n_joint]
        charted = np.isin(jt, [int(c) for c in CHARTED_JOINTS])
        self._has_charts = bool(np.any(charted & (jd == DriveKind.PASSIVE)))  # joints whose coordinates are re-charted past pi

    def initialize(self, state: State):
        """Consistent initial accelerations and multipliers from [[M, B^T], [B, 0]] [vdot; lam] =
        -[g; d2Phi/de2] (Sec. 5.2), a_0 = vdot_0."""
        m, ws = self.model, self.ws
        dev = m.device
        wp.copy(state.vdot, ws.zeros_nq)
        wp.copy(state.lam, ws.zeros_lam)
        wp.launch(integrator.begin_step, dim=m.batch, inputs=[state.frozen, state.lam, state.q],
                  outputs=[ws.active, ws.status, ws.iters, ws.lam, ws.q, ws.n_active], device=dev)
        assemble(m, ws, state, state.pose, ws.identity_tan, state.q, state.v, state.vdot, state.lam,
                 1.0, 0.0, 1.0, 0.0, acc_level=1)
        linear_solve(m, ws, self.options.linear_solver)
        wp.launch(integrator.newton_update, dim=(m.batch, m.n),
                  inputs=[ws.active, ws.sol, wp.float64(1.0), wp.float64(1.0), wp.float64(0.0), wp.float64(1.0), m.nq],
                  outputs=[ws.dq, ws.v, state.vdot, state.lam], device=dev)
        wp.copy(state.a, state.vdot)
        wp.launch(integrator.end_step, dim=m.batch, inputs=[ws.status, ws.iters, state.time, wp.float64(0.0)],
                  outputs=[state.frozen, state.status, state.fail_time, state.newton_iters], device=dev)

    # ---- one step = pre, Newton iterations, post; replayed from graphs after the first (eager) step ----
    def _pre(self, state):
        m, ws, o = self.model, self.ws, self.options
        f = wp.float64
        wp.launch(integrator.begin_step, dim=m.batch, inputs=[state.frozen, state.lam, state.q],
                  outputs=[ws.active, ws.status, ws.iters, ws.lam, ws.q, ws.n_active], device=m.device)
        wp.launch(integrator.predict, dim=(m.batch, m.nq),
                  inputs=[ws.active, state.v, state.vdot, state.a, f(o.dt), f(self.am), f(self.af), f(self.gamma),
                          f(self.beta)],
                  outputs=[ws.v, ws.vdot, ws.a_star, ws.dq], device=m.device)
        self._configure(state)

    def _iteration(self, state):
        m, ws, o = self.model, self.ws, self.options
        f = wp.float64
        h = o.dt
        wp.launch(integrator.reset_count, dim=1, outputs=[ws.n_active], device=m.device)
        assemble(m, ws, state, ws.pose, ws.tan, ws.q, ws.v, ws.vdot, ws.lam, self.s, self.s,
                 self.s * self.beta_p, self.s * self.gamma_p, time_offset=h)
        linear_solve(m, ws, o.linear_solver)
        wp.launch(integrator.newton_update, dim=(m.batch, m.n),
                  inputs=[ws.active, ws.sol, f(h), f(self.beta_p), f(self.gamma_p), f(1.0 / self.s), m.nq],
                  outputs=[ws.dq, ws.v, ws.vdot, ws.lam], device=m.device)
        wp.launch(integrator.convergence, dim=m.batch,
                  inputs=[ws.sol, ws.dq, f(h), m.nq, f(o.atol), f(o.rtol), o.max_iter],
                  outputs=[ws.active, ws.status, ws.iters, ws.n_active], device=m.device)
        self._configure(state)

    def _post(self, state):
        m, ws, o = self.model, self.ws, self.options
        f = wp.float64
        wp.launch(integrator.commit, dim=(m.batch, m.n),
                  inputs=[ws.status, ws.pose, ws.q, ws.v, ws.vdot, ws.a_star, ws.lam, state.frozen,
                          f((1 - self.af) / (1 - self.am)), f(o.dt), m.n_node, m.nq],
                  outputs=[state.pose, state.q, state.v, state.vdot, state.a, state.lam, state.time], device=m.device)
        wp.launch(integrator.end_step, dim=m.batch, inputs=[ws.status, ws.iters, state.time, f(o.dt)],
                  outputs=[state.frozen, state.status, state.fail_time, state.newton_iters], device=m.device)
        if self._has_charts:
            wp.launch(integrator.rechart_joints, dim=(m.n_joint, m.batch),
                      inputs=[m.joint_type, m.joint_drive, m.joint_coord_adr, m.joint_axes, m.n_node, state.frozen],
                      outputs=[state.q, state.v, state.vdot, state.a], device=m.device)

    def step(self, state: State):
        """Advances every non-frozen instance by dt, in place. No host synchronisation inside the Newton loop on
        a GPU with conditional graphs (the whole step is one graph with a device-side while loop); on the CPU
        the per-iteration launches are replayed from graphs and the loop stops when no instance is active."""
        if not self.use_graphs or self._graph_state is None or self._graph_state[0] is not state:
            self._step_eager(state)
            if self.use_graphs:
                self._capture(state)
            return
        graphs = self._graph_state[1]
        if "step" in graphs:
            wp.capture_launch(graphs["step"])
            return
        wp.capture_launch(graphs["pre"])
        for _ in range(self.options.max_iter):
            wp.capture_launch(graphs["iter"])
            if self.ws.n_active.numpy()[0] == 0:
                break
        wp.capture_launch(graphs["post"])

    def _step_eager(self, state):
        self._pre(state)
        for _ in range(self.options.max_iter):
            self._iteration(state)
            if self.ws.n_active.numpy()[0] == 0:
                break
        self._post(state)

    def _capture(self, state):
        dev = wp.get_device(self.model.device)
        graphs = {}
        if dev.is_cuda and wp.is_conditional_graph_supported():
            with wp.ScopedCapture(device=dev) as cap:
                self._pre(state)
                wp.capture_while(self.ws.n_active, while_body=self._iteration, state=state)
                self._post(state)
            graphs["step"] = cap.graph
        else:
            for name, fn in (("pre", self._pre), ("iter", self._iteration), ("post", self._post)):
                with wp.ScopedCapture(device=dev) as cap:
                    fn(state)
                graphs[name] = cap.graph
        self._graph_state = (state, graphs)  # keeps the captured arrays alive

    def _configure(self, state):
        m, ws = self.model, self.ws
        wp.launch(integrator.configure, dim=(m.batch, m.n_node + m.n_jcoord),
                  inputs=[ws.active, state.pose, state.q, ws.dq, wp.float64(self.options.dt), m.n_node],
                  outputs=[ws.pose, ws.tan, ws.q], device=m.device)


def solve_static(model: Model, state: State, load_steps: int = 1, max_iter: int = 50, tol: float = 1e-10,
                 max_rotation: float = 0.3):
    """Static equilibrium under gravity and node loads by Newton with load stepping (load_factor k/N) and an
    increment limiter (Sec. 2.3 caveat). Returns the iterations used per load step; raises if not converged."""
    ws = Workspace(model)
    dev, b = model.device, model.batch
    base = state.load_factor.numpy().copy()
    iters = []
    for k in range(1, load_steps + 1):
        state.load_factor.assign(wp.array(base * k / load_steps, dtype=wp.float64, device=dev))
        ws.active.fill_(1)
        for it in range(max_iter):
            assemble(model, ws, state, state.pose, ws.identity_tan, state.q, ws.zeros_nq, ws.zeros_nq, state.lam,
                     1.0, 1.0, 0.0, 0.0)
            linear_solve(model, ws, "dense")
            sol = ws.sol.numpy()
            done = np.max(np.abs(sol[:, : model.nq]), axis=1) < tol
            wp.launch(integrator.static_update, dim=b,
                      inputs=[ws.active, ws.sol, model.n_node, model.nq, wp.float64(max_rotation)],
                      outputs=[state.pose, state.q, state.lam], device=dev)
            if ws.status.numpy().any():
                raise RuntimeError("static solve: singular iteration matrix")
            ws.active.assign(wp.array((~done).astype(np.int32), dtype=int, device=dev))
            if done.all():
                break
        else:
            raise RuntimeError(f"static solve did not converge at load step {k}/{load_steps}")
        iters.append(it + 1)
    return iters
