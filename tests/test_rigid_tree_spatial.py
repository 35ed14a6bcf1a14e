"""Joint coordinates on a branched spatial tree (formulation Sec. 15) against flexwarp's nodal formulation (SE(3)
nodes and joint multipliers, Sec. 2-5): skew joint axes (gyroscopic coupling), rotated bodies with full inertia
tensors, a centre of mass off the node, every one-coordinate joint type and a weld, oblique gravity, a dead load,
springs, dampers and applied joint forces. Both are second-order integrators of the same equations: their
difference in poses, coordinates, twists and accelerations (nodes and joints) falls at order two."""
from __future__ import annotations

import numpy as np

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.kernels.codes import Status
from flexwarp.solver import SolverOptions
from flexwarp.solver.rigid_tree import make_solver


def _rot(axis, angle):
    return se3np.exp(np.concatenate([np.zeros(3), angle * np.asarray(axis, float) / np.linalg.norm(axis)]))[:3, :3]


def tree():
    """ground -R-> A; A -P-> B -S-> D; A -R-> C =weld= E (E's mass off its node); loads, springs, forces."""
    b = SceneBuilder(gravity=(0.5, -1.0, -9.81))
    inertia = np.array([[0.05, 0.004, -0.002], [0.004, 0.03, 0.001], [-0.002, 0.001, 0.04]])
    a = b.add_body(1.5, inertia, position=(0.3, 0.1, 0.05), rotation=_rot((1, 2, 3), 0.4))
    bb = b.add_body(0.8, [0.01, 0.02, 0.015], position=(0.7, 0.15, 0.0), rotation=_rot((0, 1, 1), -0.3))
    d = b.add_body(0.5, [0.004, 0.005, 0.006], position=(0.9, 0.2, -0.1))
    c = b.add_body(0.6, 0.5 * inertia, position=(0.2, -0.3, 0.2), rotation=_rot((1, 0, 0), 0.7))
    e = b.add_body(0.3, [0.002, 0.003, 0.002], position=(0.25, -0.6, 0.3))
    b.add_mass(e, 0.2, [0.001, 0.001, 0.001], offset=(0.05, -0.02, 0.03))
    b.add_joint("revolute", None, a, position=(0, 0, 0), axis=(0.3, 0.2, 1.0), q_init=0.2, damping=0.05,
                initial_rate=0.8)
    b.add_joint("prismatic", a, bb, position=(0.6, 0.1, 0.0), axis=(1.0, 0.2, -0.1), stiffness=30.0, rest=0.02,
                initial_rate=-0.1)
    b.add_joint("screw", bb, d, position=(0.9, 0.2, 0.0), axis=(0.1, 0.0, -1.0), pitch=0.05, q_init=-0.3,
                damping=0.02)
    b.add_joint("revolute", a, c, position=(0.25, -0.2, 0.1), axis=(0.0, 1.0, 0.3), stiffness=1.5, rest=0.1)
    b.add_joint("rigid", c, e, position=(0.25, -0.5, 0.25))
    b.add_load(d, force=(0.3, 0.2, -0.5), moment=(0.02, -0.01, 0.03))
    b.add_load(e, force=(-0.2, 0.1, 0.0))
    return b


def run(coordinates, h, device, t_end=0.5):
    model, state = tree().finalize(batch=1, device=device)
    tau = state.joint_force.numpy()
    tau[0, :4] = (0.2, -0.5, 0.01, 0.05)
    state.joint_force.assign(tau)
    sim = make_solver(model, SolverOptions(dt=h, atol=1e-12, rtol=1e-10), coordinates=coordinates)
    sim.initialize(state)
    for _ in range(int(round(t_end / h))):
        sim.step(state)
    assert state.status.numpy()[0] == Status.OK
    # poses, passive q; node twists and accelerations written back, joint rates and accelerations (State.v, vdot)
    return [state.pose.numpy()[0].copy(), state.q.numpy()[0].copy(), state.v.numpy()[0].copy(),
            state.vdot.numpy()[0].copy()]


def test_spatial_tree_joint_and_nodal_coordinates_approach_one_motion(device):
    model, _ = tree().finalize(batch=1, device=device)
    assert model.n_jcoord == 4
    diffs = []
    for h in (0.01, 0.005):
        joint, nodal = run("joint", h, device), run("nodal", h, device)
        diffs.append([np.abs(a - b).max() for a, b in zip(joint, nodal)])
    diffs = np.array(diffs)  # (h, quantity): measured 3e-4, 4e-4, 3e-3, 2e-2 at h = 0.01 (|vdot| up to 11)
    assert np.all(diffs[1] < [1e-3, 1e-3, 1e-2, 1e-2]), diffs
    assert np.all((3.0 < diffs[0] / diffs[1]) & (diffs[0] / diffs[1] < 5.5)), diffs
