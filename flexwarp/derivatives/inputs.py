"""Per-step inputs of a differentiated rollout (docs/derivatives_adjoint.md §2): applied forces on passive joint
coordinates (State.joint_force), position targets of coordinates driven by kind "target" (State.drive_target q),
tendon tensions (State.tendon_tension) and rest-strain inputs (State.strain_input; flexwarp.actuation).

u_n (B, nu) = (joint forces of `forces`, targets of `targets`, tensions of `tendons`, inputs of `strains`) holds
during step n -> n+1 (the residual at t_{n+1}). The residual is linear in tensions and rest-strain inputs: their
columns of dG/du are residual differences (step_jacobians.py), the others are written here.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.kernels.codes import DriveKind


class InputMap:
    """Which state arrays the input vector u drives.

    forces: passive-coordinate indices (into State.joint_force) or "all" (default) or None.
    targets: (joint, coordinate) pairs of joints driven by kind "target", or "all" (default) or None.
    """

    def __init__(self, model, forces="all", targets="all", tendons="all", strains="all"):
        drv = model.joint_drive.numpy()[: model.n_joint]
        nco = model.joint_ncoord.numpy()[: model.n_joint]
        if forces == "all":
            forces = list(range(model.n_jcoord))
        self.forces = np.asarray(forces if forces is not None else [], int)
        if np.any((self.forces < 0) | (self.forces >= model.n_jcoord)):
            raise InputError(f"input forces: passive coordinate indices must be in [0, {model.n_jcoord}), got "
                             f"{self.forces.tolist()}")
        tgt_all = [(j, c) for j in range(model.n_joint) if drv[j] == DriveKind.TARGET for c in range(nco[j])]
        if targets == "all":
            targets = tgt_all
        self.targets = [tuple(t) for t in (targets or [])]
        for t in self.targets:
            if t not in tgt_all:
                raise InputError(f"input targets: {t} is not a coordinate of a joint driven by kind 'target'")
        self.tendons = self._indices("tendons", tendons, getattr(model, "n_tendon", 0))
        self.strains = self._indices("strains", strains, getattr(model, "n_strain_input", 0))
        self.model = model
        self.size = len(self.forces) + len(self.targets) + len(self.tendons) + len(self.strains)

    @staticmethod
    def _indices(what, sel, count):
        idx = np.arange(count) if sel == "all" else np.asarray(sel if sel is not None else [], int)
        if np.any((idx < 0) | (idx >= count)):
            raise InputError(f"input {what}: indices must be in [0, {count}), got {idx.tolist()}")
        return idx

    def linear_columns(self):
        """(state field, index, column of u) of the inputs the residual is linear in (tendons, strain inputs)."""
        c0 = len(self.forces) + len(self.targets)
        cols = [("tendon_tension", int(i), c0 + k) for k, i in enumerate(self.tendons)]
        c1 = c0 + len(self.tendons)
        return cols + [("strain_input", int(i), c1 + k) for k, i in enumerate(self.strains)]

    def apply(self, state, u, base_force, base_target, base=None):
        """Writes u (B, nu) into state.joint_force and state.drive_target (starting from the base arrays), and the
        tendon / strain columns into state.tendon_tension / strain_input (starting from base[field])."""
        jf = base_force.copy()
        dt = base_target.copy()
        nf = len(self.forces)
        if nf:
            jf[:, self.forces] = u[:, :nf]
        for k, (j, c) in enumerate(self.targets):
            dt[:, 3 * j + c, 0] = u[:, nf + k]
        dev = self.model.device
        if nf:
            state.joint_force.assign(wp.array(jf, dtype=wp.float64, device=dev))
        if self.targets:
            state.drive_target.assign(wp.array(dt, dtype=wp.vec3d, device=dev))
        lin = self.linear_columns()
        for field in ("tendon_tension", "strain_input"):
            cols = [(i, c) for f, i, c in lin if f == field]
            if cols:
                arr = (base[field] if base is not None else getattr(state, field).numpy()).copy()
                for i, c in cols:
                    arr[:, i] = u[:, c]
                getattr(state, field).assign(wp.array(arr, dtype=wp.float64, device=dev))

    def current(self, state) -> np.ndarray:
        """u (B, nu) read back from a state."""
        jf = state.joint_force.numpy()
        dt = state.drive_target.numpy()
        cols = [jf[:, self.forces]] + [dt[:, 3 * j + c, 0:1] for j, c in self.targets]
        cols += [getattr(state, f).numpy()[:, i : i + 1] for f, i, _ in self.linear_columns()]
        return np.concatenate(cols, axis=1) if self.size else np.zeros((jf.shape[0], 0))

    def jacobian(self, s, gk, bq) -> np.ndarray:
        """dG/du (B, n, nu) of the scaled step residual: -s on the passive rows (joint force); for a target, the
        constraint rows' B_q column and the dynamic rows' s d(B^T lam)/dq (from the geometric-stiffness kernel's
        local dq columns gk[:, j, :, 12 + c])."""
        m = self.model
        b = gk.shape[0] if gk is not None else 1
        out = np.zeros((b, m.n, self.size))
        nn6 = 6 * m.n_node
        for k, i in enumerate(self.forces):
            out[:, nn6 + i, k] = -s
        jp = m.joint_parent.numpy()[: m.n_joint]
        jc = m.joint_child.numpy()[: m.n_joint]
        nf = len(self.forces)
        for k, (j, c) in enumerate(self.targets):
            col = nf + k
            out[:, m.nq + 6 * j : m.nq + 6 * j + 6, col] = bq[:, j, :, c]
            if jp[j] >= 0:
                out[:, 6 * jp[j] : 6 * jp[j] + 6, col] += s * gk[:, j, 0:6, 12 + c]
            if jc[j] >= 0:
                out[:, 6 * jc[j] : 6 * jc[j] + 6, col] += s * gk[:, j, 6:12, 12 + c]
        return out
