"""Whole-mechanism checks of a loaded scene: every body attached, every group reaching ground (or a free body),
and a full-row-rank constraint Jacobian at the initial configuration (no over-constrained loop, formulation
Sec. 4.3)."""
from __future__ import annotations

import numpy as np

from flexwarp.io.locate import Context, Where


def check_attached(sc):
    """A body that no joint names and no beam starts or ends at is an error (unless free = true)."""
    for nm, r in sc.refs.items():
        if r[0] == "body" and r[1] not in sc.attached and r[1] not in sc.free_nodes:
            raise sc.ctx.fail(sc.owner_where.get(nm), f"body {nm!r} is attached to nothing: no [[joint]] names it and "
                                                      "no beam starts or ends at it; expected a joint (or free = true "
                                                      "for a free-flying body)")


def _groups(b):
    """Union-find root of every node over beam elements and joints; index len(nodes) is ground."""
    nn = len(b.node_pose)
    parent = list(range(nn + 1))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for e in b.elements:
        a, c = e.nodes
        parent[find(a)] = find(c)
    for j in b.joints:
        parent[find(nn if j.parent < 0 else j.parent)] = find(j.child)
    return find


def _ref_nodes(r):
    return [r[1]] if r[0] in ("body", "node") else (r[1].nodes if r[0] == "beam" else [])


def check_grounded(sc):
    """Every node must reach ground (or a free body) through beam elements and joints."""
    find = _groups(sc.b)
    held = {find(len(sc.b.node_pose))} | {find(n) for n in sc.free_nodes}
    for nm, r in sc.refs.items():
        nodes = _ref_nodes(r)
        if nodes and find(nodes[0]) not in held:
            group = sorted(k for k, rr in sc.refs.items() if rr[0] != "ground" and find(_ref_nodes(rr)[0]) ==
                           find(nodes[0]))
            kind = "body" if r[0] in ("body", "node") else "beam"
            raise sc.ctx.fail(sc.owner_where.get(nm), f"{kind} {nm!r} is attached to nothing that reaches ground (its "
                                                      f"group: {', '.join(group)}); expected a chain of joints to "
                                                      "'ground' (or free = true on a body of the group)")


def constraint_jacobian(builder, reduced=False):
    """B = dPhi/d(nodes, passive coordinates) (nc x nq) at the builder's initial configuration, from the assembled
    iteration-matrix blocks of a one-instance model on the CPU. reduced: only the columns of nodes that joints
    touch and of the joint coordinates (the others are zero), returned as (B_reduced, column indices)."""
    from flexwarp.solver import Workspace, assemble

    model, state = builder.finalize(batch=1, device="cpu")
    ws = Workspace(model)
    ws.active.fill_(1)
    assemble(model, ws, state, state.pose, ws.identity_tan, state.q, state.v, state.vdot, state.lam, 1.0, 1.0, 0.0, 0.0)
    nn, njc, nj = model.n_node, model.n_jcoord, model.n_joint
    cpl_row = ws.cpl_row.numpy()  # (nn, nz, 1, 6): row k of B_node for border row njc + 6 j + k
    border = ws.border.numpy()  # (nz, nz, 1)
    jp = [j.parent for j in builder.joints]
    jc = [j.child for j in builder.joints]
    used = sorted({n for n in jp + jc if n >= 0}) if reduced else list(range(nn))
    slot = {n: i for i, n in enumerate(used)}
    bmat = np.zeros((6 * nj, 6 * len(used) + njc))
    for j in range(nj):
        rows = slice(6 * j, 6 * j + 6)
        for n in (jp[j], jc[j]):
            if n >= 0:
                bmat[rows, 6 * slot[n] : 6 * slot[n] + 6] = cpl_row[n, njc + 6 * j : njc + 6 * j + 6, 0]
        if njc:
            bmat[rows, 6 * len(used) :] = border[njc + 6 * j : njc + 6 * j + 6, :njc, 0]
    if not reduced:
        return bmat
    cols = np.concatenate([np.arange(6 * n, 6 * n + 6) for n in used] + [6 * nn + np.arange(njc)]).astype(int)
    return bmat, cols


def check_constraints(builder, ctx=None, rtol=1e-9):
    """Rejects an over-constrained mechanism: the constraint Jacobian B must have full row rank at the initial
    configuration (else the iteration matrix is singular). The message names the joints in the redundancy
    (those with a non-zero weight in a left null vector of B)."""
    if not builder.joints:
        return
    ctx = ctx or Context()
    bmat, _ = constraint_jacobian(builder, reduced=True)
    if not np.all(np.isfinite(bmat)):
        raise ctx.fail(Where("joint"), "constraint Jacobian is not finite at the initial configuration")
    u, s, _ = np.linalg.svd(bmat, full_matrices=True)
    smax = s.max() if s.size else 0.0
    rank = int(np.sum(s > rtol * max(smax, 1e-300)))
    nc = bmat.shape[0]
    if rank == nc:
        return
    null = u[:, rank:]
    labels = getattr(getattr(builder, "scene_info", None), "joint_where", [])
    involved = []
    for j in range(nc // 6):
        if np.linalg.norm(null[6 * j : 6 * j + 6]) > 1e-6:
            involved.append(labels[j] if j < len(labels) else f"joint {builder.joints[j].name!r}")
    raise ctx.fail(None, f"over-constrained: the constraint Jacobian at the initial configuration has rank {rank} < "
                         f"{nc} rows ({nc - rank} redundant constraint(s)) among {', '.join(involved)}; expected "
                         "independent joints (e.g. make a link of the loop flexible, or replace a revolute joint of a "
                         "closed loop by a spherical or cylindrical one)")
