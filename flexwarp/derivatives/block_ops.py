"""Products and solves with the step's block matrices J_w, E_cfg = K + K_g, s C, s M (docs/derivatives_adjoint.md
§7), behind one interface: `DeviceBlockOps` (Warp kernels on the model's device, kernels.block_jacobians and
kernels.block_solve; the matrices never leave the device, the vectors (B, n, k) cross once per product) where the
joints' node pairs can be virtual elements of the elimination forest, else `HostBlockOps` (NumPy, structured.py,
the cross blocks by Woodbury)."""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.derivatives.structured import BLOCK_NAMES, Blocks
from flexwarp.kernels import block_jacobians as bk
from flexwarp.kernels import block_solve as bs
from flexwarp.kernels.codes import Status
from flexwarp.kernels.lie import mat66d, vec6d
from flexwarp.solver.workspace import block_array


class HostBlockOps:
    """NumPy block sets of one step: names "J", "E", "C", "M"."""

    def __init__(self, alg, sets):
        self.alg, self.sets, self._t = alg, sets, {}

    def _get(self, name, transpose):
        if not transpose:
            return self.sets[name]
        if name not in self._t:
            self._t[name] = self.sets[name].transposed()
        return self._t[name]

    def matvec(self, terms):
        """sum of A x over terms (name, x (B, n, k), transpose, col_cfg, row_dyn)."""
        return sum(self.alg.matvec(self._get(nm, t), x, bool(c), bool(r)) for nm, x, t, c, r in terms)

    def solve(self, x, transpose=False, refine=0):
        """A^-1 x (A^-T x), with `refine` steps of iterative refinement."""
        a = self._get("J", transpose)
        sol = self.alg.solve(a, x)
        for _ in range(refine):
            sol = sol + self.alg.solve(a, x - self.alg.matvec(a, sol))
        return sol

    @property
    def cross(self):
        return self.sets["J"].cross


