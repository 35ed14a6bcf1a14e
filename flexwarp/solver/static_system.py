"""The static Newton system of the globalised solvers (formulation Sec. 14.3-14.6): assembly with the mixed (MIP)
tangent, the exact joint term and held rows, the dense matrix scattered again from the kept blocks for each solve
of one iterate (the load column of arc length), trial points of per-instance step lengths and the iterated
sectional forces. Every launch covers the whole batch under a per-instance active mask; one dense (B, n, n) matrix
as in the legacy solver."""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.contact import static_trial_ok
from flexwarp.kernels import linear_solvers, statics
from flexwarp.kernels.lie import vec6d
from flexwarp.model import Model, State
from flexwarp.solver.newton_system import assemble, dense_matrix
from flexwarp.solver.workspace import Workspace, block_array


class StaticSystem:
    """Newton system of a static solve at the configuration in `state` (or a trial configuration).

    mixed: the MIP Newton tangent (14.4): the geometric stiffness of each element uses its iterated sectional
    force instead of the one of the current strain (the residual is the usual one). The matrix also carries the
    multiplier forces' configuration derivative d(B^T lambda)/dx (14.7) that the shared assembly leaves out, so
    that Newton converges quadratically on loaded joints."""

    def __init__(self, model: Model, state: State, held: np.ndarray, mixed: bool = True):
        self.model, self.state = model, state
        b, n, dev = model.batch, model.n, model.device
        self.ws = ws = Workspace(model)
        ws.mat = wp.zeros((b, n, n), dtype=wp.float64, device=dev)
        self._at = None  # the configuration of the last assembly (pose, q, lam)
        self.held = wp.array(held if held.size else np.zeros(1, np.int32), dtype=int, device=dev)
        self.n_held = int(held.size)
        self.mixed = bool(mixed) and model.n_elem > 0
        held_mask = np.zeros(max(model.n_jcoord, 1), np.int32)
        held_mask[held] = 1
        self.coord_held = wp.array(held_mask, dtype=int, device=dev)
        self.stress = block_array((max(model.n_elem, 1), b), vec6d, dev)
        self.step = wp.zeros(b, dtype=wp.float64, device=dev)
        z = lambda *s: wp.zeros(s, dtype=wp.float64, device=dev)  # noqa: E731
        self.sol_r, self.sol_f, self.sol_bar, self.rows, self.resid = z(b, n), z(b, n), z(b, n), z(b, n), z(b, n)
        self.zeros_n = z(b, n)
        self.trial_pose = wp.zeros((b, model.n_node), dtype=wp.mat44d, device=dev)
        self.trial_q = z(b, max(model.n_jcoord, 1))
        self.trial_lam = z(b, max(model.nc, 1))
        self.assemblies = np.zeros(b, int)  # Newton assemblies (iteration matrices) of each instance, all counted
        has_contact = model.contact is not None and model.contact.n_npoint + model.contact.n_epoint > 0
        self.contact_ok = wp.zeros(b, dtype=int, device=dev) if has_contact else None

    # ---- masks and scalars ----
    def set_active(self, mask: np.ndarray):
        self.ws.active.assign(wp.array(mask.astype(np.int32), dtype=int, device=self.model.device))

    def set_step(self, alpha: np.ndarray):
        self.step.assign(wp.array(np.asarray(alpha, np.float64), dtype=wp.float64, device=self.model.device))

    def set_load(self, lam: np.ndarray):
        self.state.load_factor.assign(wp.array(np.asarray(lam, np.float64), dtype=wp.float64,
                                               device=self.model.device))

    # ---- assembly and solves ----
    def _assemble(self, pose, q, lam):
        m, ws, dev = self.model, self.ws, self.model.device
        assemble(m, ws, self.state, pose, ws.identity_tan, q, ws.zeros_nq, ws.zeros_nq, lam, 1.0, 1.0, 0.0, 0.0)
        if self.n_held:
            wp.launch(statics.hold_coordinates, dim=m.batch, inputs=[self.held, self.n_held, m.n_node, ws.nz,
                                                                     ws.active],
                      outputs=[ws.resid, ws.cpl_col, ws.cpl_row, ws.border], device=dev)

    def assemble_and_keep(self, mask: np.ndarray, trial: bool = False):
        """Residual (into self.resid) and iteration matrix at the state's configuration (or the trial point's);
        its matrix serves the solves of this mask that follow."""
        m, ws, s, dev = self.model, self.ws, self.state, self.model.device
        pose, q, lam = (self.trial_pose, self.trial_q, self.trial_lam) if trial else (s.pose, s.q, s.lam)
        self.set_active(mask)
        self.assemblies += mask
        self._assemble(pose, q, lam)
        if self.mixed:
            wp.launch(statics.mixed_geometric_stiffness, dim=(m.n_elem, m.batch),
                      inputs=[m.elem_node, m.elem_length, m.elem_d0, m.elem_stiffness, ws.active, pose, self.stress],
                      outputs=[ws.ediag, ws.offd], device=dev)
            wp.launch(statics.gather_slots, dim=(m.n_node, m.batch),
                      inputs=[ws.node_nslot, ws.node_slot, ws.active, ws.ediag], outputs=[ws.diag], device=dev)
        wp.copy(self.resid, ws.resid)
        self._at = (pose, q, lam)

    def _matrix(self):
        """The dense matrix of the last assembly into ws.mat (scattered again from the blocks, which the dense
        solve leaves intact) plus d(B^T lambda)/dx (14.7)."""
        m, ws, s, dev = self.model, self.ws, self.state, self.model.device
        dense_matrix(m, ws)
        if m.n_joint:
            pose, q, lam = self._at
            wp.launch(statics.joint_multiplier_stiffness, dim=(m.n_joint, m.batch),
                      inputs=[m.joint_parent, m.joint_child, m.joint_ncoord, m.joint_coord_adr, m.joint_drive,
                              m.joint_frame_parent, m.joint_frame_child, m.joint_axes, m.drive_params, m.n_node,
                              self.coord_held, ws.active, pose, q, lam, s.time, s.drive_target, wp.float64(1e-3)],
                      outputs=[ws.mat], device=dev)

    def matrix(self) -> np.ndarray:
        """The iteration matrix of the last assembly, (B, n, n) (rows of the active instances)."""
        self._matrix()
        return self.ws.mat.numpy().copy()

    def make_trial(self, mask: np.ndarray, alpha: np.ndarray, sol):
        """The trial point H exp(alpha dx), q + alpha dq, lambda + alpha dlambda of the instances in mask."""
        m, s = self.model, self.state
        self.set_active(mask)
        self.set_step(alpha)
        wp.launch(statics.static_trial, dim=m.batch,
                  inputs=[self.ws.active, sol, self.step, m.n_node, m.nq, s.pose, s.q, s.lam],
                  outputs=[self.trial_pose, self.trial_q, self.trial_lam], device=m.device)

    def trial_contact_ok(self, mask: np.ndarray) -> np.ndarray:
        """(B,) bool: the trial point of make_trial keeps every contact point of the instances in mask within its
        step bound (Sec. 13.6); all True (no launch) without contact."""
        if self.contact_ok is None:
            return np.ones(self.model.batch, bool)
        self.set_active(mask)
        static_trial_ok(self.model, self.ws.active, self.state.pose, self.trial_pose, self.contact_ok)
        return self.contact_ok.numpy() != 0

    def solve(self, resid, out) -> np.ndarray:
        """out = -S^-1 resid with the matrix of the last assembly, for the active instances; returns the singular
        mask."""
        m, ws = self.model, self.ws
        self._matrix()
        ws.status.zero_()
        wp.launch(linear_solvers.dense_solve, dim=m.batch, inputs=[ws.active, resid, ws.mat.transpose((1, 2, 0))],
                  outputs=[out, ws.status], device=m.device)
        return ws.status.numpy() != 0

    def load_column(self, mask: np.ndarray):
        """dr/d(load factor) at the state's configuration into self.rows (node rows; the others stay zero)."""
        m = self.model
        self.set_active(mask)
        if m.n_tendon_elem or m.n_moment_elem or m.n_strain_input:
            return self._input_load_column(mask)
        wp.launch(statics.load_rows, dim=(m.n_node, m.batch), inputs=[m.node_load, self.ws.active, self.state.pose],
                  outputs=[self.rows], device=m.device)

    def _input_load_column(self, mask: np.ndarray):
        """The load factor also scales tendon tensions, follower moments and rest strains (Sec. 11): the residual
        is affine in it at a fixed configuration, so dr/dlambda = r(lambda + 1) - r(lambda), both assembled in a
        workspace of their own (the kept blocks of self.ws serve the solves)."""
        m, s = self.model, self.state
        if getattr(self, "_ws_load", None) is None:
            self._ws_load = Workspace(m)
        ws = self._ws_load
        ws.active.assign(wp.array(mask.astype(np.int32), dtype=int, device=m.device))
        lam = s.load_factor.numpy().copy()
        out = []
        for shift in (1.0, 0.0):
            self.set_load(lam + shift)
            assemble(m, ws, s, s.pose, ws.identity_tan, s.q, ws.zeros_nq, ws.zeros_nq, s.lam, 1.0, 1.0, 0.0, 0.0)
            out.append(ws.resid.numpy()[:, : m.nq].copy())
        self.set_load(lam)
        rows = self.rows.numpy()
        rows[mask, : m.nq] = (out[0] - out[1])[mask]
        self.rows.assign(wp.array(rows, dtype=wp.float64, device=m.device))

    # ---- updates ----
    def update_stress(self, mask: np.ndarray, alpha: np.ndarray, sol):
        """Iterated sectional forces s = f(d) + alpha K P dx / L at the state's configuration (alpha = 0: f(d))."""
        m = self.model
        if not self.mixed:
            return
        self.set_active(mask)
        self.set_step(alpha)
        wp.launch(statics.element_stress, dim=(m.n_elem, m.batch),
                  inputs=[m.elem_node, m.elem_length, m.elem_d0, m.elem_stiffness, self.ws.active, self.state.pose,
                          sol, self.step], outputs=[self.stress], device=m.device)

    def apply(self, mask: np.ndarray, alpha: np.ndarray, sol):
        """state <- H exp(alpha dx), q + alpha dq, lambda + alpha dlambda for the instances in mask."""
        m, s = self.model, self.state
        self.set_active(mask)
        self.set_step(alpha)
        wp.launch(statics.static_trial, dim=m.batch,
                  inputs=[self.ws.active, sol, self.step, m.n_node, m.nq, s.pose, s.q, s.lam],
                  outputs=[s.pose, s.q, s.lam], device=m.device)

    def combine(self, mask: np.ndarray, dlam: np.ndarray, out):
        """out = sol_r + dlam sol_f (14.6) for the instances in mask."""
        m = self.model
        self.set_active(mask)
        self.set_step(dlam)
        wp.launch(statics.combine_increments, dim=(m.batch, m.n),
                  inputs=[self.ws.active, self.sol_r, self.sol_f, self.step], outputs=[out], device=m.device)

    # ---- saved configurations (restarts of failed steps) ----
    def snapshot(self) -> dict:
        s = self.state
        return {"pose": s.pose.numpy().copy(), "q": s.q.numpy().copy(), "lam": s.lam.numpy().copy(),
                "stress": None}

    def restore(self, snap: dict, mask: np.ndarray):
        """Puts back the saved configuration of the instances in mask."""
        if not mask.any():
            return
        s, dev = self.state, self.model.device
        for name, dtype in (("pose", wp.mat44d), ("q", wp.float64), ("lam", wp.float64)):
            arr = getattr(s, name)
            cur = arr.numpy().copy()
            cur[mask] = snap[name][mask]
            arr.assign(wp.array(cur, dtype=dtype, device=dev))
