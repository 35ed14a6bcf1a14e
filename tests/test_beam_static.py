"""Beam element statics: invariance under superposed rigid motion, roll-up into a circle (exact for N >= 3),
and the 45-degree bend of Bathe & Bolourchi (formulation Sec. 6.1, 6.2)."""
import math

import numpy as np
import pytest
from harness import Evaluator

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.sections import Material, Section
from flexwarp.solver import solve_static
from flexwarp.verify.references import bend45_poses


def test_internal_forces_invariant_under_rigid_motion(rng, device):
    b = SceneBuilder(gravity=(0, 0, 0))
    sec = Section.rectangle(0.05, 0.08)
    b.add_beam((0, 0, 0), (1.0, 0.3, -0.2), 3, sec, Material(2e9, 0.3, 1000.0))
    model, state = b.finalize(device=device)
    ev = Evaluator(model, state)
    pose = np.array(b.node_pose)
    for i in range(len(pose)):
        pose[i] = pose[i] @ se3np.exp(rng.normal(size=6) * 0.1)
    z = np.zeros(model.nq)
    r1, k1 = ev.eval(pose, [0.0], z, z, [0.0], (1.0, 1.0, 0.0, 0.0))
    g = se3np.exp(rng.normal(size=6) * 2.0)
    r2, k2 = ev.eval(np.array([g @ p for p in pose]), [0.0], z, z, [0.0], (1.0, 1.0, 0.0, 0.0))
    assert np.abs(r1).max() > 1.0
    np.testing.assert_allclose(r2, r1, atol=1e-9 * np.abs(r1).max())
    np.testing.assert_allclose(k2, k1, atol=1e-9 * np.abs(k1).max())
    # wrench balance: sum of spatial nodal wrenches Ad_H^{-T} f vanishes
    total = np.zeros(6)
    for i in range(model.n_node):
        r, p = pose[i][:3, :3], pose[i][:3, 3]
        ad = np.zeros((6, 6))
        ad[:3, :3] = r
        ad[3:, 3:] = r
        ad[:3, 3:] = se3np.skew(p) @ r
        total += np.linalg.inv(ad).T @ r1[6 * i : 6 * i + 6]
    np.testing.assert_allclose(total, 0, atol=1e-9 * np.abs(r1).max())


def cantilever(elements, length, stiffness, poses=None):
    b = SceneBuilder(gravity=(0, 0, 0))
    sec = Section.user(stiffness, np.eye(6))
    if poses is None:
        beam = b.add_beam((0, 0, 0), (length, 0, 0), elements, sec, None)
    else:
        beam = b.add_beam_from_poses(poses, sec, None)
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    return b, beam


@pytest.mark.parametrize("elements", [3, 4, 10])
def test_rollup_into_full_circle_is_exact(elements, device):
    length, ei = 10.0, 100.0
    k = np.diag([1e4, 1e4, 1e4, 100.0, ei, ei])
    b, beam = cantilever(elements, length, k)
    b.add_load(beam.last, moment=(0, 0, 2 * math.pi * ei / length))
    model, state = b.finalize(device=device)
    solve_static(model, state, load_steps=16, max_rotation=0.3)
    pose = state.pose.numpy()[0]
    tip = pose[beam.last]
    np.testing.assert_allclose(tip[:3, 3], 0.0, atol=1e-10 * length)
    np.testing.assert_allclose(tip[:3, :3], np.eye(3), atol=1e-10)
    # every node lies on the circle of radius L / (2 pi) centred at (0, L / (2 pi))
    rad = length / (2 * math.pi)
    dist = np.linalg.norm(pose[:, :3, 3] - np.array([0, rad, 0]), axis=1)
    np.testing.assert_allclose(dist, rad, atol=1e-10 * length)


# formulation Sec. 6.2: our SE(3) element with J = 0.141 (matches EXUDYN to the printed digits)
BEND45 = {
    8: {300: (58.60, 22.14, 40.36), 450: (52.05, 18.40, 48.57), 600: (46.98, 15.59, 53.46)},
    16: {300: (58.55, 22.12, 40.45), 450: (51.99, 18.38, 48.67), 600: (46.92, 15.57, 53.57)},
}


@pytest.mark.parametrize("elements", [8, 16])
def test_45_degree_bend_matches_published_tip_positions(elements, device):
    e, g = 1e7, 0.5e7
    k = np.diag([e, g * 5 / 6, g * 5 / 6, g * 0.141, e / 12, e / 12])
    for load, ref in BEND45[elements].items():
        b, beam = cantilever(elements, None, k, poses=bend45_poses(elements))
        b.add_load(beam.last, force=(0, 0, load))
        model, state = b.finalize(device=device)
        solve_static(model, state, load_steps=10, max_rotation=0.3)
        tip = state.pose.numpy()[0, beam.last, :3, 3]
        np.testing.assert_allclose(tip, ref, atol=0.011)
    # Simo & Vu-Quoc 8 elements / Bathe & Bolourchi at P = 600, within the ~1% spread between authors
    np.testing.assert_allclose(tip, (47.2, 15.9, 53.4), atol=0.6)