class DeviceBlockOps:
    """Device block arrays of J_w and E_cfg (built by kernels.block_jacobians.jw_blocks inside the step's graph)
    and the saved C, M blocks; products and multi-RHS structured solves by kernels."""

    skip = None  # (B,) bool: instances whose singular factor is not an error (set by StepJacobians.at)

    def __init__(self, model, ws, elem_node, plan, groups, slots, kcm):
        dev, b, nn = model.device, model.batch, model.n_node
        self.model, self.dev, self.nn, self.nz, self.njc = model, dev, nn, model.n - 6 * nn, model.n_jcoord
        self.n_aug = len(elem_node)
        self.elem_node = wp.array(np.asarray(elem_node, np.int32).reshape(-1, 2), dtype=int, device=dev)
        self.plan = {k: wp.array(np.asarray(v, np.int32), dtype=int, device=dev) for k, v in plan.items()}
        nj = max(model.n_joint, 1)
        ja, jb_, q0, nq = (np.full(nj, -1, np.int32) for _ in range(4))
        slot = np.zeros((nj, 2), np.int32)
        for j, grp in enumerate(groups):
            nodes = [(i, sl.start // 6) for k, i, sl in grp if k == "n"]
            for i, side in nodes:
                (ja if side == 0 else jb_)[j] = i
            for k, i, sl in grp:
                if k == "q":
                    q0[j], nq[j] = i, sl.stop - sl.start
            if ja[j] >= 0 and jb_[j] >= 0 and ja[j] != jb_[j]:
                slot[j] = slots[(ja[j], jb_[j])], slots[(jb_[j], ja[j])]
        self.joint = [wp.array(a, dtype=int, device=dev) for a in (ja, jb_, q0, nq)]
        self.joint_slot = wp.array(slot, dtype=int, device=dev)
        self.kcm = kcm  # saved K, C, M block arrays (BLOCK_NAMES order)
        shapes = [getattr(ws, k).shape for k in BLOCK_NAMES]
        shapes[1] = (max(2 * self.n_aug, 1), b)
        dtypes = [getattr(ws, k).dtype for k in BLOCK_NAMES]
        self.jset = [block_array(s, d, dev) for s, d in zip(shapes, dtypes)]
        self.eset = [block_array(s, d, dev) for s, d in zip(shapes, dtypes)]
        self._gv, self._fac, self._factored, self._bufs, self._cmds = {}, {}, set(), {}, {}

    def launch_build(self, tan, gk, gamma_p, beta_p, s):
        """J_w and E_cfg blocks from the saved K, C, M blocks (in the step's graph)."""
        m = self.model
        k, c, mm = self.kcm
        wp.launch(bk.jw_blocks, dim=m.batch,
                  inputs=[self.elem_node, self.nn, m.n_elem, self.n_aug, self.nz, self.njc, *self.joint,
                          self.joint_slot, m.n_joint, *k, *c, *mm, tan, gk, wp.float64(gamma_p), wp.float64(beta_p),
                          wp.float64(s)],
                  outputs=[*self.jset, *self.eset], device=self.dev)

    def _set(self, name):
        return {"J": self.jset, "E": self.eset, "C": self.kcm[1], "M": self.kcm[2]}[name]

    def matvec(self, terms):
        """sum of A x over terms (name, x (B, n, k), transpose, col_cfg, row_dyn)."""
        shape = terms[0][1].shape
        y = self._buffer("y", shape)
        y.zero_()
        for nm, x, t, c, r in terms:
            xa = self._upload(x)
            self._launch(("mv", nm, shape, t, c, r), lambda nm=nm, xa=xa, t=t, c=c, r=r: dict(
                kernel=bk.block_matvec, dim=(shape[0], shape[2]),
                inputs=[self.elem_node, self.nn, self.n_aug if nm in "JE" else self.model.n_elem, self.nz, self.njc,
                        int(t), int(c), int(r), *self._set(nm), xa], outputs=[y]))
        return y.numpy().copy()

    def _launch(self, key, spec):
        """Launches a kernel whose arguments are fixed arrays (buffers reused): packed once, then replayed."""
        cmd = self._cmds.get(key)
        if cmd is None:
            cmd = self._cmds[key] = wp.launch(**spec(), device=self.dev, record_cmd=True)
        cmd.launch()

    def _buffer(self, tag, shape):
        """A device array kept for reuse (vectors cross to and from the host through these)."""
        key = (tag, tuple(shape))
        if key not in self._bufs:
            self._bufs[key] = wp.zeros(shape, dtype=wp.float64, device=self.dev)
        return self._bufs[key]

    def _upload(self, x):
        xa = self._buffer("x", x.shape)
        put(xa, x)
        return xa

    def new_step(self):
        """The blocks were rebuilt: factors are stale."""
        self._factored = set()

    def _factors(self, t):
        if t not in self._fac:
            b, nn, zz, dev = self.model.batch, self.nn, max(self.nz, 1), self.dev
            self._fac[t] = [block_array((nn, b), mat66d, dev), block_array((nn, zz, b), vec6d, dev),
                            block_array((nn, zz, b), vec6d, dev), block_array((zz, zz, b), wp.float64, dev),
                            block_array((nn, b), mat66d, dev), block_array((nn, zz, b), vec6d, dev),
                            block_array((zz, b), int, dev), block_array((nn, b), mat66d, dev),
                            wp.zeros(b, dtype=int, device=dev)]
        f = self._fac[t]
        if t not in self._factored:
            p = self.plan
            self._launch(("factor", t), lambda: dict(
                kernel=bs.structured_factor, dim=self.model.batch,
                inputs=[p["order"], p["parent"], p["ip"], p["pi"], p["ncols"], p["cols"], self.nn, self.nz, int(t),
                        *self.jset], outputs=f))
            bad = f[8].numpy() != Status.OK
            if self.skip is not None:  # failed instances (Rollout on_failure="nan"): per thread, the others unaffected
                bad &= ~self.skip
            if np.any(bad):
                raise np.linalg.LinAlgError("singular step iteration matrix in the structured solve")
            self._factored.add(t)
        return f

    def solve(self, x, transpose=False, refine=0):
        """A^-1 x (A^-T x) for x (B, n, k): factored once per step and direction (structured_factor), then one
        thread per instance and right-hand side, with `refine` steps of iterative refinement (refined_solve)."""
        b, _, k = x.shape
        t = bool(transpose)
        f = self._factors(t)
        if k not in self._gv:
            self._gv[k] = block_array((self.nn, k, b), vec6d, self.dev)
        p = self.plan
        xa = self._upload(x)
        sol = self._buffer("sol", x.shape)
        self._launch(("solve", x.shape, t, refine), lambda: dict(
            kernel=bs.refined_solve, dim=(b, k),
            inputs=[p["order"], p["parent"], p["ncols"], p["cols"], self.elem_node, self.nn, self.n_aug, self.nz,
                    int(t), int(refine), f[0], f[2], f[3], f[4], f[5], f[6], f[7], f[8], *self.jset, xa, self._gv[k],
                    self._buffer("res", x.shape), self._buffer("dx", x.shape)], outputs=[sol]))
        return sol.numpy().copy()

    cross = ()


def put(arr, x):
    """arr[...] = x (NumPy) for a Warp array: through its NumPy view on the CPU (no temporary array), else a
    host-to-device copy."""
    x = np.asarray(x)
    if arr.device.is_cpu and arr.is_contiguous:
        view = arr.numpy()
        if view.size == x.size:
            np.copyto(view, x.reshape(view.shape))
            return
    arr.assign(np.ascontiguousarray(x))


def host_sets(blk, nn, ne, nz, nv):
    """Blocks (NumPy) of the saved K, M, C block arrays."""
    return [Blocks.from_workspace(arrs, nn, ne, nz, nv) for arrs in blk]
