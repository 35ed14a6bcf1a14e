"""Scratch arrays of the Newton loop (kept out of State, allocated once) and the batch-last block arrays of the
iteration matrix (storage described in flexwarp.kernels)."""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.kernels.lie import mat66d, vec6d
from flexwarp.model import Model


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
    """Zeroes an array or a block_array view (through its contiguous storage)."""
    getattr(arr, "storage", arr).zero_()


def node_slots(model: Model):
    """Element slots of each node ([2e] = node A of element e, [2e + 1] = node B): (counts (nn,), slots (nn, w))."""
    en = model.elem_node.numpy()[: model.n_elem]
    slots = [[] for _ in range(model.n_node)]
    for e, (na, nb) in enumerate(en):
        slots[na].append(2 * e)
        slots[nb].append(2 * e + 1)
    width = max([1] + [len(s) for s in slots])
    sl = np.zeros((model.n_node, width), np.int32)
    for i, s in enumerate(slots):
        sl[i, : len(s)] = s
    return np.array([len(s) for s in slots], np.int32), sl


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
        # block storage, indexed batch-last (see flexwarp.kernels)
        self.diag = block_array((model.n_node, b), mat66d, dev)
        self.offd = block_array((max(2 * model.n_elem, 1), b), mat66d, dev)
        self.ediag = block_array((max(2 * model.n_elem, 1), b), mat66d, dev)
        self.eres = block_array((max(2 * model.n_elem, 1), b), vec6d, dev)
        nslot, slot = node_slots(model)
        self.node_nslot = wp.array(nslot, dtype=int, device=dev)
        self.node_slot = wp.array(slot, dtype=int, device=dev)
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
        # kernel choices of the Newton loop (issue 16; GeneralizedAlpha sets them from SolverOptions and the device)
        self.element_kernel = "default"  # newton_system.ELEMENT_KERNELS
        self.auto_structured = "auto"  # the structured solve linear_solver "auto" takes ("auto" or a variant)
        self.inertia_tangent = "exact"  # newton_system.INERTIA_KERNELS
        self.inertia_cache = None  # (4 n_elem, B) 6x6 blocks of the "mass_gyro" tangent, allocated on first use
