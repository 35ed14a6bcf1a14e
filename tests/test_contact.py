"""Contact with the world (formulation Sec. 13) against closed forms: a beam on the ground carries its weight
(statics and after settling), a sliding block decelerates at mu g, a dropped sphere rests at the penetration the
penalty law (13.2) predicts, nothing tunnels at the largest documented step (Sec. 13.6), and steps of 1e-3 to
1e-2 s converge in a contact scene."""
import math

import numpy as np
import pytest

from flexwarp.builder import SceneBuilder
from flexwarp.contact import contact_forces, set_obstacle_pose
from flexwarp.errors import InputError
from flexwarp.sections import Material, Section, outer_radius
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

G = 9.81
MAT = Material(E=5.0e6, nu=0.45, rho=1100.0)  # silicone-like
SEC = Section.circle(0.02)
DT_MAX = 1e-2  # the largest step the docs allow (Sec. 13.6)


def rest_penetration(weight, k, d0):
    """delta with fn(delta) = weight for the C1 law (13.2)."""
    return weight / k + 0.5 * d0 if weight >= 0.5 * k * d0 else math.sqrt(2.0 * d0 * weight / k)


def run(model, state, dt, t_end, record=None):
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt))
    sim.initialize(state)
    out = []
    for _ in range(round(t_end / dt)):
        sim.step(state)
        assert state.status.numpy().max() == 0, "newton did not converge"
        if record is not None:
            out.append(record(state))
    return np.array(out)


def beam_on_ground(free: bool, d0=1e-4, k=2e5, damping=50.0):
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    r = outer_radius(SEC)
    z = r - 2 * d0 if not free else r + 0.005
    beam = b.add_beam((0.0, 0.0, z), (0.8, 0.0, z), 8, SEC, MAT, name="beam")
    ground = b.add_ground()
    b.add_contact(beam, ground, k, damping=damping, friction=0.5, slip_velocity=1e-2, smoothing=d0)
    if not free:  # removes the horizontal rigid motions; free along z, so it carries no vertical load
        b.add_joint("prismatic", None, beam.first, axis=(0, 0, 1))
    return b, beam, MAT.rho * SEC.A * 0.8 * G


def test_beam_on_the_ground_carries_its_weight_in_statics(device):
    b, _, weight = beam_on_ground(free=False)
    model, state = b.finalize(device=device)
    solve_static(model, state, max_iter=60)
    total = contact_forces(model, state)["total"][0]
    np.testing.assert_allclose(total, [0.0, 0.0, weight], rtol=1e-9, atol=1e-9 * weight)


def test_beam_dropped_on_the_ground_settles_carrying_its_weight(device):
    b, _, weight = beam_on_ground(free=True)
    model, state = b.finalize(device=device)
    run(model, state, 5e-3, 1.5)
    total = contact_forces(model, state)["total"][0]
    np.testing.assert_allclose(total, [0.0, 0.0, weight], atol=1e-4 * weight)
    assert np.abs(state.v.numpy()).max() < 1e-3


def sliding_block(v0, mu, k=5e4, d0=1e-4, vs=1e-3):
    """A 2 kg block on four corner spheres (forces at the sphere centres), sliding along x at v0."""
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    m, r = 2.0, 0.01
    z = r - rest_penetration(m * G / 4, k, d0) + 0.05
    block = b.add_body(m, [0.002, 0.004, 0.005], position=(0.0, 0.0, z))
    ground = b.add_ground()
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add_contact(block, ground, k, damping=30.0, friction=mu, slip_velocity=vs, smoothing=d0, radius=r,
                          offset=(0.1 * sx, 0.05 * sy, -0.05))
    b.set_velocity(block, [v0, 0, 0, 0, 0, 0])
    return b


@pytest.mark.parametrize("mu", [0.2, 0.5])
def test_sliding_block_decelerates_at_mu_g(mu, device):
    v0, dt = 2.0, 2e-3
    model, state = sliding_block(v0, mu).finalize(device=device)
    t_stop = v0 / (mu * G)
    t_end = 0.8 * t_stop
    vx = run(model, state, dt, t_end, lambda s: s.v.numpy()[0, 0])  # body frame = world frame (no rotation)
    t = dt * np.arange(1, len(vx) + 1)
    window = (t > 0.1 * t_stop) & (t < t_end)
    slope = np.polyfit(t[window], vx[window], 1)[0]
    # regularisation (13.3): |f_t| = mu f_n v / sqrt(v^2 + v_s^2), within 1e-5 of mu f_n for v > 0.2 m/s = 200 v_s
    assert slope == pytest.approx(-mu * G, rel=2e-3)
    np.testing.assert_allclose(vx[window], v0 - mu * G * t[window], atol=2e-3 * v0)


