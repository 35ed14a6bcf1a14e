"""Node velocities consistent with the initial rates of passive joint coordinates (issue 17).

At the initial configuration Phi = 0 and X = C_A^-1 H_A^-1 H_B C_B = exp(A q0); the velocity-level constraint
dPhi/dt = 0 (formulation Sec. 4.2) reads

    Ad_{C_B^-1} v_B - Ad_{X^-1} Ad_{C_A^-1} v_A = T(A q0) A qdot,

with v the body-frame node twists [u; w] and T(x) = sum_k (-ad_x)^k / (k + 1)! the body-frame tangent of the SE(3)
exponential. For each passive joint with a non-zero rate, the child's twist is corrected to satisfy it and the same
correction, as a rigid velocity field, is given to every node on the child's side of the joint (the nodes reached
from the child through elements and other joints without passing this joint). The corrections superpose, so any
tree of joints built from rest gets velocities consistent with every joint (the order of the joints does not
matter). A joint whose child side reaches back to its parent (a closed loop) is refused.
"""
from __future__ import annotations

import math

import numpy as np

from flexwarp import se3np
from flexwarp.errors import InputError


def adjoint(h: np.ndarray) -> np.ndarray:
    """Ad_H in [u; w] order: [[R, p^ R], [0, R]]."""
    r, p = h[:3, :3], h[:3, 3]
    ad = np.zeros((6, 6))
    ad[:3, :3] = r
    ad[:3, 3:] = se3np.skew(p) @ r
    ad[3:, 3:] = r
    return ad


def small_adjoint(x: np.ndarray) -> np.ndarray:
    """ad_x in [u; w] order: [[w^, u^], [0, w^]]."""
    ad = np.zeros((6, 6))
    ad[:3, :3] = se3np.skew(x[3:])
    ad[:3, 3:] = se3np.skew(x[:3])
    ad[3:, 3:] = se3np.skew(x[3:])
    return ad


def body_tangent(x: np.ndarray, terms: int = 40) -> np.ndarray:
    """T(x) = sum_k (-ad_x)^k / (k + 1)!: exp(x)^-1 d exp(x) = T(x) dx (the series converges for every x)."""
    ad = -small_adjoint(np.asarray(x, dtype=np.float64))
    out, term = np.eye(6), np.eye(6)
    for k in range(1, terms):
        term = term @ ad
        out = out + term / math.factorial(k + 1)
    return out


def _child_side(builder, j: int) -> set:
    """Nodes reached from joint j's child without passing joint j; -1 (the ground) if reached."""
    adj = {}
    for e in builder.elements:
        a, b = e.nodes
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    for k, jt in enumerate(builder.joints):
        if k != j:
            adj.setdefault(jt.parent, []).append(jt.child)
            adj.setdefault(jt.child, []).append(jt.parent)
    start = builder.joints[j].child
    seen, stack = {start}, [start]
    while stack:
        for n in adj.get(stack.pop(), []):
            if n not in seen:
                seen.add(n)
                stack.append(n)
    return seen


def consistent_velocities(builder, passive) -> list:
    """Node twists of `builder` (its node_vel plus the corrections above) for the joints whose index is in
    `passive` (passive joints with coordinates)."""
    vel = [np.array(v, dtype=np.float64) for v in builder.node_vel]
    pose = builder.node_pose
    for j in passive:
        jt = builder.joints[j]
        k = jt.ncoord
        qd = jt.qd0[:k]
        if not np.any(qd):
            continue
        side = _child_side(builder, j)
        if jt.parent in side:
            raise InputError(f"joint {jt.name!r}: an initial rate needs the child side free of the parent (the "
                             "joint closes a loop); give node velocities instead")
        ha = np.eye(4) if jt.parent < 0 else pose[jt.parent]
        va = np.zeros(6) if jt.parent < 0 else vel[jt.parent]
        x = se3np.inv(jt.ca) @ se3np.inv(ha) @ pose[jt.child] @ jt.cb
        aq = jt.axes[:, :k] @ jt.q0[:k]
        rel = adjoint(se3np.inv(x)) @ adjoint(se3np.inv(jt.ca)) @ va + body_tangent(aq) @ jt.axes[:, :k] @ qd
        dv = adjoint(jt.cb) @ rel - vel[jt.child]
        spatial = adjoint(pose[jt.child]) @ dv
        for n in side:
            vel[n] = vel[n] + adjoint(se3np.inv(pose[n])) @ spatial
    return vel
