"""Step Jacobians kept in the block storage of the iteration matrix (docs/derivatives_adjoint.md §7): the exact
iteration matrix J_w = [E Q, Bc] and E = [K + K_g, s C, s M, 0] are applied and solved blockwise, by the structured
elimination over the beam forest (the plan of solver.elimination, the algebra of kernels.linear_solvers'
structured_solve) with many right-hand sides at once, and the transpose by the same elimination of the transposed
block set (diag^T, offd pairs swapped and transposed, cpl_col <-> cpl_row transposed, border^T).

The joints' geometric stiffness K_g couples the parent and child nodes of a joint, two nodes that no beam element
joins, so its node-node blocks outside the pattern are kept apart ("cross" blocks, J = J_s + sum_c E_r G_c E_y^T) and
solved by the Woodbury identity: [Z_r, Z_U] = J_s^{-1} [r, U], (I + W Z_U) c = W Z_r, x = Z_r - Z_U c (6 extra
right-hand sides per cross block, in the same elimination).

Arrays are NumPy, batch-first: diag (B, nn, 6, 6), offd (B, 2 ne, 6, 6), ccol (B, nn, 6, nz) (node rows x border
columns), crow (B, nn, nz, 6) (border rows x node columns), border (B, nz, nz)."""
from __future__ import annotations

import dataclasses

import numpy as np

BLOCK_NAMES = ("diag", "offd", "cpl_col", "cpl_row", "border")


def batch_first(arr) -> np.ndarray:
    """A Workspace block array (batch-last, solver.workspace.block_array) as a batch-first NumPy array."""
    if hasattr(arr, "storage"):  # CPU: stored batch-first, viewed transposed
        return arr.storage.numpy()
    return np.moveaxis(arr.numpy(), arr.ndim - 1, 0)


@dataclasses.dataclass
class Blocks:
    diag: np.ndarray
    offd: np.ndarray
    ccol: np.ndarray
    crow: np.ndarray
    border: np.ndarray
    cross: list = dataclasses.field(default_factory=list)  # (row node, col node, G (B, 6, 6))

    @staticmethod
    def from_workspace(arrays, nn, ne, nz, nv=0):
        """arrays: the five block arrays (BLOCK_NAMES) of an assembly; nv zero virtual elements appended."""
        d, o, cc, cr, bd = (batch_first(a) for a in arrays)
        offd = np.zeros((d.shape[0], 2 * (ne + nv), 6, 6))
        offd[:, : 2 * ne] = o[:, : 2 * ne]
        return Blocks(d[:, :nn].copy(), offd, np.transpose(cc[:, :, :nz], (0, 1, 3, 2)).copy(),
                      cr[:, :, :nz].copy(), bd[:, :nz, :nz].copy())

    def transposed(self) -> Blocks:
        o = np.swapaxes(self.offd, -1, -2)
        ot = np.empty_like(o)
        ot[:, 0::2], ot[:, 1::2] = o[:, 1::2], o[:, 0::2]
        return Blocks(np.swapaxes(self.diag, -1, -2), ot, np.swapaxes(self.crow, -1, -2),
                      np.swapaxes(self.ccol, -1, -2), np.swapaxes(self.border, -1, -2),
                      [(c, r, np.swapaxes(g, -1, -2)) for r, c, g in self.cross])


