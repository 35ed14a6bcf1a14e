"""Jacobians of one converged Lie-group generalized-alpha step (docs/derivatives_adjoint.md §1; Sonneville &
Bruls 2014, direct and adjoint methods; formulation Sec. 5.2).

A step n -> n+1 solves G(x_{n+1}(x_n, w), y; theta, u_n) = 0 for w = h Dq (nq) and y = s lambda_{n+1} (nc), with
  x_{n+1} = (H_n exp(w_i) per node, q_n + w_q, v* + gamma' (w - w_p), beta' (w - w_p), a* + c_a beta' (w - w_p)),
  a* = c1 vdot_n - c2 a_n, v* = v_n + h (1 - gamma) a_n + h gamma a*, w_p = h v_n + h^2 (1/2 - beta) a_n + h^2 beta a*
  (c1 = alpha_f/(1 - alpha_m), c2 = alpha_m/(1 - alpha_m), c_a = (1 - alpha_f)/(1 - alpha_m)),
and G = (s R_dyn, Phi) the scaled residual of the Newton loop (kernels package docstring). In the state tangent
(right-trivialised poses H exp(d)) the step is linear in its perturbations:
  dx_{n+1} = P dx_n + Q dw,   P: d_H -> Ad_{exp(-w)} d_H, Q: dw_i -> T_SE3(w_i) dw_i (+ the scalar rows above),
  dG = E dx_{n+1} + Bc dy + G_theta dtheta + G_u du,   E = [K + K_g, s C, s M, 0] (dG/d(H, q; v; vdot; a)),
so dG/dx_n = E P and dG/d(w, y) = [E Q, Bc] = the exact iteration matrix (the Newton matrix with the joints'
geometric stiffness K_g = d(s B^T lambda)/d(config), which the Newton loop leaves out, added).
K, C, M, Bc come from the existing assembly (tan = identity, coefficient scales chosen to isolate each block);
K_g from kernels.step_derivatives; G_theta as residual differences (parameters.py); G_u from inputs.py.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from flexwarp.builder import make_state
from flexwarp.derivatives.backend import NumpyBackend
from flexwarp.derivatives.block_ops import DeviceBlockOps, HostBlockOps, host_sets, put
from flexwarp.derivatives.joint_stiffness import joint_index_maps, launch_joint_stiffness
from flexwarp.derivatives.structured import BLOCK_NAMES, BlockAlgebra, add_geometric, block_plan, iteration_blocks
from flexwarp.errors import InputError
from flexwarp.kernels import step_derivatives as sk
from flexwarp.kernels.lie import mat66d
from flexwarp.solver.elimination import elimination_plan
from flexwarp.solver.newton_system import assemble, dense_matrix
from flexwarp.solver.options import SolverOptions, alpha_coefficients
from flexwarp.solver.workspace import Workspace, block_array

REFINE = 2  # iterative-refinement steps of the structured solves


class StepCoefficients:
    """Scalars of the step (Sec. 5.1-5.2) and the 3x3 map of (v, vdot, a) at fixed w."""

    def __init__(self, options: SolverOptions):
        am, af, g, be = alpha_coefficients(options.rho_inf)
        h = options.dt
        self.h = h
        self.s = be * h * h if options.scaled else 1.0
        self.beta_p = (1 - am) / (h * h * be * (1 - af))
        self.gamma_p = g / (h * be)
        self.c_a = (1 - af) / (1 - am)
        c1, c2 = af / (1 - am), am / (1 - am)
        a_star = np.array([0.0, c1, -c2])
        v_star = np.array([1.0, h * g * c1, h * (1 - g) - h * g * c2])
        w_p = np.array([h, h * h * be * c1, h * h * (0.5 - be) - h * h * be * c2])
        # rows v', vdot', a'; columns v_n, vdot_n, a_n (at fixed w)
        self.vel = np.stack([v_star - self.gamma_p * w_p, -self.beta_p * w_p, a_star - self.c_a * self.beta_p * w_p])
        self.q_vel = np.array([self.gamma_p, self.beta_p, self.c_a * self.beta_p])  # d(v', vdot', a')/dw


class StepLinearization:
    """The Jacobians of one converged step (see the module docstring), per instance, dense, as arrays of the
    backend `xp` (backend.py: NumPy on the host, or torch on the model's device).

    Attributes: jw (B, n, n) = dG/d(w, y); e_cfg (B, n, nq) = K + K_g; sc, sm (B, n, nq) = s C, s M;
    tan, ad (B, nn, 6, 6) = T_SE3(w_i), Ad_{exp(-w_i)}; g_u (B, n, nu); g_theta (B, n, P).
    Apply-methods act on stacks of columns (B, rows, k)."""

    def __init__(self, coef, nn, nq, jw, e_cfg, sc, sm, tan, ad, g_u, g_theta, xp=None):
        self.coef, self.nn, self.nq = coef, nn, nq
        self.jw, self.e_cfg, self.sc, self.sm = jw, e_cfg, sc, sm
        self.tan, self.ad, self.g_u, self.g_theta = tan, ad, g_u, g_theta
        self.xp = xp or NumpyBackend()
        self._vel = [[float(x) for x in row] for row in coef.vel]
        self._qv = [float(x) for x in coef.q_vel]

    def _blocks(self, mats, x, transpose=False):
        b, _, k = x.shape
        xn = x[:, : 6 * self.nn].reshape(b, self.nn, 6, k)
        m = self.xp.mt(mats) if transpose else mats
        return self.xp.matmul(m, xn).reshape(b, 6 * self.nn, k)

    def apply_p(self, x):
        """P dx (x: (B, nx, k))."""
        nq, v = self.nq, self._vel
        out = self.xp.empty_like(x)
        out[:, : 6 * self.nn] = self._blocks(self.ad, x)
        out[:, 6 * self.nn : nq] = x[:, 6 * self.nn : nq]
        parts = [x[:, nq * (i + 1) : nq * (i + 2)] for i in range(3)]
        for r in range(3):
            out[:, nq * (r + 1) : nq * (r + 2)] = v[r][0] * parts[0] + v[r][1] * parts[1] + v[r][2] * parts[2]
        return out

    def apply_p_t(self, m):
        """P^T mu."""
        nq, v = self.nq, self._vel
        out = self.xp.empty_like(m)
        out[:, : 6 * self.nn] = self._blocks(self.ad, m, transpose=True)
        out[:, 6 * self.nn : nq] = m[:, 6 * self.nn : nq]
        parts = [m[:, nq * (i + 1) : nq * (i + 2)] for i in range(3)]
        for c in range(3):
            out[:, nq * (c + 1) : nq * (c + 2)] = v[0][c] * parts[0] + v[1][c] * parts[1] + v[2][c] * parts[2]
        return out

    def apply_q(self, w):
        """Q dw (w: (B, nq, k)) -> (B, nx, k)."""
        nq = self.nq
        b, _, k = w.shape
        out = self.xp.empty((b, 4 * nq, k))
        out[:, : 6 * self.nn] = self._blocks(self.tan, w)
        out[:, 6 * self.nn : nq] = w[:, 6 * self.nn : nq]
        for r in range(3):
            out[:, nq * (r + 1) : nq * (r + 2)] = self._qv[r] * w
        return out

    def apply_q_t(self, m):
        """Q^T mu -> (B, nq, k)."""
        nq = self.nq
        out = self.xp.empty((m.shape[0], nq, m.shape[2]))
        out[:, : 6 * self.nn] = self._blocks(self.tan, m, transpose=True)
        out[:, 6 * self.nn : nq] = m[:, 6 * self.nn : nq]
        for r in range(3):
            out += self._qv[r] * m[:, nq * (r + 1) : nq * (r + 2)]
        return out

    def apply_e(self, x):
        """E dx_{n+1} -> (B, n, k)."""
        nq, mm = self.nq, self.xp.matmul
        return mm(self.e_cfg, x[:, :nq]) + mm(self.sc, x[:, nq : 2 * nq]) + mm(self.sm, x[:, 2 * nq : 3 * nq])

    def apply_e_t(self, nu):
        """E^T nu -> (B, nx, k)."""
        nq, xp = self.nq, self.xp
        out = xp.zeros((nu.shape[0], 4 * nq, nu.shape[2]))
        out[:, :nq] = xp.matmul(xp.mt(self.e_cfg), nu)
        out[:, nq : 2 * nq] = xp.matmul(xp.mt(self.sc), nu)
        out[:, 2 * nq : 3 * nq] = xp.matmul(xp.mt(self.sm), nu)
        return out

    def solve(self, r):
        """J_w^{-1} r (r: (B, n, k))."""
        return self.xp.solve(self.jw, r)

    def solve_t(self, r):
        """J_w^{-T} r."""
        return self.xp.solve(self.xp.mt(self.jw), r)

    def dense(self):
        """Dense (dG/dx_n (B, n, nx), P (B, nx, nx), Q (B, nx, nq)) for inspection and tests."""
        b, nx, xp = self.tan.shape[0], 4 * self.nq, self.xp
        p = self.apply_p(xp.eye(nx, b))
        q = self.apply_q(xp.eye(self.nq, b))
        return xp.to_numpy(self.apply_e(p)), xp.to_numpy(p), xp.to_numpy(q)


class BlockStepLinearization(StepLinearization):
    """StepLinearization kept in the block storage (block_ops.py, structured.py): J_w and E applied and solved
    blockwise, with the structured elimination for J_w and its transpose; `jw` is formed densely only when asked
    for (tests). Valid until the next StepJacobians.at (the device blocks are reused)."""

    def __init__(self, coef, nn, nq, n, ops, tan, ad):
        self.coef, self.nn, self.nq, self.n, self.ops = coef, nn, nq, n, ops
        self.tan, self.ad, self.g_u, self.g_theta = tan, ad, None, None
        self.xp = NumpyBackend()
        self._vel = [[float(x) for x in row] for row in coef.vel]
        self._qv = [float(x) for x in coef.q_vel]

    @property
    def jw(self):
        b = self.tan.shape[0]
        return self.ops.matvec([("J", np.broadcast_to(np.eye(self.n), (b, self.n, self.n)).copy(), 0, 0, 0)])

    def _pad(self, x):
        out = np.zeros((x.shape[0], self.n, x.shape[2]))
        out[:, : self.nq] = x
        return out

    def apply_e(self, x):
        nq, pad = self.nq, self._pad
        return self.ops.matvec([("E", pad(x[:, :nq]), 0, 1, 0), ("C", pad(x[:, nq : 2 * nq]), 0, 1, 1),
                                ("M", pad(x[:, 2 * nq : 3 * nq]), 0, 1, 1)])

    def apply_e_t(self, nu):
        nq, mv = self.nq, self.ops.matvec
        out = np.zeros((nu.shape[0], 4 * nq, nu.shape[2]))
        out[:, :nq] = mv([("E", nu, 1, 0, 0)])[:, :nq]
        out[:, nq : 2 * nq] = mv([("C", nu, 1, 1, 0)])[:, :nq]
        out[:, 2 * nq : 3 * nq] = mv([("M", nu, 1, 1, 0)])[:, :nq]
        return out

    def _refined(self, r, t):
        """Structured solve plus REFINE steps of iterative refinement (x += J^-1 (r - J x)): the block elimination
        pivots only inside the 6x6 blocks, the refinement brings it to the dense LU's round-off."""
        return self.ops.solve(np.asarray(r, float), transpose=t, refine=REFINE)

    def solve(self, r):
        return self._refined(r, False)

    def solve_t(self, r):
        return self._refined(r, True)


class StepJacobians:
    """Evaluates StepLinearization at a recorded converged step (on its own Workspace; the solver's is untouched).

    A record holds the state after the step (pose, q, v, vdot, lam), the time before it, xi = h Dq (B, nq) and the
    inputs used (joint_force, drive_target)."""

    skip = None  # (B,) bool: failed instances, solved with the identity (Rollout on_failure="nan")

    def __init__(self, model, options: SolverOptions, params, inputs, backend=None):
        if model.inertia != "lumped":
            raise InputError("derivatives support inertia 'lumped' (the consistent inertia's tangent leaves out "
                             "d(f_inertia)/dq and the consistent gravity's dQ/dd)")
        self.model, self.params, self.inputs = model, params, inputs
        self.xp = backend or NumpyBackend()
        self.coef = StepCoefficients(options)
        self.ws = Workspace(model)
        self.ws.active.fill_(1)
        self.st = make_state(model)
        b, nn, nj = model.batch, model.n_node, model.n_joint
        dev = model.device
        self.tan = wp.zeros((b, nn), dtype=mat66d, device=dev)
        self.ad = wp.zeros((b, nn), dtype=mat66d, device=dev)
        self.gk = wp.zeros((b, max(nj, 1), sk.NLOC, sk.NLOC), dtype=wp.float64, device=dev)
        self.bq = wp.zeros((b, max(nj, 1), 6, 3), dtype=wp.float64, device=dev)
        self.xi = wp.zeros((b, model.nq), dtype=wp.float64, device=dev)
        self.mats = [wp.zeros((b, model.n, model.n), dtype=wp.float64, device=dev)]  # + M, C on the dense path
        n_par = params.count if params is not None else 0
        self.res = [wp.zeros((b, model.n), dtype=wp.float64, device=dev) for _ in range(1 + n_par)]
        lin_cols = inputs.linear_columns()
        self.res_u = [wp.zeros((b, model.n), dtype=wp.float64, device=dev) for _ in lin_cols]
        self.st_u = [dataclasses.replace(self.st, **{f: wp.clone(getattr(self.st, f))}) for f, _, _ in lin_cols]
        self.use_graphs = options.use_graphs
        self._graph = None
        self._gk_maps = joint_index_maps(self.model)
        self._mass_valid = False
        self._setup_blocks()

    def _setup_blocks(self):
        """The block path (structured.py) where the NumPy backend is used and the beam graph is a forest; the
        dense path otherwise (cycles among the beam elements, backend "torch")."""
        m = self.model
        jp, jc = m.joint_parent.numpy()[: m.n_joint], m.joint_child.numpy()[: m.n_joint]
        adr, nco = m.joint_coord_adr.numpy()[: m.n_joint], m.joint_ncoord.numpy()[: m.n_joint]
        self._groups = []
        for j in range(m.n_joint):
            grp = [("n", int(nd), slice(off, off + 6)) for nd, off in ((jp[j], 0), (jc[j], 6)) if nd >= 0]
            if adr[j] >= 0:
                grp.append(("q", int(adr[j]), slice(12, 12 + int(nco[j]))))
            self._groups.append(grp)
        bp = block_plan(m, self._groups, elimination_plan) if self.xp.name == "numpy" else None
        self.structured = bp is not None
        if not self.structured:
            self._dense_mats()
            return
        self._elem_node, plan, self._slots = bp
        self.alg = BlockAlgebra(self._elem_node, plan, m.n_node, m.n - 6 * m.n_node, m.n_jcoord)
        self.blk = [[block_array(getattr(self.ws, k).shape, getattr(self.ws, k).dtype, m.device) for k in BLOCK_NAMES]
                    for _ in range(3)]  # K, M, C
        pairs = [[i for k, i, _ in g if k == "n"] for g in self._groups]
        on_device = all(len(p) < 2 or p[0] == p[1] or (p[0], p[1]) in self._slots for p in pairs)
        self.dev_ops = DeviceBlockOps(m, self.ws, self._elem_node, plan, self._groups, self._slots,
                                      [self.blk[0], self.blk[2], self.blk[1]]) if on_device else None

    def set_structured(self, on: bool):
        """Switches between the block path and the dense reference path (tests compare them)."""
        if on and not hasattr(self, "alg"):
            raise InputError("the block path needs the NumPy backend and beam elements without cycles")
        self.structured = bool(on)
        self._graph = None
        self.invalidate()
        if not on:
            self._dense_mats()

    def _dense_mats(self):
        """The dense (B, n, n) M and C matrices of the dense path (allocated only there)."""
        m = self.model
        while len(self.mats) < 3:
            self.mats.append(wp.zeros((m.batch, m.n, m.n), dtype=wp.float64, device=m.device))

    def invalidate(self):
        """Marks the cached s M blocks stale (a new run or parameter values). With lumped inertia s M = s dR/dvdot
        is the constant node mass (kernels.nodes), so the block path assembles it once per run."""
        self._mass_valid = False

    def _mass_blocks(self):
        if self.structured and not self._mass_valid:
            self._assemble(self.model, 0.0, 0.0, self.coef.s, 0.0, self.coef.h, blk_out=self.blk[1])
            self._mass_valid = True

    def _load(self, rec):
        ws, st = self.ws, self.st
        for arr, name in ((ws.pose, "pose"), (ws.q, "q"), (ws.v, "v"), (ws.vdot, "vdot"), (ws.lam, "lam"),
                          (st.time, "time"), (st.joint_force, "joint_force"), (st.drive_target, "drive_target"),
                          (st.load_factor, "load_factor")):
            put(arr, rec[name])
        for f in ("tendon_tension", "strain_input"):
            if f in rec:
                put(getattr(st, f), rec[f])
        for (f, i, _), su in zip(self.inputs.linear_columns(), self.st_u):
            a = np.array(rec[f] if f in rec else getattr(st, f).numpy(), float)
            a[:, i] += 1.0  # the residual is linear in the input: G(u + e_i) - G(u) = dG/du_i
            put(getattr(su, f), a)
        if "xi" in rec:
            put(self.xi, rec["xi"])

    def _assemble(self, model, res, k, m, c, toff, mat_out=None, res_out=None, acc=0, state=None, blk_out=None):
        ws = self.ws
        assemble(model, ws, state or self.st, ws.pose, ws.identity_tan, ws.q, ws.v, ws.vdot, ws.lam, res, k, m, c,
                 time_offset=toff, acc_level=acc)
        if blk_out is not None:  # the block path: keep the blocks, no dense matrix
            for dst, name in zip(blk_out, BLOCK_NAMES):
                src = getattr(ws, name)
                wp.copy(getattr(dst, "storage", dst), getattr(src, "storage", src))
        elif mat_out is not None:
            wp.copy(mat_out, dense_matrix(model, ws))
        if res_out is not None:
            wp.copy(res_out, ws.resid)

    def _launch_step(self):
        """Every launch of `at` (replayed from a graph after the first call): K, M, C, the residuals, K_g, T, Ad."""
        m, c = self.model, self.coef
        s, h = c.s, c.h
        blk = self.blk if self.structured else [None] * 3
        self._assemble(m, s, s, 0.0, 0.0, h, self.mats[0], self.res[0], blk_out=blk[0])
        # with res = k = 0 the dynamic rows x velocity columns hold only s M (resp. s C, joint damping included):
        # the joint blocks (B, B^T, B_q) lie in the constraint rows and multiplier columns
        if not self.structured:  # the block path keeps s M from _mass_blocks
            self._assemble(m, 0.0, 0.0, s, 0.0, h, self.mats[1])
        self._assemble(m, 0.0, 0.0, 0.0, s, h, None if self.structured else self.mats[2], blk_out=blk[2])
        for k, mk in enumerate(self.params.shifted_models() if self.params is not None else []):
            self._assemble(mk, s, s, 0.0, 0.0, h, res_out=self.res[k + 1])
        for su, ru in zip(self.st_u, self.res_u):
            self._assemble(m, s, s, 0.0, 0.0, h, res_out=ru, state=su)
        if m.n_joint:
            launch_joint_stiffness(m, self.ws.pose, self.ws.q, self.ws.lam, self.st.time, h, self.st.drive_target,
                                   self.gk, self.bq)
        wp.launch(sk.node_step_maps, dim=(m.batch, m.n_node), inputs=[self.xi, wp.float64(1.0)],
                  outputs=[self.tan, self.ad], device=m.device)
        if self.structured and self.dev_ops is not None:
            self.dev_ops.launch_build(self.tan, self.gk, c.gamma_p, c.beta_p, s)

    def _run_launches(self):
        if not self.use_graphs:
            self._launch_step()
            return
        if self._graph is None:
            self._launch_step()  # eager first: allocations (dense matrix, plan) happen here
            with wp.ScopedCapture(device=wp.get_device(self.model.device)) as cap:
                self._launch_step()
            self._graph = cap.graph
        wp.capture_launch(self._graph)

    def _geometric(self):
        """K_g (B, n, nq) = s d(B^T lambda)/d(config) (backend array), bq (B, nj, 6, 3) and the raw local blocks
        (NumPy), after a launch."""
        m, xp = self.model, self.xp
        kg = xp.zeros((m.batch, m.n, m.nq))
        if not m.n_joint:
            return kg, np.zeros((m.batch, 0, 6, 3)), np.zeros((m.batch, 0, sk.NLOC, sk.NLOC))
        gk = xp.from_warp(self.gk)
        for j, (loc, glo) in enumerate(self._gk_maps):
            lo, gl = xp.index(loc), xp.index(glo)
            kg[:, gl[:, None], gl[None, :]] += self.coef.s * gk[:, j][:, lo[:, None], lo[None, :]]
        return kg, self.bq.numpy(), xp.to_numpy(gk)

    def at(self, rec) -> StepLinearization:
        """The step's Jacobians at a record of the converged step."""
        m, c, xp = self.model, self.coef, self.xp
        nq = m.nq
        self._load(rec)
        self._mass_blocks()
        self._run_launches()
        skip = self.skip if self.skip is not None and np.any(self.skip) else None
        if self.structured:
            if self.dev_ops is not None:
                self.dev_ops.skip = skip
            lin, bq, gk = self._block_linearization()
        else:
            a_k, a_m, a_c = (xp.from_warp(x) for x in self.mats)
            kg, bq, gk = self._geometric()
            e_cfg = a_k[:, :, :nq] + kg
            sm, sc = xp.zeros_like(e_cfg), xp.zeros_like(e_cfg)
            sm[:, :nq], sc[:, :nq] = a_m[:, :nq, :nq], a_c[:, :nq, :nq]
            lin = StepLinearization(c, m.n_node, nq, None, e_cfg, sc, sm, xp.from_warp(self.tan),
                                    xp.from_warp(self.ad), None, None, xp)
            lin.jw = self._iteration_matrix(lin, a_k)
            if skip is not None:  # a failed instance (Rollout on_failure="nan") solves with the identity
                lin.jw[xp.index(np.nonzero(skip)[0])] = xp.eye(m.n, int(skip.sum()))
        g_u = self.inputs.jacobian(c.s, gk, bq) if self.inputs.size else np.zeros((m.batch, m.n, 0))
        lin.g_u = xp.asarray(g_u)
        res = [xp.from_warp(r) for r in self.res]
        for (_, _, col), ru in zip(self.inputs.linear_columns(), self.res_u):
            lin.g_u[:, :, col] = xp.from_warp(ru) - res[0]
        lin.g_theta = xp.stack([r - res[0] for r in res[1:]], 2) if len(res) > 1 else xp.zeros((m.batch, m.n, 0))
        return lin

    def _block_linearization(self):
        """BlockStepLinearization of the launched step, bq and the joints' local K_g blocks (NumPy)."""
        m, c = self.model, self.coef
        nn, ne, nz = m.n_node, m.n_elem, self.alg.nz
        tan, ad = self.tan.numpy(), self.ad.numpy()
        if m.n_joint:
            gk, bq = self.gk.numpy(), self.bq.numpy()
        else:
            gk, bq = np.zeros((m.batch, 0, sk.NLOC, sk.NLOC)), np.zeros((m.batch, 0, 6, 3))
        if self.dev_ops is not None:
            self.dev_ops.new_step()
            return BlockStepLinearization(c, nn, m.nq, m.n, self.dev_ops, tan, ad), bq, gk
        kb, mb, cb = host_sets(self.blk, nn, ne, nz, len(self._elem_node) - ne)
        jb = iteration_blocks(kb, cb, mb, tan, float(c.gamma_p), float(c.beta_p), m.n_jcoord, self._elem_node)
        add_geometric(jb, self._groups, gk, c.s, tan, self._slots)
        eb = add_geometric(kb, self._groups, gk, c.s, slots=self._slots)
        ops = HostBlockOps(self.alg, dict(J=jb, E=eb, C=cb, M=mb))
        return BlockStepLinearization(c, nn, m.nq, m.n, ops, tan, ad), bq, gk

    def _iteration_matrix(self, lin, a_k):
        """J_w = [E Q, Bc]: (K + K_g) T blockwise + gamma' s C + beta' s M, then the multiplier columns."""
        m, c, xp = self.model, self.coef, self.xp
        b, n, nn, nq = m.batch, m.n, m.n_node, m.nq
        jw = xp.empty((b, n, n))
        ecn = xp.permute(lin.e_cfg[:, :, : 6 * nn].reshape(b, n, nn, 6), (0, 2, 1, 3))
        jw[:, :, : 6 * nn] = xp.permute(xp.matmul(ecn, lin.tan), (0, 2, 1, 3)).reshape(b, n, 6 * nn)
        jw[:, :, 6 * nn : nq] = lin.e_cfg[:, :, 6 * nn :]
        jw[:, :, :nq] += float(c.gamma_p) * lin.sc + float(c.beta_p) * lin.sm
        jw[:, :, nq:] = a_k[:, :, nq:]
        return jw

    def initial(self, rec):
        """Sensitivity of the consistent initial accelerations (GeneralizedAlpha.initialize, Sec. 5.2) to theta:
        returns (A0 (B, n, n), dR0/dtheta (B, n, P)); [dvdot0; dlam0] = -A0^{-1} dR0/dtheta, a0 = vdot0."""
        self._load(rec)
        m = self.model
        self._assemble(m, 1.0, 0.0, 1.0, 0.0, 0.0, self.mats[0], self.res[0], acc=1)
        for k, mk in enumerate(self.params.shifted_models() if self.params is not None else []):
            self._assemble(mk, 1.0, 0.0, 1.0, 0.0, 0.0, res_out=self.res[k + 1], acc=1)
        xp = self.xp
        res = [xp.from_warp(r) for r in self.res]
        g = xp.stack([r - res[0] for r in res[1:]], 2) if len(res) > 1 else xp.zeros((m.batch, m.n, 0))
        return xp.from_warp(self.mats[0]), g
