"""Jacobians of one converged Lie-group generalized-alpha step (docs/derivatives_adjoint.md Sec. 1; Sonneville &
Bruls 2014, Sec. 3-4; formulation Sec. 5.2).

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

import numpy as np
import warp as wp

from flexwarp.builder import make_state
from flexwarp.errors import InputError
from flexwarp.kernels import step_derivatives as sk
from flexwarp.kernels.lie import mat66d
from flexwarp.solver.newton_system import assemble, dense_matrix
from flexwarp.solver.options import SolverOptions, alpha_coefficients
from flexwarp.solver.workspace import Workspace

GK_EPS = 1e-3  # step of the 4th-order central difference of the joint forces (truncation ~ eps^4)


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


def _bmm(a, x):
    return np.einsum("bij,bjk->bik", a, x)


def _bmtm(a, x):
    return np.einsum("bji,bjk->bik", a, x)


class StepLinearization:
    """The Jacobians of one converged step (see the module docstring), per instance, dense on the host.

    Attributes: jw (B, n, n) = dG/d(w, y); e_cfg (B, n, nq) = K + K_g; sc, sm (B, n, nq) = s C, s M;
    tan, ad (B, nn, 6, 6) = T_SE3(w_i), Ad_{exp(-w_i)}; g_u (B, n, nu); g_theta (B, n, P).
    Apply-methods act on stacks of columns (B, rows, k)."""

    def __init__(self, coef, nn, nq, jw, e_cfg, sc, sm, tan, ad, g_u, g_theta):
        self.coef, self.nn, self.nq = coef, nn, nq
        self.jw, self.e_cfg, self.sc, self.sm = jw, e_cfg, sc, sm
        self.tan, self.ad, self.g_u, self.g_theta = tan, ad, g_u, g_theta

    def _blocks(self, mats, x, transpose=False):
        b, _, k = x.shape
        xn = x[:, : 6 * self.nn].reshape(b, self.nn, 6, k)
        sub = "bnji,bnjk->bnik" if transpose else "bnij,bnjk->bnik"
        return np.einsum(sub, mats, xn).reshape(b, 6 * self.nn, k)

    def apply_p(self, x):
        """P dx (x: (B, nx, k))."""
        nq, v = self.nq, self.coef.vel
        out = np.empty_like(x)
        out[:, : 6 * self.nn] = self._blocks(self.ad, x)
        out[:, 6 * self.nn : nq] = x[:, 6 * self.nn : nq]
        parts = [x[:, nq * (i + 1) : nq * (i + 2)] for i in range(3)]
        for r in range(3):
            out[:, nq * (r + 1) : nq * (r + 2)] = sum(v[r, c] * parts[c] for c in range(3))
        return out

    def apply_p_t(self, m):
        """P^T mu."""
        nq, v = self.nq, self.coef.vel
        out = np.empty_like(m)
        out[:, : 6 * self.nn] = self._blocks(self.ad, m, transpose=True)
        out[:, 6 * self.nn : nq] = m[:, 6 * self.nn : nq]
        parts = [m[:, nq * (i + 1) : nq * (i + 2)] for i in range(3)]
        for c in range(3):
            out[:, nq * (c + 1) : nq * (c + 2)] = sum(v[r, c] * parts[r] for r in range(3))
        return out

    def apply_q(self, w):
        """Q dw (w: (B, nq, k)) -> (B, nx, k)."""
        nq = self.nq
        b, _, k = w.shape
        out = np.empty((b, 4 * nq, k))
        out[:, : 6 * self.nn] = self._blocks(self.tan, w)
        out[:, 6 * self.nn : nq] = w[:, 6 * self.nn : nq]
        for r in range(3):
            out[:, nq * (r + 1) : nq * (r + 2)] = self.coef.q_vel[r] * w
        return out

    def apply_q_t(self, m):
        """Q^T mu -> (B, nq, k)."""
        nq = self.nq
        out = np.empty((m.shape[0], nq, m.shape[2]))
        out[:, : 6 * self.nn] = self._blocks(self.tan, m, transpose=True)
        out[:, 6 * self.nn : nq] = m[:, 6 * self.nn : nq]
        for r in range(3):
            out += self.coef.q_vel[r] * m[:, nq * (r + 1) : nq * (r + 2)]
        return out

    def apply_e(self, x):
        """E dx_{n+1} -> (B, n, k)."""
        nq = self.nq
        return _bmm(self.e_cfg, x[:, :nq]) + _bmm(self.sc, x[:, nq : 2 * nq]) + _bmm(self.sm, x[:, 2 * nq : 3 * nq])

    def apply_e_t(self, nu):
        """E^T nu -> (B, nx, k)."""
        nq = self.nq
        out = np.zeros((nu.shape[0], 4 * nq, nu.shape[2]))
        out[:, :nq] = _bmtm(self.e_cfg, nu)
        out[:, nq : 2 * nq] = _bmtm(self.sc, nu)
        out[:, 2 * nq : 3 * nq] = _bmtm(self.sm, nu)
        return out

    def dense(self):
        """Dense (dG/dx_n (B, n, nx), P (B, nx, nx), Q (B, nx, nq)) for inspection and tests."""
        b, nx = self.jw.shape[0], 4 * self.nq
        eye = np.broadcast_to(np.eye(nx), (b, nx, nx))
        p = self.apply_p(eye.copy())
        q = self.apply_q(np.broadcast_to(np.eye(self.nq), (b, self.nq, self.nq)).copy())
        return self.apply_e(p), p, q


class StepJacobians:
    """Evaluates StepLinearization at a recorded converged step (on its own Workspace; the solver's is untouched).

    A record holds the state after the step (pose, q, v, vdot, lam), the time before it, xi = h Dq (B, nq) and the
    inputs used (joint_force, drive_target)."""

    def __init__(self, model, options: SolverOptions, params, inputs):
        if model.inertia != "lumped":
            raise InputError("derivatives support inertia 'lumped' (the consistent inertia's tangent leaves out "
                             "d(f_inertia)/dq and the consistent gravity's dQ/dd)")
        self.model, self.params, self.inputs = model, params, inputs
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
        self._gk_maps = self._joint_index_maps()

    def _joint_index_maps(self):
        """Per joint: (local rows, global rows, local cols, global cols) of its geometric-stiffness block."""
        m = self.model
        jp, jc = m.joint_parent.numpy()[: m.n_joint], m.joint_child.numpy()[: m.n_joint]
        adr, nco = m.joint_coord_adr.numpy()[: m.n_joint], m.joint_ncoord.numpy()[: m.n_joint]
        maps = []
        for j in range(m.n_joint):
            loc, glo = [], []
            for node, off in ((jp[j], 0), (jc[j], 6)):
                if node >= 0:
                    loc += list(range(off, off + 6))
                    glo += list(range(6 * node, 6 * node + 6))
            if adr[j] >= 0:  # passive: its coordinates are unknowns and have rows
                loc += list(range(12, 12 + nco[j]))
                glo += list(range(6 * m.n_node + adr[j], 6 * m.n_node + adr[j] + nco[j]))
            maps.append((np.array(loc, int), np.array(glo, int)))
        return maps

    def _load(self, rec, acc_level=False):
        ws, st, dev = self.ws, self.st, self.model.device
        for name, dtype in (("pose", wp.mat44d), ("q", wp.float64), ("v", wp.float64), ("vdot", wp.float64),
                            ("lam", wp.float64)):
            wp.copy(getattr(ws, name), wp.array(rec[name], dtype=dtype, device=dev))
        wp.copy(st.time, wp.array(rec["time"], dtype=wp.float64, device=dev))
        wp.copy(st.joint_force, wp.array(rec["joint_force"], dtype=wp.float64, device=dev))
        wp.copy(st.drive_target, wp.array(rec["drive_target"], dtype=wp.vec3d, device=dev))
        wp.copy(st.load_factor, wp.array(rec["load_factor"], dtype=wp.float64, device=dev))

    def _dense(self, model, res, k, m, c, toff, acc=0):
        ws = self.ws
        assemble(model, ws, self.st, ws.pose, ws.identity_tan, ws.q, ws.v, ws.vdot, ws.lam, res, k, m, c,
                 time_offset=toff, acc_level=acc)
        return dense_matrix(model, ws).numpy().copy(), ws.resid.numpy().copy()

    def _param_residuals(self, res0, scales, toff, acc=0):
        """dG/dtheta (B, n, P) = G(shifted_k) - G(current)."""
        if self.params is None or not self.params.count:
            return np.zeros(res0.shape + (0,))
        cols = []
        for mk in self.params.shifted_models():
            self._dense_resid(mk, scales, toff, acc)
            cols.append(self.ws.resid.numpy() - res0)
        return np.stack(cols, axis=2)

    def _dense_resid(self, model, scales, toff, acc):
        ws = self.ws
        assemble(model, ws, self.st, ws.pose, ws.identity_tan, ws.q, ws.v, ws.vdot, ws.lam, *scales,
                 time_offset=toff, acc_level=acc)

    def _geometric(self):
        """K_g (B, n, nq) = s d(B^T lambda)/d(config) and bq (B, nj, 6, 3) at the loaded state."""
        m, ws, st = self.model, self.ws, self.st
        b, n = m.batch, m.n
        kg = np.zeros((b, n, m.nq))
        if not m.n_joint:
            return kg, np.zeros((b, 0, 6, 3)), np.zeros((b, 0, sk.NLOC, sk.NLOC))
        wp.launch(sk.joint_geometric_stiffness, dim=(m.n_joint, b),
                  inputs=[m.joint_parent, m.joint_child, m.joint_ncoord, m.joint_coord_adr, m.joint_drive,
                          m.joint_frame_parent, m.joint_frame_child, m.joint_axes, m.drive_params, ws.pose, ws.q,
                          ws.lam, st.time, wp.float64(self.coef.h), st.drive_target, wp.float64(GK_EPS)],
                  outputs=[self.gk, self.bq], device=m.device)
        gk = self.gk.numpy()
        for j, (loc, glo) in enumerate(self._gk_maps):
            kg[:, glo[:, None], glo[None, :]] += self.coef.s * gk[:, j][:, loc[:, None], loc[None, :]]
        return kg, self.bq.numpy(), gk

    def at(self, rec) -> StepLinearization:
        """The step's Jacobians at a record of the converged step."""
        m, c = self.model, self.coef
        s, h, nq = c.s, c.h, m.nq
        self._load(rec)
        a_k, res0 = self._dense(m, s, s, 0.0, 0.0, h)
        a_0, _ = self._dense(m, s, 0.0, 0.0, 0.0, h)
        a_m, _ = self._dense(m, s, 0.0, s, 0.0, h)
        a_c, _ = self._dense(m, s, 0.0, 0.0, s, h)
        kg, bq, gk = self._geometric()
        e_cfg = a_k[:, :, :nq] + kg
        sm, sc = (a_m - a_0)[:, :, :nq], (a_c - a_0)[:, :, :nq]
        wp.launch(sk.node_step_maps, dim=(m.batch, m.n_node),
                  inputs=[wp.array(rec["xi"], dtype=wp.float64, device=m.device), wp.float64(1.0)],
                  outputs=[self.tan, self.ad], device=m.device)
        tan, ad = self.tan.numpy(), self.ad.numpy()
        lin = StepLinearization(c, m.n_node, nq, None, e_cfg, sc, sm, tan, ad, None, None)
        jw = np.empty((m.batch, m.n, m.n))
        jw[:, :, :nq] = lin.apply_e(lin.apply_q(np.broadcast_to(np.eye(nq), (m.batch, nq, nq)).copy()))
        jw[:, :, nq:] = a_k[:, :, nq:]
        lin.jw = jw
        lin.g_u = self.inputs.jacobian(s, gk, bq) if self.inputs.size else np.zeros((m.batch, m.n, 0))
        lin.g_theta = self._param_residuals(res0, (s, s, 0.0, 0.0), h)
        return lin

    def initial(self, rec):
        """Sensitivity of the consistent initial accelerations (GeneralizedAlpha.initialize, Sec. 5.2) to theta:
        returns (A0 (B, n, n), dR0/dtheta (B, n, P)); [dvdot0; dlam0] = -A0^{-1} dR0/dtheta, a0 = vdot0."""
        self._load(rec)
        a0, res0 = self._dense(self.model, 1.0, 0.0, 1.0, 0.0, 0.0, acc=1)
        return a0, self._param_residuals(res0, (1.0, 0.0, 1.0, 0.0), 0.0, acc=1)
