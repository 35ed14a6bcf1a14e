"""The joints' geometric stiffness d(B^T lambda)/dx in the global unknowns (formulation Sec. 4.2, 14.7): one launch
of kernels.joint_stiffness per joint and instance (local 15 x 15 blocks), scattered by index maps. The step
Jacobians, the static sensitivities and linearize all take it from here."""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.kernels import step_derivatives as sk
from flexwarp.model import Model

GK_EPS = 1e-3  # step of the 4th-order central difference of the joint forces (truncation ~ eps^4)


def joint_index_maps(model: Model) -> list:
    """Per joint: (local indices, global unknown indices) of its geometric-stiffness block: its two nodes (absent
    for the ground) and, for a passive joint, its coordinates."""
    m = model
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


def launch_joint_stiffness(model: Model, pose, q, lam, time, time_offset: float, drive_target, gk_out, bq_out,
                           eps: float = GK_EPS):
    """gk_out (B, nj, 15, 15) = local d(f_A, f_B, f_q)/d(d_A, d_B, dq), bq_out (B, nj, 6, 3) = dPhi/dq."""
    m = model
    wp.launch(sk.joint_geometric_stiffness, dim=(m.n_joint, m.batch),
              inputs=[m.joint_parent, m.joint_child, m.joint_ncoord, m.joint_coord_adr, m.joint_drive,
                      m.joint_frame_parent, m.joint_frame_child, m.joint_axes, m.drive_params, pose, q, lam, time,
                      wp.float64(time_offset), drive_target, wp.float64(eps)],
              outputs=[gk_out, bq_out], device=m.device)


def add_joint_stiffness(mat: np.ndarray, gk: np.ndarray, maps: list, scale: float = 1.0):
    """mat[:, glo, glo] += scale * gk[:, j][loc, loc] for every joint j (in place; mat (B, >= nq, >= nq))."""
    for j, (loc, glo) in enumerate(maps):
        mat[:, glo[:, None], glo[None, :]] += scale * gk[:, j][:, loc[:, None], loc[None, :]]
    return mat


def joint_stiffness(model: Model, pose, q, lam, time, drive_target) -> np.ndarray:
    """d(B^T lambda)/dx (B, nq, nq) at the given configuration and multipliers (NumPy)."""
    m = model
    gk = wp.zeros((m.batch, max(m.n_joint, 1), sk.NLOC, sk.NLOC), dtype=wp.float64, device=m.device)
    bq = wp.zeros((m.batch, max(m.n_joint, 1), 6, 3), dtype=wp.float64, device=m.device)
    out = np.zeros((m.batch, m.nq, m.nq))
    if m.n_joint:
        launch_joint_stiffness(m, pose, q, lam, time, 0.0, drive_target, gk, bq)
        add_joint_stiffness(out, gk.numpy(), joint_index_maps(m))
    return out