class BlockAlgebra:
    """Products and solves with block sets of one model (element nodes, elimination plan, sizes)."""

    def __init__(self, elem_node, plan, nn, nz, njc):
        self.ea, self.eb = elem_node[:, 0].astype(int), elem_node[:, 1].astype(int)
        self.plan, self.nn, self.nz, self.njc = plan, nn, nz, njc

    def matvec(self, a: Blocks, x, col_cfg=False, row_dyn=False):
        """A x for x (B, n, k); col_cfg keeps only the configuration columns (nodes, passive coordinates),
        row_dyn only the dynamic rows (nodes, passive coordinates)."""
        b, _, k = x.shape
        nn, nz, njc = self.nn, self.nz, self.njc
        xn = x[:, : 6 * nn].reshape(b, nn, 6, k)
        xz = x[:, 6 * nn :]
        if col_cfg and nz > njc:
            xz = xz.copy()
            xz[:, njc:] = 0.0
        yn = a.diag @ xn
        if len(self.ea):
            np.add.at(yn, (slice(None), self.ea), a.offd[:, 0::2] @ xn[:, self.eb])
            np.add.at(yn, (slice(None), self.eb), a.offd[:, 1::2] @ xn[:, self.ea])
        for r, c, g in a.cross:
            yn[:, r] += g @ xn[:, c]
        y = np.empty((b, 6 * nn + nz, k))
        if nz:
            yn += a.ccol @ xz[:, None]
            yz = np.einsum("bizc,bick->bzk", a.crow, xn) + a.border @ xz
            if row_dyn:
                yz[:, njc:] = 0.0
            y[:, 6 * nn :] = yz
        y[:, : 6 * nn] = yn.reshape(b, 6 * nn, k)
        return y

    def solve(self, a: Blocks, rhs):
        """x with A x = rhs (B, n, k); the cross blocks by the Woodbury identity."""
        if not a.cross:
            return self._eliminate(a, rhs)
        b, n, k = rhs.shape
        u = np.zeros((b, n, 6 * len(a.cross)))
        for c, (r, _, _) in enumerate(a.cross):
            u[:, 6 * r : 6 * r + 6, 6 * c : 6 * c + 6] = np.eye(6)
        z = self._eliminate(a, np.concatenate([rhs, u], axis=2))
        zr, zu = z[:, :, :k], z[:, :, k:]
        wz = np.concatenate([g @ z[:, 6 * cn : 6 * cn + 6] for _, cn, g in a.cross], axis=1)  # W [Z_r, Z_U]
        s = np.eye(6 * len(a.cross)) + wz[:, :, k:]
        return zr - zu @ np.linalg.solve(s, wz[:, :, :k])

    def _eliminate(self, a: Blocks, rhs):
        """Block elimination along the forest (leaves first), dense border, back substitution (as
        kernels.linear_solvers.structured_solve, with k right-hand sides)."""
        p = self.plan
        b, _, k = rhs.shape
        nn, nz = self.nn, self.nz
        dg, cc, cr, bd = a.diag.copy(), a.ccol.copy(), a.crow.copy(), a.border.copy()
        g = rhs[:, : 6 * nn].reshape(b, nn, 6, k).copy()
        gz = rhs[:, 6 * nn :].copy()
        lm, gm = [None] * nn, [None] * nn
        for i in p["order"]:
            par = p["parent"][i]
            ainv = np.linalg.inv(dg[:, i])
            g[:, i] = ainv @ g[:, i]
            gm[i] = ainv @ cc[:, i]
            if par >= 0:
                a_pi = a.offd[:, p["pi"][i]]
                lm[i] = ainv @ a.offd[:, p["ip"][i]]
                dg[:, par] -= a_pi @ lm[i]
                g[:, par] -= a_pi @ g[:, i]
                cc[:, par] -= a_pi @ gm[i]
                cr[:, par] -= cr[:, i] @ lm[i]
            bd -= cr[:, i] @ gm[i]
            gz -= cr[:, i] @ g[:, i]
        xz = np.linalg.solve(bd, gz) if nz else gz
        for i in reversed(p["order"]):
            par = p["parent"][i]
            if par >= 0:
                g[:, i] -= lm[i] @ g[:, par]
            g[:, i] -= gm[i] @ xz
        return np.concatenate([g.reshape(b, 6 * nn, k), xz], axis=1)


def iteration_blocks(kb: Blocks, cb: Blocks, mb: Blocks, tan, gamma_p, beta_p, njc, elem_node) -> Blocks:
    """J_w without K_g: K T on the node columns, + gamma' s C + beta' s M on the dynamic rows x configuration
    columns, K on the multiplier columns (tan (B, nn, 6, 6))."""
    ea, eb = elem_node[:, 0].astype(int), elem_node[:, 1].astype(int)
    vel = [(gamma_p, cb), (beta_p, mb)]
    diag = kb.diag @ tan + sum(f * x.diag for f, x in vel)
    offd = kb.offd.copy()
    if len(ea):
        offd[:, 0::2] = offd[:, 0::2] @ tan[:, eb]
        offd[:, 1::2] = offd[:, 1::2] @ tan[:, ea]
    offd += sum(f * x.offd for f, x in vel)
    ccol, crow, border = kb.ccol.copy(), kb.crow @ tan, kb.border.copy()
    for f, x in vel:
        ccol[:, :, :, :njc] += f * x.ccol[:, :, :, :njc]
        crow[:, :, :njc] += f * x.crow[:, :, :njc]
        border[:, :njc, :njc] += f * x.border[:, :njc, :njc]
    return Blocks(diag, offd, ccol, crow, border)


