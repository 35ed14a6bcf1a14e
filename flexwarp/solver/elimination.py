"""Elimination plan of the structured linear solver: the leaves-first order of the node blocks along the beam
forest and the border columns each node's coupling blocks can fill (kernels.linear_solvers)."""
from __future__ import annotations

import numpy as np

from flexwarp.model import Model


def _forest_order(nn, en):
    """Children-before-parents order, parent node and connecting element of every node; None on a cycle."""
    adj = [[] for _ in range(nn)]
    for e, (a, b) in enumerate(en):
        adj[a].append((b, e))
        adj[b].append((a, e))
    order, parent, via = [], np.full(nn, -1), np.full(nn, -1)
    seen = np.zeros(nn, bool)
    for root in range(nn - 1, -1, -1):
        if seen[root]:
            continue
        stack, visit = [root], []
        seen[root] = True
        while stack:
            i = stack.pop()
            visit.append(i)
            for j, e in adj[i]:
                if e == via[i]:
                    continue
                if seen[j]:
                    return None  # cycle among beam elements
                seen[j] = True
                parent[j], via[j] = i, e
                stack.append(j)
        order.extend(reversed(visit))  # children before parents
    return order, parent, via


def _border_columns(model: Model, order, parent):
    """Border columns of each node: the multipliers of the joints on it, plus the fill from its eliminated
    children. Returns (ncols (nn,), cols (nn, width))."""
    nn = model.n_node
    cols = [set() for _ in range(nn)]
    jp, jc = model.joint_parent.numpy()[: model.n_joint], model.joint_child.numpy()[: model.n_joint]
    for j in range(model.n_joint):
        for n in (jp[j], jc[j]):
            if n >= 0:
                cols[n].update(model.n_jcoord + 6 * j + k for k in range(6))
    for i in order:
        if parent[i] >= 0:
            cols[parent[i]] |= cols[i]
    width = max(1, max(len(c) for c in cols))
    col_arr = np.zeros((nn, width), int)
    for i, c in enumerate(cols):
        col_arr[i, : len(c)] = sorted(c)
    return np.array([len(c) for c in cols]), col_arr


def elimination_plan(model: Model):
    """Leaves-first elimination order of the node blocks along the beam forest (None if the element graph has a
    cycle). Returns dict of int arrays: order, parent, ip, pi (offd indices of A_ip, A_pi), ncols/cols (the border
    columns each node's coupling blocks can fill)."""
    nn = model.n_node
    en = model.elem_node.numpy()[: model.n_elem] if model.n_elem else np.zeros((0, 2), int)
    forest = _forest_order(nn, en)
    if forest is None:
        return None
    order, parent, via = forest
    ip, pi = np.zeros(nn, int), np.zeros(nn, int)
    for i in range(nn):
        e = via[i]
        if e >= 0:
            a = en[e][0]
            ip[i], pi[i] = (2 * e, 2 * e + 1) if a == i else (2 * e + 1, 2 * e)
    ncols, cols = _border_columns(model, order, parent)
    return dict(order=np.array(order), parent=parent, ip=ip, pi=pi, ncols=ncols, cols=cols)
