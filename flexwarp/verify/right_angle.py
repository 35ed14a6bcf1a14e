"""Right-angle cantilever (Simo & Vu-Quoc 1988; Bruls, Cardona, Arnold 2012 Example 7.2; formulation Sec. 6.3):
bounded large 3D motion, and the mechanical energy of the free vibration against rho_inf."""
from __future__ import annotations

import numpy as np

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.sections import Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions


def right_angle_load(t):
    return 50 * t if t < 1 else (100 - 50 * t if t < 2 else 0.0)


def mechanical_energy(model, state, builder):
    """Kinetic (lumped node masses) + strain energy (L/2 eps^T K eps per element) of instance 0 [J]."""
    pose, v = state.pose.numpy()[0], state.v.numpy()[0]
    nm = model.node_mass.numpy()[0]
    ke = sum(0.5 * v[6 * i : 6 * i + 6] @ nm[i] @ v[6 * i : 6 * i + 6] for i in range(model.n_node))
    se = 0.0
    for e in builder.elements:
        a, b = e.nodes
        eps = (se3np.log(se3np.inv(pose[a]) @ pose[b]) - e.d0) / e.length
        se += 0.5 * e.length * eps @ e.stiffness @ eps
    return float(ke), float(se)


def right_angle(h=0.1, rho_inf=0.9, t_end=30.0, elements=5, device="cpu"):
    """L-frame A(0,0,0)-B(10,0,0)-C(10,10,0), clamped at A, arms rigidly connected at B, out-of-plane triangular
    load at B (peak 50 N at t = 1 s, off after 2 s), then free vibration. Lumped inertia (node masses)."""
    b = SceneBuilder(gravity=(0, 0, 0))
    sec = Section.user(np.diag([1e6, 1e6, 1e6, 1e3, 1e3, 1e3]), np.diag([1.0, 1.0, 1.0, 20.0, 10.0, 10.0]))
    a1 = b.add_beam((0, 0, 0), (10, 0, 0), elements, sec, None)
    a2 = b.add_beam((10, 0, 0), (10, 10, 0), elements, sec, None)
    b.add_joint("rigid", None, a1.first, position=(0, 0, 0))
    b.add_joint("rigid", a1.last, a2.first, position=(10, 0, 0))
    b.add_load(a1.last, force=(0, 0, 1.0))
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho_inf))
    state.load_factor.assign(np.array([0.0]))
    sim.initialize(state)
    n = int(round(t_end / h))
    t = np.arange(1, n + 1) * h
    energy, tip, elbow = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
    status = 0
    for k in range(n):
        state.load_factor.assign(np.array([right_angle_load(t[k])]))
        sim.step(state)
        status = int(state.status.numpy()[0])
        if status:
            break
        energy[k] = sum(mechanical_energy(model, state, b))
        p = state.pose.numpy()[0]
        tip[k], elbow[k] = p[a2.last, :3, 3], p[a1.last, :3, 3]
    k2 = int(round(2.0 / h)) - 1  # index of t = 2 s (load just removed)
    free = energy[k2:]
    return dict(status=status, max_tip_z=float(np.abs(tip[:, 2]).max()), max_elbow_z=float(np.abs(elbow[:, 2]).max()),
                max_tip_displacement=float(np.linalg.norm(tip - np.array([10.0, 10.0, 0.0]), axis=1).max()),
                energy_t2=float(energy[k2]), energy_end=float(energy[-1]), energy_ratio=float(energy[-1] / energy[k2]),
                energy_spread=float((free.max() - free.min()) / energy[k2]), t=t, energy=energy, tip=tip, elbow=elbow)