def add_geometric(jb: Blocks, groups, gk, s, tan=None, slots=None):
    """Adds s K_g (times T on the node columns when tan is given) of every joint: groups[j] = [(kind, index,
    local slice)] with kind "n" (node) or "q" (first border column of its passive coordinates); gk (B, nj, 15, 15).
    Node-node blocks of two different nodes go to the offd slot slots[(row node, col node)] (an element or a
    virtual element of the joint), else to jb.cross."""
    slots = slots or {}
    for j, grp in enumerate(groups):
        for rk, ri, rl in grp:
            for ck, ci, cl in grp:
                g = s * gk[:, j][:, rl][:, :, cl]
                if ck == "n" and tan is not None:
                    g = g @ tan[:, ci]
                nr, nc = g.shape[1], g.shape[2]
                if rk == "n" and ck == "n":
                    if ri == ci:
                        jb.diag[:, ri] += g
                    elif (ri, ci) in slots:
                        jb.offd[:, slots[(ri, ci)]] += g
                    else:
                        jb.cross.append((ri, ci, g))
                elif rk == "n":
                    jb.ccol[:, ri, :, ci : ci + nc] += g
                elif ck == "n":
                    jb.crow[:, ci, ri : ri + nr] += g
                else:
                    jb.border[:, ri : ri + nr, ci : ci + nc] += g
    return jb


class _PlanModel:
    """The fields of a Model that elimination_plan reads, with other beam elements (virtual ones added)."""

    def __init__(self, model, elem_node):
        self.n_node, self.n_elem, self.n_joint, self.n_jcoord = model.n_node, len(elem_node), model.n_joint, \
            model.n_jcoord
        self.joint_parent, self.joint_child = model.joint_parent, model.joint_child
        self.elem_node = _Host(np.asarray(elem_node, int).reshape(-1, 2))


class _Host:
    def __init__(self, a):
        self.a = a

    def numpy(self):
        return self.a


def block_plan(model, groups, plan_fn):
    """(elem_node with virtual elements (ne + nv, 2), plan, offd slots of the joints' node pairs) such that the
    joints' cross blocks are offd blocks of virtual elements and the elimination stays a forest; without virtual
    elements (Woodbury for the cross blocks) where they would close a cycle; None where the beams alone do."""
    en = model.elem_node.numpy()[: model.n_elem] if model.n_elem else np.zeros((0, 2), int)
    pairs = {}
    for e, (a, b) in enumerate(en):
        pairs[(int(a), int(b))], pairs[(int(b), int(a))] = 2 * e, 2 * e + 1
    virtual = []
    for grp in groups:
        nodes = [i for k, i, _ in grp if k == "n"]
        if len(nodes) == 2 and nodes[0] != nodes[1] and (nodes[0], nodes[1]) not in pairs:
            e = len(en) + len(virtual)
            pairs[(nodes[0], nodes[1])], pairs[(nodes[1], nodes[0])] = 2 * e, 2 * e + 1
            virtual.append(nodes)
    aug = np.concatenate([en, np.array(virtual, int).reshape(-1, 2)])
    plan = plan_fn(_PlanModel(model, aug))
    if plan is not None:
        return aug, _with_passive_columns(plan, model, groups), pairs
    plan = plan_fn(_PlanModel(model, en))
    if plan is None:
        return None
    real = {k: v for k, v in pairs.items() if v < 2 * len(en)}
    return en, _with_passive_columns(plan, model, groups), real


def _with_passive_columns(plan, model, groups):
    """The plan's border columns plus the passive coordinates of the joints on each node (K_g couples a node to
    them; the Newton matrix does not), with the fill of eliminated children."""
    cols = [set(int(c) for c in plan["cols"][i, : plan["ncols"][i]]) for i in range(model.n_node)]
    for grp in groups:
        qs = [range(i, i + sl.stop - sl.start) for k, i, sl in grp if k == "q"]
        for k, i, _ in grp:
            if k == "n":
                for q in qs:
                    cols[i].update(q)
    for i in plan["order"]:
        if plan["parent"][i] >= 0:
            cols[plan["parent"][i]] |= cols[i]
    width = max(1, max((len(c) for c in cols), default=1))
    arr = np.zeros((model.n_node, width), int)
    for i, c in enumerate(cols):
        arr[i, : len(c)] = sorted(c)
    return dict(plan, ncols=np.array([len(c) for c in cols]), cols=arr)