def dropped_sphere(height, k, d0, damping, r=0.05, m=1.0, obstacle=None):
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    ball = b.add_body(m, [0.4 * m * r * r] * 3, position=(0.0, 0.0, height))
    target = b.add_ground() if obstacle is None else b.add_obstacle(*obstacle)
    b.add_contact(ball, target, k, damping=damping, friction=0.3, slip_velocity=1e-2, smoothing=d0, radius=r)
    return b


@pytest.mark.parametrize("d0", [1e-4, 1e-2])  # the linear and the quadratic branch of (13.2)
def test_dropped_sphere_rests_at_the_penetration_the_law_predicts(d0, device):
    k, r = 1e4, 0.05
    model, state = dropped_sphere(0.2, k, d0, damping=10.0).finalize(device=device)
    run(model, state, DT_MAX, 3.0)
    delta = r - state.positions[0, 0, 2]
    expected = rest_penetration(G, k, d0)
    assert (G >= 0.5 * k * d0) == (d0 == 1e-4)
    assert delta == pytest.approx(expected, rel=1e-6)


def max_penetration_bound(m, v, k, d0):
    """Largest delta of an undamped impact: 1/2 m v^2 + m g delta = int_0^delta fn (13.2)."""
    e = 0.5 * m * v * v
    f = lambda d: (k * d**3 / (6 * d0) if d < d0 else k * (d0**2 / 6 + 0.5 * (d - d0) * d)) - e - m * G * d  # noqa
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return hi


@pytest.mark.parametrize("obstacle", [None, ("box", (0.0, 0.0, -0.05), None, (0.3, 0.3, 0.05))])
def test_nothing_tunnels_at_the_largest_step(obstacle, device):
    """A 1 kg ball of radius 5 cm dropped from 1 m (4.4 m/s at impact, 4.4 cm per step at dt = 1e-2) on the
    ground or on a 10 cm slab: it never passes the surface by more than the energy bound and comes to rest on
    top at the law's penetration."""
    k, d0, r, h = 1e5, 1e-4, 0.05, 1.0
    model, state = dropped_sphere(h + r, k, d0, damping=20.0, obstacle=obstacle).finalize(device=device)
    z = run(model, state, DT_MAX, 4.0, lambda s: s.positions[0, 0, 2])
    bound = max_penetration_bound(1.0, math.sqrt(2 * G * h), k, d0)
    assert r - z.min() > 0.0
    assert r - z.min() <= bound * 1.001
    assert r - z[-1] == pytest.approx(rest_penetration(G, k, d0), rel=1e-5)


@pytest.mark.parametrize("dt", [1e-3, 3e-3, 1e-2])
def test_contact_scene_converges_from_1e_3_to_1e_2(dt, device):
    """A soft beam falling across a sphere obstacle onto the ground: Newton converges at every step and the beam
    ends at rest, the two obstacles carrying its weight."""
    b, beam, weight = beam_on_ground(free=True, d0=1e-3, k=5e4, damping=50.0)
    dome = b.add_obstacle("sphere", (0.4, 0.0, -0.15), size=0.15)
    b.add_contact(beam, dome, 5e4, damping=50.0, friction=0.5, slip_velocity=1e-2, smoothing=1e-3)
    model, state = b.finalize(device=device)
    run(model, state, dt, 1.0)
    total = contact_forces(model, state)["total"][0]
    np.testing.assert_allclose(total, [0.0, 0.0, weight], atol=2e-3 * weight)


def test_moved_obstacle_and_batch(device):
    """set_obstacle_pose moves the ground per instance: each sphere rests at its own ground height."""
    model, state = dropped_sphere(0.06, 1e4, 1e-4, damping=10.0).finalize(batch=2, device=device)
    set_obstacle_pose(model, 0, [[0, 0, 0.0], [0, 0, -0.02]])
    run(model, state, DT_MAX, 2.0)
    delta = rest_penetration(G, 1e4, 1e-4)
    np.testing.assert_allclose(state.positions[:, 0, 2], [0.05 - delta, 0.03 - delta], rtol=1e-6)


