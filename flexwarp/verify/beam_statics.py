"""Static validation cases: a cantilever rolled into a full circle (formulation Sec. 6.1) and the 45-degree bend
(Sec. 6.2) beside the published tip positions."""
from __future__ import annotations

import math

import numpy as np

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.sections import Section
from flexwarp.solver import solve_static
from flexwarp.verify.references import bend45_poses


def cantilever(poses_or_length, elements, stiffness, mass=None):
    b = SceneBuilder(gravity=(0, 0, 0))
    sec = Section.user(stiffness, np.eye(6) if mass is None else mass)
    if isinstance(poses_or_length, (int, float)):
        beam = b.add_beam((0, 0, 0), (poses_or_length, 0, 0), elements, sec, None)
    else:
        beam = b.add_beam_from_poses(poses_or_length, sec, None)
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    return b, beam


def rollup(elements=(3, 4, 10, 20), length=10.0, ei=100.0, load_steps=16, device="cpu"):
    """End moment M = 2 pi EI / L: exact solution is a closed circle of radius L / (2 pi)."""
    out = {}
    for n in elements:
        k = np.diag([1e4, 1e4, 1e4, 100.0, ei, ei])
        b, beam = cantilever(length, n, k)
        b.add_load(beam.last, moment=(0, 0, 2 * math.pi * ei / length))
        model, state = b.finalize(device=device)
        its = solve_static(model, state, load_steps=load_steps, max_rotation=0.3)
        pose = state.pose.numpy()[0]
        tip = pose[beam.last]
        rad = length / (2 * math.pi)
        dist = np.linalg.norm(pose[:, :3, 3] - np.array([0, rad, 0]), axis=1)
        out[n] = dict(tip_position_error=float(np.linalg.norm(tip[:3, 3])),
                      tip_rotation_error=float(np.linalg.norm(se3np.so3_log(tip[:3, :3]))),
                      radius_error=float(np.abs(dist - rad).max()), newton_iterations=int(sum(its)))
    return out


BEND45_PUBLISHED = {
    "Simo & Vu-Quoc (1986), 8 elements": {300: (58.84, 22.33, 40.08), 450: (52.32, 18.62, 48.39),
                                           600: (47.23, 15.79, 53.37)},
    "Bathe & Bolourchi (1979)": {600: (47.2, 15.9, 53.4)},
    "EXUDYN ObjectBeamGeometricallyExact, 8 el, J = 0.141": {300: (58.60, 22.14, 40.36), 450: (52.05, 18.40, 48.57),
                                                              600: (46.98, 15.59, 53.46)},
    "EXUDYN, 32 el, J = 0.141": {600: (46.90, 15.56, 53.60)},
}


BEND45_LOADS = (300, 450, 600)


def bend45(elements=8, torsion="st-venant", loads=BEND45_LOADS, load_steps=10, device="cpu"):
    """Tip positions (x, y, z) under a tip force P along +z. torsion: 'st-venant' (J = 0.141, EXUDYN) or
    'polar' (GJ = G (I2 + I3) = 8.333e5, what Simo & Vu-Quoc evidently used)."""
    e, g = 1e7, 0.5e7
    gj = g * 0.141 if torsion == "st-venant" else g / 6
    k = np.diag([e, g * 5 / 6, g * 5 / 6, gj, e / 12, e / 12])
    out = {}
    for p in loads:
        b, beam = cantilever(bend45_poses(elements), elements, k)
        b.add_load(beam.last, force=(0, 0, p))
        model, state = b.finalize(device=device)
        solve_static(model, state, load_steps=load_steps, max_rotation=0.3)
        out[p] = tuple(float(x) for x in state.pose.numpy()[0, beam.last, :3, 3])
    return out
