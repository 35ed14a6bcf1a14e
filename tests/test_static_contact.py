"""The static line search with contact (formulation Sec. 13.6): a very soft beam draped over a sphere is never
carried through the obstacle to a false penalty equilibrium; when it converges, the contact force equals the weight
and every node stays above the sphere's surface less the law's penetration."""
import numpy as np
import warp as wp

from flexwarp.builder import SceneBuilder
from flexwarp.contact import contact_forces, static_trial_ok
from flexwarp.sections import Material, Section
from flexwarp.solver import solve_static
from flexwarp.solver.static_system import StaticSystem

G = 9.81
A_SPHERE, D = 0.2, 0.02
MAT = Material(E=2.0e6, nu=0.4, rho=1100.0)
SEC = Section.circle(D)


def beam_on_sphere():
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    r = D / 2
    z = A_SPHERE + r - 1e-4
    beam = b.add_beam((-0.5, 0.0, z), (0.5, 0.0, z), 20, SEC, MAT, name="beam")
    sphere = b.add_obstacle("sphere", size=(A_SPHERE,))
    b.add_contact(beam, sphere, 1e6, samples=4, smoothing=1e-5)
    b.add_joint("prismatic", None, beam.nodes[10], axis=(0, 0, 1))
    return b, MAT.rho * np.pi * r * r * 1.0 * G


def test_soft_beam_on_a_sphere_converges_to_the_physical_equilibrium(device):
    """Before the guard the line search let this beam pass through the sphere (2174 N of penalty force against a
    weight of 3.39 N, reported not converged here; converged in the report of Sec. 13.6)."""
    b, weight = beam_on_sphere()
    model, state = b.finalize(device=device)
    res = solve_static(model, state, load_steps=20, method="line_search")
    assert res.converged[0] and res.status[0] == 0 and res.method == "line_search"
    total = contact_forces(model, state)["total"][0]
    np.testing.assert_allclose(total, [0.0, 0.0, weight], rtol=1e-6, atol=1e-6 * weight)
    pos = state.pose.numpy()[0, :, :3, 3]
    # every node above the sphere less the penalty penetration (generous: the law's (13.2) at the whole weight
    # carried by one element's length)
    delta = weight / 1e6 / (1.0 / 20) + 1e-5
    assert np.linalg.norm(pos, axis=1).min() > A_SPHERE + D / 2 - delta


def test_trial_through_the_sphere_is_rejected_and_a_small_move_accepted(device):
    """The guard's geometry per instance: a batch of 3 trials from the start, moved by -0.5 m (through the
    sphere), +1 mm (within every point's radius: accepted) and -2.5 cm (a distance change beyond the radius)."""
    b, _ = beam_on_sphere()
    model, state = b.finalize(batch=3, device=device)
    pose = state.pose.numpy()
    trial = pose.copy()
    for i, dz in enumerate((-0.5, 1e-3, -0.025)):
        trial[i, :, 2, 3] += dz
    out = wp.zeros(3, dtype=int, device=model.device)
    active = wp.ones(3, dtype=int, device=model.device)
    assert static_trial_ok(model, active, state.pose, wp.array(trial, dtype=wp.mat44d, device=model.device), out)
    assert out.numpy().tolist() == [0, 1, 0]


def test_guard_is_absent_without_contact(device):
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    b.add_beam((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 4, SEC, MAT)
    model, state = b.finalize(device=device)
    assert StaticSystem(model, state, np.zeros(0, np.int32)).contact_ok is None
    out = wp.zeros(1, dtype=int, device=model.device)
    assert not static_trial_ok(model, out, state.pose, state.pose, out)


def test_line_search_carries_the_weight_of_a_beam_on_the_ground(device):
    """The guard leaves an ordinary contact case alone: the ground beam of tests/test_contact.py carries its weight
    with the line search too (against the weight, as the Newton test there)."""
    from test_contact import beam_on_ground

    b, _, weight = beam_on_ground(free=False)
    model, state = b.finalize(device=device)
    res = solve_static(model, state, max_iter=60, method="line_search")
    assert res.converged[0]
    np.testing.assert_allclose(contact_forces(model, state)["total"][0], [0.0, 0.0, weight], rtol=1e-9,
                               atol=1e-9 * weight)
