"""Lie-group generalized-alpha time integrator with Newton iterations on the scaled iteration matrix
(Bruls, Cardona, Arnold 2012; formulation Sec. 4.3 and 5).

Every launch covers the whole batch; each instance has its own convergence test and status flag. An instance
whose Newton solve fails is retried once within the step from a conservative predictor (Sec. 5.6); one that fails
again is frozen at its last good state and never touches the others.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.kernels import generalized_alpha as step_kernels
from flexwarp.kernels import joint_charts
from flexwarp.kernels.codes import CHARTED_JOINTS, DriveKind
from flexwarp.model import Model, State
from flexwarp.solver.newton_system import assemble, linear_solve
from flexwarp.solver.options import SolverOptions, alpha_coefficients, warn_undamped_constraints
from flexwarp.solver.workspace import Workspace

RETRY_MAX_ROTATION = 1.0
"""Largest node rotation increment [rad] of one Newton iteration in a retried solve (Sec. 5.6, (5.13))."""


class GeneralizedAlpha:
    """Lie-group generalized-alpha time integrator for a batched Model.

    Usage: sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2)); sim.initialize(state); sim.step(state).
    retry=False leaves out the retry of a failed solve (Sec. 5.6), e.g. to measure what it rescues.
    """

    def __init__(self, model: Model, options: SolverOptions, retry: bool = True):
        if options.coordinates != "nodal":
            raise InputError(f"SolverOptions.coordinates = {options.coordinates!r} is stepped by JointCoordinates: "
                             "build the solver with flexwarp.solver.make_solver(model, options)")
        self.model = model
        self.options = options
        warn_undamped_constraints(options, model.n_joint)  # issue 17
        self.ws = Workspace(model)
        self.ws.inertia_tangent = options.inertia_tangent  # issue 16 item 6: newton_system.INERTIA_KERNELS
        if options.linear_solver == "auto" and wp.get_device(model.device).is_cuda:
            # issue 16: on a GPU "auto" takes the variants measured fastest there (bench/RESULTS.md, H100: 1.2x on
            # FF5/FF10), with the same values to round-off: the column-wise element kernel and the structured solve
            # with the pivot rows exchanged at compile-time indices (the same partial pivoting, kept in registers)
            self.ws.element_kernel = "columns"
            self.ws.auto_structured = "structured_swap"
        self.am, self.af, self.gamma, self.beta = alpha_coefficients(options.rho_inf)
        h = options.dt
        self.beta_p = (1 - self.am) / (h * h * self.beta * (1 - self.af))
        self.gamma_p = self.gamma / (h * self.beta)
        self.s = self.beta * h * h if options.scaled else 1.0
        self.use_graphs = options.use_graphs
        self._graph_state = None
        self.retry = bool(retry)
        self._iters_first = wp.zeros(model.batch, dtype=int, device=model.device)  # Sec. 5.6
        jt, jd = model.joint_type.numpy()[: model.n_joint], model.joint_drive.numpy()[: model.n_joint]
        charted = np.isin(jt, [int(c) for c in CHARTED_JOINTS])
        # joints whose coordinates are re-charted past pi
        self._has_charts = bool(np.any(charted & (jd == DriveKind.PASSIVE)))
        # the active count read on the host between iterations: on the CPU a zero-copy view read after the
        # (synchronous) launches, made once; elsewhere a copy per read
        self._n_active_view = self.ws.n_active.numpy() if wp.get_device(model.device).is_cpu else None

    def initialize(self, state: State):
        """Consistent initial accelerations and multipliers from [[M, B^T], [B, 0]] [vdot; lam] =
        -[g; d2Phi/de2] (Sec. 5.2), a_0 = vdot_0."""
        m, ws = self.model, self.ws
        dev = m.device
        wp.copy(state.vdot, ws.zeros_nq)
        wp.copy(state.lam, ws.zeros_lam)
        wp.launch(step_kernels.begin_step, dim=m.batch, inputs=[state.frozen, state.lam, state.q],
                  outputs=[ws.active, ws.status, ws.iters, ws.lam, ws.q, ws.n_active, self._iters_first], device=dev)
        tangent, ws.inertia_tangent = ws.inertia_tangent, "exact"  # one linear solve: the exact M (issue 16 item 6)
        assemble(m, ws, state, state.pose, ws.identity_tan, state.q, state.v, state.vdot, state.lam,
                 1.0, 0.0, 1.0, 0.0, acc_level=1)
        ws.inertia_tangent = tangent
        linear_solve(m, ws, self.options.linear_solver)
        wp.launch(step_kernels.newton_update, dim=(m.batch, m.n),
                  inputs=[ws.active, ws.sol, wp.float64(1.0), wp.float64(1.0), wp.float64(0.0), wp.float64(1.0), m.nq],
                  outputs=[ws.dq, ws.v, state.vdot, state.lam], device=dev)
        wp.copy(state.a, state.vdot)
        wp.launch(step_kernels.end_step, dim=m.batch,
                  inputs=[ws.status, ws.iters, self._iters_first, state.time, wp.float64(0.0)],
                  outputs=[state.frozen, state.status, state.fail_time, state.newton_iters], device=dev)

    # ---- one step = pre, Newton iterations, post; replayed from graphs after the first (eager) step ----
    def _pre(self, state):
        m, ws, o = self.model, self.ws, self.options
        f = wp.float64
        wp.launch(step_kernels.begin_step, dim=m.batch, inputs=[state.frozen, state.lam, state.q],
                  outputs=[ws.active, ws.status, ws.iters, ws.lam, ws.q, ws.n_active, self._iters_first],
                  device=m.device)
        wp.launch(step_kernels.predict, dim=(m.batch, m.nq),
                  inputs=[ws.active, state.v, state.vdot, state.a, f(o.dt), f(self.am), f(self.af), f(self.gamma),
                          f(self.beta)],
                  outputs=[ws.v, ws.vdot, ws.a_star, ws.dq], device=m.device)
        self._configure(state)

    def _iteration(self, state):
        m, ws, o = self.model, self.ws, self.options
        f = wp.float64
        h = o.dt
        wp.launch(step_kernels.reset_count, dim=1, outputs=[ws.n_active], device=m.device)
        assemble(m, ws, state, ws.pose, ws.tan, ws.q, ws.v, ws.vdot, ws.lam, self.s, self.s,
                 self.s * self.beta_p, self.s * self.gamma_p, time_offset=h)
        linear_solve(m, ws, o.linear_solver)
        if self.retry:  # damped increments of a retried solve only (Sec. 5.6, (5.13))
            wp.launch(step_kernels.limit_retry_increment, dim=m.batch,
                      inputs=[ws.active, self._iters_first, m.n_node, f(RETRY_MAX_ROTATION)], outputs=[ws.sol],
                      device=m.device)
        wp.launch(step_kernels.newton_update, dim=(m.batch, m.n),
                  inputs=[ws.active, ws.sol, f(h), f(self.beta_p), f(self.gamma_p), f(1.0 / self.s), m.nq],
                  outputs=[ws.dq, ws.v, ws.vdot, ws.lam], device=m.device)
        wp.launch(step_kernels.convergence, dim=m.batch,
                  inputs=[ws.sol, ws.dq, f(h), m.nq, f(o.atol), f(o.rtol), o.max_iter],
                  outputs=[ws.active, ws.status, ws.iters, ws.n_active], device=m.device)
        self._configure(state)

    def _retry(self, state):
        """Sec. 5.6: the instances whose solve failed restart from Dq = v_n (5.12); the others are untouched."""
        m, ws, o = self.model, self.ws, self.options
        if not self.retry:
            wp.launch(step_kernels.reset_count, dim=1, outputs=[ws.n_active], device=m.device)
            return
        f = wp.float64
        wp.launch(step_kernels.retry_predict, dim=(m.batch, m.nq),
                  inputs=[state.frozen, ws.status, state.v, state.vdot, state.a, f(o.dt), f(self.am), f(self.af),
                          f(self.gamma), f(self.beta)],
                  outputs=[ws.v, ws.vdot, ws.a_star, ws.dq, ws.n_active], device=m.device)
        wp.launch(step_kernels.retry_begin, dim=m.batch, inputs=[state.frozen, state.lam],
                  outputs=[ws.active, ws.status, ws.iters, self._iters_first, ws.lam, ws.n_active], device=m.device)
        self._configure(state)

    def _post(self, state):
        m, ws, o = self.model, self.ws, self.options
        f = wp.float64
        wp.launch(step_kernels.commit, dim=(m.batch, m.n),
                  inputs=[ws.status, ws.pose, ws.q, ws.v, ws.vdot, ws.a_star, ws.lam, state.frozen,
                          f((1 - self.af) / (1 - self.am)), f(o.dt), m.n_node, m.nq],
                  outputs=[state.pose, state.q, state.v, state.vdot, state.a, state.lam, state.time], device=m.device)
        wp.launch(step_kernels.end_step, dim=m.batch,
                  inputs=[ws.status, ws.iters, self._iters_first, state.time, f(o.dt)],
                  outputs=[state.frozen, state.status, state.fail_time, state.newton_iters], device=m.device)
        if self._has_charts:
            wp.launch(joint_charts.rechart_joints, dim=(m.n_joint, m.batch),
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
        self._newton_loop(lambda: wp.capture_launch(graphs["iter"]))
        wp.capture_launch(graphs["retry"])
        if self._n_active() > 0:
            self._newton_loop(lambda: wp.capture_launch(graphs["iter"]))
        wp.capture_launch(graphs["post"])

    def _n_active(self) -> int:
        """Instances still iterating (ws.n_active[0]), read on the host."""
        if self._n_active_view is not None:
            return int(self._n_active_view[0])
        return int(self.ws.n_active.numpy()[0])

    def _newton_loop(self, iteration):
        for _ in range(self.options.max_iter):
            iteration()
            if self._n_active() == 0:
                break

    def _step_eager(self, state):
        self._pre(state)
        self._newton_loop(lambda: self._iteration(state))
        self._retry(state)
        if self._n_active() > 0:
            self._newton_loop(lambda: self._iteration(state))
        self._post(state)

    def _capture(self, state):
        dev = wp.get_device(self.model.device)
        graphs = {}
        if dev.is_cuda and wp.is_conditional_graph_supported():
            with wp.ScopedCapture(device=dev) as cap:
                self._pre(state)
                wp.capture_while(self.ws.n_active, while_body=self._iteration, state=state)
                self._retry(state)
                wp.capture_while(self.ws.n_active, while_body=self._iteration, state=state)
                self._post(state)
            graphs["step"] = cap.graph
        else:
            parts = (("pre", self._pre), ("iter", self._iteration), ("retry", self._retry), ("post", self._post))
            for name, fn in parts:
                with wp.ScopedCapture(device=dev) as cap:
                    fn(state)
                graphs[name] = cap.graph
        self._graph_state = (state, graphs)  # keeps the captured arrays alive

    def _configure(self, state):
        m, ws = self.model, self.ws
        wp.launch(step_kernels.configure, dim=(m.batch, m.n_node + m.n_jcoord),
                  inputs=[ws.active, state.pose, state.q, ws.dq, wp.float64(self.options.dt), m.n_node],
                  outputs=[ws.pose, ws.tan, ws.q], device=m.device)