def test_a_model_without_contacts_has_none():
    b = SceneBuilder()
    b.add_body(1.0, [0.1] * 3)
    model, _ = b.finalize()
    assert model.contact is None


@pytest.mark.parametrize("call,text", [
    (lambda b: b.add_obstacle("sphere", size=-0.1), "obstacle.size: expected a positive number [m], got -0.1"),
    (lambda b: b.add_obstacle("box", size=(0.1, 0.2)), "a box takes size = half extents"),
    (lambda b: b.add_obstacle("cone", size=0.1), "obstacle.kind must be one of"),
    (lambda b: b.add_contact(0, b.add_ground(), 1e3, friction=-0.1, radius=0.1),
     "contact.friction: expected a number >= 0, got -0.1"),
    (lambda b: b.add_contact(0, b.add_ground(), 0.0, radius=0.1), "contact.stiffness: expected a positive number"),
    (lambda b: b.add_contact(0, b.add_ground(), 1e3), "contact.radius is required"),
    (lambda b: b.add_contact(0, 3, 1e3, radius=0.1), "contact.obstacle must be an obstacle index"),
])
def test_bad_contact_input_is_one_line(call, text):
    b = SceneBuilder()
    b.add_body(1.0, [0.1] * 3)
    with pytest.raises(InputError) as e:
        call(b)
    assert text in str(e.value) and "\n" not in str(e.value)


def test_outer_radius_of_the_sections():
    """The radius a beam's contact sweeps: a circle's and a tube's outer radius, half a rectangle's diagonal."""
    assert outer_radius(Section.circle(0.03)) == pytest.approx(0.015, rel=1e-14)
    assert outer_radius(Section.tube(0.05, 0.03)) == pytest.approx(0.025, rel=1e-14)
    assert outer_radius(Section.rectangle(0.03, 0.04)) == pytest.approx(0.025, rel=1e-14)
    assert outer_radius(Section.user(np.eye(6), np.eye(6))) is None


def test_friction_step_limit_keeps_newton_out_of_the_stick_slip_cycle(device, monkeypatch):
    """A soft rod falls across a rock with friction (examples/scenes/soft_beam_on_rock.toml, h = 5e-3): with the
    exact friction tangent alone Newton 2-cycles where the tip's slip reverses (Sec. 13.7); the damped step that
    keeps a sliding point from reversing past the regularisation zone converges at every step."""
    from pathlib import Path

    from flexwarp import contact
    from flexwarp.io.scene_loader import load_scene

    path = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "soft_beam_on_rock.toml"

    def worst_status():
        b, _, sol = load_scene(path)
        model, state = b.finalize(device=device)
        sim = GeneralizedAlpha(model, sol.options)
        sim.initialize(state)
        for _ in range(round(0.5 / sol.dt)):
            sim.step(state)
        return int(state.status.numpy().max())

    assert worst_status() == 0
    monkeypatch.setattr(contact, "limit_step", lambda model, ws: None)
    assert worst_status() != 0


def test_heterogeneous_batch_of_obstacles(device):
    """finalize_batch with per-instance obstacle sizes: each ball rests on its own sphere, at the law's
    penetration below its top."""
    from flexwarp.builder import finalize_batch

    builders = []
    for a in (0.2, 0.3):
        b = SceneBuilder(gravity=(0.0, 0.0, -G))
        ball = b.add_body(1.0, [1e-3] * 3, position=(0.0, 0.0, a + 0.06))
        dome = b.add_obstacle("sphere", (0.0, 0.0, 0.0), size=a)
        b.add_contact(ball, dome, 1e4, damping=10.0, friction=0.3, slip_velocity=1e-2, radius=0.05)
        builders.append(b)
    model, state = finalize_batch(builders, device=device)
    assert model.contact.obstacle_size.shape == (2, 1)
    run(model, state, DT_MAX, 2.0)
    np.testing.assert_allclose(state.positions[:, 0, 2], np.array([0.2, 0.3]) + 0.05 - rest_penetration(G, 1e4, 1e-4),
                               rtol=1e-6)
