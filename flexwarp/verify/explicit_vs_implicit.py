"""Stability experiment 1: symplectic (semi-implicit) Euler on the flexible arm's assembled forces and mass matrix
(constraints at acceleration level) against the implicit Lie-group generalized-alpha on the same arm."""
from __future__ import annotations

import math

import numpy as np

from flexwarp import se3np
from flexwarp.scenes import tip_positions, two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions
from flexwarp.verify.assembled import Assembled


def explicit_euler(model_name="FF", elements=1, h=1e-4, t_end=0.02, inertia="lumped", bound=10.0, device="cpu"):
    """Semi-implicit Euler: v_{n+1} = v_n + h vdot(q_n, v_n, t_n); H_{n+1} = H_n exp(h v_{n+1}) (right-trivialised,
    like flexwarp's nodes); joint coordinates q += h qdot. Constraints enter at acceleration level. Diverged when
    the state becomes non-finite or the tip leaves a ball of radius `bound` m."""
    b, hd = two_link(model=model_name, elements=elements, inertia=inertia)
    model, state = b.finalize(device=device)
    asm = Assembled(model, state)
    pose = state.pose.numpy()[0].copy()
    q = state.q.numpy()[0].copy()
    v = state.v.numpy()[0].copy()
    n = int(round(t_end / h))
    nn, njc = model.n_node, model.n_jcoord
    ts, tips = [0.0], [tip_positions(state, hd)[0]]
    for k in range(n):
        vdot, _ = asm.accelerations(pose, q, v, k * h)
        v = v + h * vdot
        for i in range(nn):
            pose[i] = pose[i] @ se3np.exp(h * v[6 * i : 6 * i + 6])
        q[:njc] += h * v[6 * nn :]
        tip = pose[hd.tip_node][:3, 3] + pose[hd.tip_node][:3, :3] @ hd.tip_offset
        ts.append((k + 1) * h)
        tips.append(tip)
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(tip))) or np.linalg.norm(tip) > bound:
            return dict(diverged=True, t_fail=(k + 1) * h, t=np.array(ts), tip=np.array(tips))
    return dict(diverged=False, t_fail=None, t=np.array(ts), tip=np.array(tips))


def implicit_run(model_name="FF", elements=1, h=1e-2, t_end=1.0, rho_inf=0.5, inertia="lumped", every=1,
                 device="cpu"):
    b, hd = two_link(model=model_name, elements=elements, inertia=inertia)
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    n = int(round(t_end / h))
    ts, tips = [0.0], [tip_positions(state, hd)[0]]
    for k in range(n):
        sim.step(state)
        if state.status.numpy()[0]:
            return dict(ok=False, t_fail=(k + 1) * h, t=np.array(ts), tip=np.array(tips))
        if (k + 1) % every == 0:
            ts.append((k + 1) * h)
            tips.append(tip_positions(state, hd)[0])
    return dict(ok=True, t_fail=None, t=np.array(ts), tip=np.array(tips))


def highest_frequency(model_name="FF", elements=1, inertia="lumped", device="cpu"):
    """Largest natural frequency [rad/s] of the arm linearised at rest, on the null space of the constraint
    Jacobian: eig(N^T K N, N^T M N). The explicit (leapfrog-type) limit is h < 2 / omega_max."""
    from scipy.linalg import eig, null_space

    b, _ = two_link(model=model_name, elements=elements, inertia=inertia)
    model, state = b.finalize(device=device)
    asm = Assembled(model, state)
    pose, q, v = state.pose.numpy()[0], state.q.numpy()[0], np.zeros(model.nq)
    _, k = asm.eval(pose, q, v, 0.0, (1.0, 1.0, 0.0, 0.0))
    _, mm = asm.eval(pose, q, v, 0.0, (1.0, 0.0, 1.0, 0.0))
    nq = model.nq
    bmat = k[nq:, :nq]
    n = null_space(bmat)
    kr, mr = n.T @ k[:nq, :nq] @ n, n.T @ mm[:nq, :nq] @ n
    w2 = np.real(eig(kr, mr, right=False))
    w2 = w2[np.isfinite(w2)]
    return float(math.sqrt(max(w2.max(), 0.0)))


def explicit_critical_step(model_name="FF", elements=1, t_end=0.02, lo=1e-6, hi=1e-4, ratio=1.1, device="cpu"):
    """Largest h for which symplectic Euler stays bounded over t_end (bisection in log h)."""
    if explicit_euler(model_name, elements, lo, t_end, device=device)["diverged"]:
        return None, lo
    while hi / lo > ratio:
        mid = math.sqrt(lo * hi)
        if explicit_euler(model_name, elements, mid, t_end, device=device)["diverged"]:
            hi = mid
        else:
            lo = mid
    return lo, hi
