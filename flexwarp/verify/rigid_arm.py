"""Rigid two-link arm against its minimal-coordinate ODE (formulation Sec. 6.6): observed order in h and the elbow
angle over the whole 2 pi s motion."""
from __future__ import annotations

import math

import numpy as np

from flexwarp.scenes import TwoLinkSpec, tip_positions, two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions
from flexwarp.verify.references import rr_reference

RR_FORMULATION = {math.pi / 2: -1.28919125, math.pi: -1.16347077, 3 * math.pi / 2: 3.69102828, 2 * math.pi: 8.21634613}


def rigid_arm(steps=(0.02, 0.01, 0.005, 0.0025), t_check=1.0, rho_inf=0.5, long_h=math.pi / 2000, device="cpu"):
    """Elbow angle error at t_check for each h (and the observed order), and at the four quarter periods for
    h = long_h against the ODE."""
    ref = rr_reference(np.array([t_check]))[0]
    errs = {}
    for h in steps:
        b, _ = two_link(model="RR")
        model, state = b.finalize(device=device)
        sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf, atol=1e-12, rtol=1e-10))
        sim.initialize(state)
        for _ in range(int(round(t_check / h))):
            sim.step(state)
        errs[h] = abs(float(state.q.numpy()[0, 0]) - ref)
    hs = list(steps)
    orders = [math.log(errs[a] / errs[b]) / math.log(a / b) for a, b in zip(hs[:-1], hs[1:])]
    times = sorted(RR_FORMULATION)
    ode = rr_reference(np.array(times))
    b, hd = two_link(model="RR")
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=long_h, rho_inf=rho_inf, atol=1e-12, rtol=1e-10))
    sim.initialize(state)
    ours, k = {}, 0
    for t in times:
        while k < int(round(t / long_h)):
            sim.step(state)
            k += 1
        ours[t] = float(state.q.numpy()[0, 0])
    spec = TwoLinkSpec()
    th = 2 * math.pi + ode[-1]  # q1(2 pi) = 2 pi; absolute angle of link 2
    tip_ode = (spec.length1 + spec.length2 * math.cos(th), spec.length2 * math.sin(th))
    return dict(ref_t_check=float(ref), errors=errs, orders=orders, ode=dict(zip(times, map(float, ode))), ours=ours,
                long_h=long_h, tip_2pi=tuple(float(x) for x in tip_positions(state, hd)[0]), tip_2pi_ode=tip_ode)
