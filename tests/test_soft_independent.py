"""Independent checks of issue 13's capabilities (helper Q1), on scenes the other soft-robot tests do not cover:
tendons (two opposite tendons, a tendon with a tip load against the Rucker-Webster BVP, per-instance tensions
changing every step), contact (sphere on a box edge, friction on an incline, Hunt-Crossley restitution against a
scipy ODE of the same law, energy in a frictionless undamped bounce, a capsule body's lever rule, a propped
cantilever on a capsule, a batch where only some instances touch)."""
import math

import numpy as np
import pytest

from flexwarp import se3np
from flexwarp.actuation import set_strain_input, set_tendon_tension
from flexwarp.builder import SceneBuilder, finalize_batch
from flexwarp.contact import contact_forces
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

G = 9.81
SILICONE = Material(E=1.0e6, nu=0.45, rho=1100.0)
ROD = Section.circle(0.02)


def fn_law(delta, k, d0):
    """Elastic normal force of (13.2)."""
    return 0.0 if delta <= 0 else (0.5 * k * delta * delta / d0 if delta < d0 else k * (delta - 0.5 * d0))


def bisect(f, lo, hi, n=200):
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def simulate(model, state, dt, steps, record=None, rho_inf=0.5):
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=rho_inf))
    sim.initialize(state)
    out = []
    for _ in range(steps):
        sim.step(state)
        assert state.status.numpy().max() == 0, "newton did not converge"
        if record is not None:
            out.append(record(state))
    return np.array(out)


# ---------------------------------------------------------------- tendons
def test_two_opposite_tendons_only_compress():
    """Equal tensions at (0, r) and (0, -r): the moments cancel, the beam stays straight with axial strain
    -2T/EA (every node exactly on the shortened axis)."""
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    length, n, r, t = 0.5, 5, 0.007, 2.5
    beam = b.add_beam((0, 0, 0), (length, 0, 0), n, ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    b.add_tendon(beam, offset=(0.0, r), tension=t)
    b.add_tendon(beam, offset=(0.0, -r), tension=t)
    model, state = b.finalize()
    solve_static(model, state, load_steps=2)
    ea = ROD.stiffness(SILICONE)[0, 0]
    x = np.linspace(0, length, n + 1) * (1 - 2 * t / ea)
    np.testing.assert_allclose(state.positions[0], np.column_stack([x, 0 * x, 0 * x]), atol=1e-12)
    np.testing.assert_allclose(state.rotations[0], np.broadcast_to(np.eye(3), (n + 1, 3, 3)), atol=1e-12)


def test_tendon_with_a_tip_load_converges_to_the_rucker_webster_bvp():
    """A straight tendon (bending toward +y) plus a dead tip load along -z: a 3D shape no closed form gives; the
    tip converges at order 2 to the Cosserat-rod tendon BVP extended with the tip load (flexwarp/verify)."""
    from flexwarp.verify.tendon_rod import HelicalRoute, solve_tendon_rod

    length, r, t, force = 0.4, 0.006, 0.4, np.array([0.0, 0.0, -0.05])
    _, p, _ = solve_tendon_rod(length, ROD.stiffness(SILICONE), [(t, HelicalRoute(r, 0.0, 0.0, length))], steps=4,
                               tip_force=force, tol=1e-8)
    err = []
    for n in (8, 16):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        beam = b.add_beam((0, 0, 0), (length, 0, 0), n, ROD, SILICONE)
        b.add_joint("rigid", None, beam.first)
        b.add_tendon(beam, offset=(r, 0.0), tension=t)
        b.add_load(beam.last, force=force)
        model, state = b.finalize()
        solve_static(model, state, load_steps=8, max_iter=100)
        err.append(np.linalg.norm(state.positions[0, -1] - p[-1]))
    assert p[-1][1] > 0.02 and p[-1][2] < -0.1  # both loads matter
    assert err[1] < 1.5e-4 and 3.6 < err[0] / err[1] < 4.4  # measured 4.43e-4, 1.11e-4


def tendon_beam(offset_y, n=4):
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    beam = b.add_beam((0, 0, 0), (0.3, 0, 0), n, ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    b.add_tendon(beam, offset=(offset_y, 0.004))
    b.add_tendon(beam, offset=(-0.005, 0.0), end=beam.nodes[2])
    return b


def test_per_instance_tensions_changing_every_step_equal_solo_runs():
    """A batch of three instances (different routes) whose tensions follow different schedules, written every
    step: each instance's trajectory equals its own batch-1 run to round-off."""
    offs = (0.006, 0.0, -0.004)
    sched = lambda i, k: [0.3 * (i + 1) * abs(math.sin(0.3 * k + i)), 0.2 * (k % 3) * (i != 1)]  # noqa: E731
    steps, dt = 12, 5e-3
    model, state = finalize_batch([tendon_beam(y) for y in offs])
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt))
    sim.initialize(state)
    batch = []
    for k in range(steps):
        set_tendon_tension(model, state, [sched(i, k) for i in range(3)])
        sim.step(state)
        batch.append(state.positions)
    for i, y in enumerate(offs):
        m1, s1 = tendon_beam(y).finalize()
        sim1 = GeneralizedAlpha(m1, SolverOptions(dt=dt))
        sim1.initialize(s1)
        for k in range(steps):
            set_tendon_tension(m1, s1, sched(i, k))
            sim1.step(s1)
            np.testing.assert_allclose(batch[k][i], s1.positions[0], atol=1e-13)
    assert np.abs(batch[-1][0] - batch[-1][1]).max() > 3e-4  # the instances differ (8e-4)


# ---------------------------------------------------------------- contact
def test_sphere_on_a_rotated_box_edge_rests_where_statics_says():
    """A ball on a vertical prismatic joint beside a box rotated by 0.4 rad about z touches the box's top edge:
    the normal points from the edge to the centre, fn(r - d) n_z = m g with d = hypot(dx, z) (13.1, 13.2)."""
    m, r, k, d0, ex, ez, dx, ang = 1.0, 0.05, 1e4, 1e-4, 0.2, 0.1, 0.03, 0.4
    rot = se3np.so3_exp(np.array([0.0, 0.0, ang]))
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    ball = b.add_body(m, [1e-3] * 3, position=rot @ np.array([ex + dx, 0.05, ez + 0.75 * r]))
    box = b.add_obstacle("box", (0, 0, 0), rotation=(0.0, 0.0, ang), size=(ex, 0.3, ez))
    b.add_contact(ball, box, k, radius=r, smoothing=d0)
    b.add_joint("prismatic", None, ball, axis=(0, 0, 1))
    model, state = b.finalize()
    solve_static(model, state, load_steps=4, max_iter=100)
    zc = bisect(lambda z: fn_law(r - math.hypot(dx, z), k, d0) * z / math.hypot(dx, z) - m * G, 0.5 * r, r)
    assert state.positions[0, 0, 2] - ez == pytest.approx(zc, rel=1e-10)
    force = fn_law(r - math.hypot(dx, zc), k, d0) * rot @ np.array([dx, 0.0, zc]) / math.hypot(dx, zc)
    np.testing.assert_allclose(contact_forces(model, state)["total"][0], force, rtol=1e-9, atol=1e-9)


def ball_on_incline(theta, mu, vs=1e-3, k=1e5, d0=1e-4, r=0.05, m=1.0, dt=2e-3, t_end=0.5):
    """A ball (friction acts at its centre: it slides, it does not roll) on a plane tilted by theta about y,
    starting at rest at the law's penetration; returns its velocity history and the downhill direction."""
    n = np.array([-math.sin(theta), 0.0, math.cos(theta)])
    w = m * G * math.cos(theta)
    delta = w / k + 0.5 * d0 if w >= 0.5 * k * d0 else math.sqrt(2.0 * d0 * w / k)
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    ball = b.add_body(m, [0.4 * m * r * r] * 3, position=n * (r - delta))
    b.add_contact(ball, b.add_ground(normal=n), k, damping=20.0, friction=mu, slip_velocity=vs, smoothing=d0,
                  radius=r)
    model, state = b.finalize()
    vel = simulate(model, state, dt, round(t_end / dt), lambda s: s.v.numpy()[0, :3].copy())
    return vel, np.array([-math.cos(theta), 0.0, -math.sin(theta)])


def test_incline_sticks_within_the_regularisation_creep_and_slides_at_g_sin_minus_mu_cos():
    """tan(theta) < mu: the ball creeps at exactly the velocity where the regularised friction (13.3) balances
    the slope, mu v / sqrt(v^2 + v_s^2) = tan(theta); tan(theta) > mu: it accelerates at g (sin - mu cos)."""
    th, vs, dt = math.radians(20.0), 1e-3, 2e-3
    vel, down = ball_on_incline(th, 0.5, vs)
    q = math.tan(th) / 0.5
    np.testing.assert_allclose(vel[-20:] @ down, vs * q / math.sqrt(1 - q * q), rtol=1e-6)
    vel, down = ball_on_incline(th, 0.2, vs)
    t = dt * np.arange(1, len(vel) + 1)
    slope = np.polyfit(t[t > 0.1], (vel @ down)[t > 0.1], 1)[0]
    assert slope == pytest.approx(G * (math.sin(th) - 0.2 * math.cos(th)), rel=1e-5)  # measured 4e-6
    assert np.abs(vel[-1] @ np.cross(down, [0.0, 1.0, 0.0])) < 1e-12  # no normal motion


def test_hunt_crossley_bounce_converges_to_the_ode_of_the_law():
    """A 1 kg ball hits the ground at 2 m/s with Hunt-Crossley damping c = 0.3 s/m (restitution 0.55): its
    velocity after the bounce converges to that of a tight scipy ODE of the same law (13.2) at order ~2."""
    from scipy.integrate import solve_ivp

    m, r, k, d0, c, v0, z0, t_end = 1.0, 0.05, 1e4, 1e-4, 0.3, 2.0, 0.051, 0.06

    def ode(_, y):
        return [y[1], -G + fn_law(r - y[0], k, d0) * max(1.0 - c * y[1], 0.0) / m]

    ref = solve_ivp(ode, (0, t_end), [z0, -v0], rtol=1e-11, atol=1e-13, max_step=1e-4).y[:, -1]
    err = []
    for dt in (4e-4, 1e-4):
        b = SceneBuilder(gravity=(0.0, 0.0, -G))
        ball = b.add_body(m, [0.4 * m * r * r] * 3, position=(0.0, 0.0, z0))
        b.add_contact(ball, b.add_ground(), k, damping=c, smoothing=d0, radius=r)
        b.set_velocity(ball, [0, 0, -v0, 0, 0, 0])
        model, state = b.finalize()
        simulate(model, state, dt, round(t_end / dt))
        err.append(state.v.numpy()[0, 2] - ref[1])
    assert 0.5 < ref[1] / v0 < 0.6 and ref[0] > r  # bounced, airborne at t_end
    assert abs(err[1]) < 3e-5 and abs(err[0] / err[1]) > 8  # measured 2.1e-4, 2.2e-5


@pytest.mark.parametrize("rho_inf", [0.5, 1.0])
def test_frictionless_undamped_bounces_never_gain_energy(rho_inf):
    """A ball dropped from 25 cm above contact bounces for 1 s without damping or friction at h = 1e-3 (a
    contact lasts 31 steps): kinetic + potential + penalty energy (the integral of (13.2)) never exceeds its
    start, and the loss is small."""
    m, r, k, d0, dt = 1.0, 0.05, 1e4, 1e-4, 1e-3
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    ball = b.add_body(m, [0.4 * m * r * r] * 3, position=(0.0, 0.0, 0.3))
    b.add_contact(ball, b.add_ground(), k, smoothing=d0, radius=r)
    model, state = b.finalize()

    def energy(s):
        z, v = s.positions[0, 0, 2], s.v.numpy()[0, :3]
        dl = max(r - z, 0.0)
        pen = k * dl**3 / (6 * d0) if dl < d0 else k * (d0**2 / 6 + 0.5 * (dl - d0) * dl)
        return 0.5 * m * v @ v + m * G * z + pen

    e = simulate(model, state, dt, 1000, energy, rho_inf=rho_inf) / (m * G * 0.3) - 1
    assert e.max() < 1e-12 and e[-1] > -5e-3  # measured: max 5e-15, end -1.9e-3 / -1.6e-3


def test_capsule_body_on_the_ground_splits_its_weight_by_the_lever_rule():
    """A body with a capsule shape (end spheres at x = -0.1 and 0.3 m of its centre of mass) settles on the
    ground with friction: the end forces are m g 0.3 / 0.4 and m g 0.1 / 0.4."""
    m, r, k = 2.0, 0.02, 1e5
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    body = b.add_body(m, [1e-3, 1e-2, 1e-2], position=(0.0, 0.0, r + 0.002))
    b.add_contact(body, b.add_ground(), k, damping=30.0, friction=0.5, slip_velocity=1e-2, radius=r,
                  offset=(-0.1, 0.0, 0.0), end_offset=(0.3, 0.0, 0.0))
    model, state = b.finalize()
    simulate(model, state, 2e-3, 500)
    f = contact_forces(model, state)["nodes"][0]
    np.testing.assert_allclose(f[:, 2], [m * G * 0.75, m * G * 0.25], rtol=1e-6)
    np.testing.assert_allclose(f[:, :2], 0.0, atol=1e-9)


def test_capsule_obstacle_props_a_cantilever_as_euler_bernoulli_says():
    """A steel cantilever (L = 1 m) rests on a capsule (radius 0.2 m, axis along y) under x = a = 0.8 m: the
    prop force R and the deflection y(a) at the prop satisfy the Euler-Bernoulli compatibility
    R a^3 / 3EI = w a^2 (6 L^2 - 4 L a + a^2) / 24EI - |y(a)| (the contact's own penetration), and the total
    vertical reaction is close to the rigid-prop value w (6 L^2 - 4 L a + a^2) / 8a."""
    length, a, n = 1.0, 0.8, 20
    sec, mat = Section.circle(0.02), Material(E=2e11, nu=0.3, rho=7800.0)
    r_out = 0.01
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    beam = b.add_beam((0, 0, 0), (length, 0, 0), n, sec, mat)
    b.add_joint("rigid", None, beam.first)
    cap = b.add_obstacle("capsule", (a, 0, -r_out - 0.2), rotation=(math.pi / 2, 0, 0), size=(0.2, 0.1))
    b.add_contact(beam, cap, 1e8, samples=4, smoothing=1e-6)
    model, state = b.finalize()
    solve_static(model, state, load_steps=8, max_iter=200)
    w, ei = mat.rho * sec.A * G, mat.E * sec.I2
    y_free = w * a * a * (6 * length**2 - 4 * length * a + a * a) / (24 * ei)
    ya = -state.positions[0, round(a * n / length), 2]
    total = contact_forces(model, state)["total"][0]
    assert total[2] == pytest.approx((y_free - ya) * 3 * ei / a**3, rel=5e-3)
    assert total[2] == pytest.approx(w * (6 * length**2 - 4 * length * a + a * a) / (8 * a), rel=0.03)


def test_tendon_bent_beam_vibrates_at_the_frequency_flexwarp_modes_gives():
    """A silicone cantilever bent by a 3 N tendon: a 0.1 % tension step makes its tip oscillate about the new
    equilibrium; the frequency fitted to the run equals the in-plane mode of flexwarp.modes about the bent
    equilibrium (whose tendon stiffness moves it 2 % from the straight beam's), to the step's period error."""
    from scipy.optimize import curve_fit

    import flexwarp

    length, n, r, t, dt = 0.3, 8, 0.007, 3.0, 2e-3

    def scene(tension):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        beam = b.add_beam((0, 0, 0), (length, 0, 0), n, ROD, SILICONE)
        b.add_joint("rigid", None, beam.first)
        b.add_tendon(beam, offset=(r, 0.0), tension=tension)
        model, state = b.finalize()
        solve_static(model, state, load_steps=4)
        return model, state

    model, state = scene(t)
    freq = flexwarp.modes(model, state, count=2).frequencies[0]
    straight = flexwarp.modes(*scene(0.0), count=1).frequencies[0, 0]
    centre = scene(1.001 * t)[1].positions[0, -1]
    set_tendon_tension(model, state, 1.001 * t)
    tip = simulate(model, state, dt, 1750, lambda s: s.positions[0, -1, 1] - centre[1], rho_inf=0.9)
    time = dt * np.arange(1, len(tip) + 1)
    wave = lambda x, a, c, f: a * np.cos(2 * np.pi * f * x) + c * np.sin(2 * np.pi * f * x)  # noqa: E731
    f_run = curve_fit(wave, time, tip, p0=[tip[0], 0.0, freq[1]])[0][2]
    assert f_run == pytest.approx(freq[1], rel=3e-4)  # measured 6e-5
    assert abs(freq[1] / straight - 1) > 0.015


def test_follower_moment_with_gravity_converges_to_a_reissner_rod_bvp():
    """A uniform follower moment about local z plus the beam's weight in the same plane (gravity along -y): no
    closed form; the tip converges at order 2 to the planar Reissner rod (extensible, shearable, with the
    beam's EA, GA, EI) solved with scipy's solve_bvp: p' = R (e1 + v), theta' = M / EI, N' = (0, w),
    M' = -(p' x N) - mu, N(L) = M(L) = 0."""
    from scipy.integrate import solve_bvp

    length = 0.4
    k = ROD.stiffness(SILICONE)
    ea, ga, ei = k[0, 0], k[1, 1], k[5, 5]
    w, mu = SILICONE.rho * ROD.A * G, np.pi * k[5, 5] / length**2

    def rates(s, y):
        c, sn = np.cos(y[2]), np.sin(y[2])
        e, g = (y[3] * c + y[4] * sn) / ea, (-y[3] * sn + y[4] * c) / ga
        xp, yp = c * (1 + e) - sn * g, sn * (1 + e) + c * g
        return np.vstack([xp, yp, y[5] / ei, 0 * s, w + 0 * s, -(xp * y[4] - yp * y[3]) - mu])

    s = np.linspace(0, length, 201)
    guess = np.zeros((6, s.size))
    guess[0] = s
    ref = solve_bvp(rates, lambda a, b: np.array([a[0], a[1], a[2], b[3], b[4], b[5]]), s, guess, tol=1e-10,
                    max_nodes=100000)
    assert ref.success
    err = []
    for n in (8, 16):
        b = SceneBuilder(gravity=(0.0, -G, 0.0))
        beam = b.add_beam((0, 0, 0), (length, 0, 0), n, ROD, SILICONE)
        b.add_joint("rigid", None, beam.first)
        b.add_follower_moment(beam, components=("m_z",), initial=mu)
        model, state = b.finalize()
        solve_static(model, state, load_steps=8, max_iter=100)
        err.append(np.linalg.norm(state.positions[0, -1, :2] - ref.y[:2, -1]))
        np.testing.assert_allclose(state.positions[0, :, 2], 0.0, atol=1e-12)
    assert err[1] < 3e-4 and 3.7 < err[0] / err[1] < 4.3  # measured 1.01e-3, 2.53e-4 (tip 0.39 m from the base)


def test_batch_where_only_some_instances_touch_equals_their_solo_runs():
    """Three balls over spheres of different radii and places (per-instance obstacle size and pose): two land
    at different times, one never touches; each batch instance's trajectory equals its batch-1 run, the free
    one is ballistic."""
    def scene(a, x):
        b = SceneBuilder(gravity=(0.0, 0.0, -G))
        ball = b.add_body(1.0, [1e-3] * 3, position=(0.01, 0.0, 0.4))
        dome = b.add_obstacle("sphere", (x, 0.0, 0.0), size=a)
        b.add_contact(ball, dome, 1e4, damping=10.0, friction=0.3, slip_velocity=1e-2, radius=0.05)
        return b

    radii, places, dt, steps = (0.3, 0.2, 0.1), (0.0, 0.0, 1.0), 2e-3, 200
    model, state = finalize_batch([scene(a, x) for a, x in zip(radii, places)])
    zs = simulate(model, state, dt, steps, lambda s: s.positions[:, 0])
    for i, a in enumerate(radii):
        m1, s1 = scene(a, places[i]).finalize()
        np.testing.assert_allclose(zs[:, i], simulate(m1, s1, dt, steps, lambda s: s.positions[0, 0]), atol=1e-13)
    t = dt * np.arange(1, steps + 1)
    np.testing.assert_allclose(zs[:, 2, 2], 0.4 - 0.5 * G * t * t, atol=1e-10)  # generalized-alpha: exact for
    assert zs[:, 0, 2].min() > 0.3 and zs[:, 1, 2].min() > 0.2  # constant acceleration; the others rest on top


# ---------------------------------------------------------------- scene files
ROUND_TRIP = """
[scene]
gravity = [0, 0, -9.81]

[[body]]
name = "bar"
mass = 2.0
inertia = [0.001, 0.01, 0.01]
position = [0.0, 0.0, 0.3]
free = true

[[beam]]
name = "rod"
start = [1.0, 0.0, 0.05]
end = [2.0, 0.0, 0.05]
elements = 3
section = { type = "circle", d = 0.02 }
material = { E = 5e6, nu = 0.45, rho = 1100 }

[[joint]]
type = "spherical"
parent = "ground"
child = "rod.start"

[ground]
point = [0.0, 0.0, -0.2]
normal = [0.1, 0.0, 1.0]

[[obstacle]]
name = "log"
type = "capsule"
position = [1.5, 0, -0.1]
rotation = [1.5707963267948966, 0.0, 0.0]
radius = 0.05
half_length = 0.3

[[obstacle]]
name = "dome"
type = "sphere"
position = [0.0, 1.0, 0.0]
radius = 0.4

[[obstacle]]
name = "wall"
type = "plane"
position = [3.0, 0.0, 0.0]
normal = [-1.0, 0.0, 0.0]

[[contact]]
at = "bar"
obstacle = "ground"
radius = 0.02
offset = [-0.1, 0.0, 0.0]
end_offset = [0.3, 0.0, 0.0]
samples = 3
stiffness = 1e5
damping = 30.0
friction = 0.5
slip_velocity = 0.01
smoothing = 0.001

[[contact]]
at = "rod"
obstacle = "log"
on = "nodes"
radius = 0.015
stiffness = 2e4

[[contact]]
at = "rod"
obstacle = "dome"
stiffness = 3e5
samples = 5
smoothing = 2e-5

[[contact]]
at = "rod.end"
obstacle = "wall"
radius = 0.01
stiffness = 7e3
"""


def round_trip_api():
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    bar = b.add_body(2.0, [0.001, 0.01, 0.01], position=(0, 0, 0.3))
    rod = b.add_beam((1.0, 0, 0.05), (2.0, 0, 0.05), 3, Section.circle(0.02, 0.45), Material(5e6, 0.45, 1100.0))
    b.add_joint("spherical", None, rod.first)
    g = b.add_ground((0.0, 0.0, -0.2), (0.1, 0.0, 1.0))
    log = b.add_obstacle("capsule", (1.5, 0, -0.1), rotation=(math.pi / 2, 0, 0), size=(0.05, 0.3))
    dome = b.add_obstacle("sphere", (0.0, 1.0, 0.0), size=0.4)
    from flexwarp.contact import plane_rotation

    wall = b.add_obstacle("plane", (3.0, 0, 0), rotation=plane_rotation((-1.0, 0, 0)))
    b.add_contact(bar, g, 1e5, damping=30.0, friction=0.5, slip_velocity=0.01, smoothing=1e-3, radius=0.02,
                  offset=(-0.1, 0, 0), end_offset=(0.3, 0, 0), samples=3)
    b.add_contact(rod, log, 2e4, on="nodes", radius=0.015)
    b.add_contact(rod, dome, 3e5, samples=5, smoothing=2e-5)
    b.add_contact(rod.last, wall, 7e3, radius=0.01)
    return b


def test_every_contact_field_of_a_scene_file_builds_the_api_model():
    """Ground point and tilted normal, a rotated capsule, a sphere, a plane obstacle by its normal; a capsule body
    (offset, end_offset, samples), a beam's nodes, a beam's elements with its own samples and smoothing, a beam
    node; every law field: the contact arrays equal those of the same scene built with the Python API."""
    from flexwarp.io.scene_loader import load_scene

    b, _, _ = load_scene(ROUND_TRIP)
    cm, ref = b.finalize()[0].contact, round_trip_api().finalize()[0].contact
    assert (cm.n_obstacle, cm.n_npoint, cm.n_epoint) == (4, 3 + 4 + 1, 15)
    for name, arr in ref.arrays.items():
        np.testing.assert_allclose(getattr(cm, name).numpy(), arr.numpy(), rtol=1e-15, atol=1e-15, err_msg=name)
    pose = cm.obstacle_pose.numpy()[0]
    np.testing.assert_allclose(pose[0, :3, 2], np.array([0.1, 0, 1.0]) / math.hypot(0.1, 1.0), rtol=1e-14)
    np.testing.assert_allclose(pose[1, :3, 2], [0.0, -1.0, 0.0], atol=1e-15)  # the capsule's axis along -y


@pytest.mark.parametrize("kw,text", [
    (dict(instances=[5]), "instances must be distinct instance indices 0..1, got [5]"),
    (dict(instances=[-1]), "instances must be distinct instance indices 0..1, got [-1]"),
    (dict(instances=[0.5]), "instances must be distinct instance indices 0..1"),
    (dict(instances=[1, 1]), "instances must be distinct instance indices 0..1"),
    (dict(position=[[0, 0, 0]] * 3), "position must be 3 numbers or one row of 3 per instance (2, 3) [m]"),
    (dict(position="x"), "position must be 3 numbers or one row of 3 per instance"),
])
def test_bad_obstacle_moves_are_one_line(kw, text):
    """Found here: an out-of-range instance raised IndexError, -1 silently moved the last instance, a position of
    the wrong shape or a string raised ValueError; each is now one InputError line, and nothing moves."""
    from flexwarp.contact import set_obstacle_pose
    from flexwarp.errors import InputError

    b = SceneBuilder()
    ball = b.add_body(1.0, [0.1] * 3)
    b.add_contact(ball, b.add_ground(), 1e3, radius=0.1)
    model, _ = b.finalize(batch=2)
    before = model.contact.obstacle_pose.numpy().copy()
    with pytest.raises(InputError) as e:
        set_obstacle_pose(model, 0, **({"position": [0, 0, 1.0]} | kw))
    assert text in str(e.value) and "\n" not in str(e.value)
    np.testing.assert_array_equal(model.contact.obstacle_pose.numpy(), before)


def test_tendon_on_a_precurved_twisted_beam_gives_the_exact_helicoid():
    """A beam with a curved reference (kappa_z = 2 1/m), rest strain inputs of torsion and kappa_y, and a straight
    tendon at (0, r) (the beam's nodes do not start at node 0): the tendon spirals in the world, yet a uniform
    helicoid is an exact continuum equilibrium, with internal wrench -T [t; r x t], t = (v + u x r)/|v + u x r|
    constant in the section frame (n' + u x n = -T u x t and the moment balance hold by the Jacobi identity).
    Its strain solves K (eps - eps0 - u) = -T [t; r x t] (scipy fsolve); the nodes lie on it at 6 elements."""
    from scipy.optimize import fsolve

    n, length, r, t, k0, kx, ky = 6, 0.6, 0.006, 1.2, 2.0, 0.7, 1.5
    k, rv = ROD.stiffness(SILICONE), np.array([0.0, 0.0, r])
    eps0 = np.array([1.0, 0, 0, 0, 0, k0])
    ref = eps0 + np.array([0, 0, 0, kx, ky, 0])

    def balance(e):
        a = e[:3] + np.cross(e[3:], rv)
        return k @ (e - ref) + t * np.concatenate([a, np.cross(rv, a)]) / np.linalg.norm(a)

    eps = fsolve(balance, ref, xtol=1e-13)
    assert np.abs(balance(eps)).max() < 1e-12 and abs(eps[1]) > 3e-5  # the tendon's tangent leaves e1: shear
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_joint("rigid", None, b.add_body(0.1, [1e-4] * 3))
    le = length / n
    beam = b.add_beam_from_poses([se3np.exp(eps0 * le * i) for i in range(n + 1)], ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    b.add_tendon(beam, offset=(0.0, r), tension=t)
    b.add_rest_strain(beam, components=("kappa_x", "kappa_y"), initial=[kx, ky])
    model, state = b.finalize()
    solve_static(model, state, load_steps=8, max_iter=100)
    np.testing.assert_allclose(state.pose.numpy()[0, 1:], [se3np.exp(eps * le * i) for i in range(n + 1)],
                               atol=1e-12)


def test_hunt_crossley_restitution_matches_its_closed_form():
    """Without gravity and with a vanishing smoothing length the law is N = k delta (1 + c delta_dot); its phase
    plane integrates to m/c^2 [c v - ln(1 + c v)] + k delta^2/2 = const, so the restitution e is independent of
    k and m: c v0 - ln(1 + c v0) = -c e v0 - ln(1 - c e v0) (Hunt & Crossley 1975). Here c v0 = 0.6, e = 0.712."""
    m, r, k, d0, c, v0 = 1.0, 0.05, 1e4, 1e-6, 0.3, 2.0
    lhs = c * v0 - math.log(1 + c * v0)
    e_closed = bisect(lambda e: -c * e * v0 - math.log(1 - c * e * v0) - lhs, 0.0, 1.0)
    out = []
    for dt in (4e-4, 1e-4):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        ball = b.add_body(m, [0.4 * m * r * r] * 3, position=(0.0, 0.0, r + 1e-3))
        b.add_contact(ball, b.add_ground(), k, damping=c, smoothing=d0, radius=r)
        b.set_velocity(ball, [0, 0, -v0, 0, 0, 0])
        model, state = b.finalize()
        simulate(model, state, dt, round(0.05 / dt))
        out.append(state.v.numpy()[0, 2] / v0 - e_closed)
    assert e_closed == pytest.approx(0.71195, abs=1e-5)
    assert abs(out[1]) < 3e-5 and abs(out[1]) < abs(out[0]) / 4  # measured 1.3e-4, 1.6e-5 (3.4e-6 at 5e-5 s)


def test_free_beam_driven_by_tendons_and_rest_strain_keeps_zero_momentum():
    """A free beam in space (no joint, no gravity) driven by a helical tendon and rest torsion/curvature inputs
    that change every step: the actuation is internal, so linear and angular momentum (from the lumped node
    masses) stay zero up to the integrator's O(h^2) drift (the same order it has for a free spinning beam)."""
    def momentum(model, state):
        mass, pose, v = model.node_mass.numpy()[0], state.pose.numpy()[0], state.v.numpy()[0]
        p_i = np.array([pose[i, :3, :3] @ (mass[i] @ v[6 * i : 6 * i + 6])[:3] for i in range(model.n_node)])
        ang = sum(np.cross(pose[i, :3, 3], p_i[i]) + pose[i, :3, :3] @ (mass[i] @ v[6 * i : 6 * i + 6])[3:]
                  for i in range(model.n_node))
        return p_i.sum(0), ang, np.abs(p_i).sum()

    drift = []
    for dt in (4e-3, 2e-3):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        beam = b.add_beam((0, 0, 0), (0.4, 0.05, 0), 6, ROD, SILICONE)
        b.add_tendon(beam, offsets=[(0.006 * math.cos(k), 0.006 * math.sin(k)) for k in range(7)])
        b.add_rest_strain(beam, components=("kappa_x", "kappa_z"), elements=[1, 2])
        model, state = b.finalize()
        sim = GeneralizedAlpha(model, SolverOptions(dt=dt))
        sim.initialize(state)
        worst, scale = 0.0, 0.0
        for k in range(round(0.4 / dt)):
            t = (k + 1) * dt
            set_tendon_tension(model, state, 0.5 * math.sin(8 * t) ** 2)
            set_strain_input(model, state, [3 * math.sin(5 * t), 2 * math.sin(3 * t)])
            sim.step(state)
            lin, ang, parts = momentum(model, state)
            worst, scale = max(worst, np.abs(lin).max(), np.abs(ang).max() / 0.4), max(scale, parts)
        drift.append(worst / scale)
    assert drift[1] < 1e-4 and drift[0] / drift[1] > 2.7, drift  # measured 4.2e-5, 1.4e-5 of sum |p_i|


def test_modes_of_a_ball_resting_on_the_ground_are_those_of_its_contact_spring():
    """A 2 kg ball settled on the ground (linear branch of (13.2)): flexwarp.modes gives five rigid modes and the
    vertical one at sqrt(k/m)/2pi; damped_modes the roots of m s^2 + c W s + k (the Hunt-Crossley damping
    linearised at rest: dN/d delta_dot = c f_n = c W)."""
    import flexwarp

    m, r, k, d0, c = 2.0, 0.05, 1e4, 1e-4, 5.0
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    ball = b.add_body(m, [0.01, 0.02, 0.03], position=(0.0, 0.0, r - 0.002))
    b.add_contact(ball, b.add_ground(), k, radius=r, smoothing=d0, damping=c)
    model, state = b.finalize()
    simulate(model, state, 2e-3, 1500)
    freq = flexwarp.modes(model, state, count=6, include_rigid=True).frequencies[0]
    np.testing.assert_allclose(freq, [0, 0, 0, 0, 0, math.sqrt(k / m) / (2 * math.pi)], rtol=1e-9, atol=1e-9)
    root = np.roots([m, c * m * G, k])
    eig = flexwarp.damped_modes(model, state, count=1).eigenvalues[0, 0]
    assert abs(eig - root[np.argmax(root.imag)]) < 1e-8 * abs(eig)


@pytest.mark.parametrize("old,new,field,text", [
    ("tension = 1.5", "tension = -1.5", "tendon[0].tension", "expected a number >= 0 [N], got -1.5"),
    ("tension = 1.5", "tension = nan", "tendon[0].tension", "expected a finite number [N], got nan"),
    ("offset = [0.0, 0.008]", "offset = [0.0, 0.012]", "tendon[0].offset", "inside the section"),
    ("offset = [0.0, 0.008]", "offset = [0.0]", "tendon[0].offset", "a list of 2 numbers (y, z) [m], got [0.0]"),
    ("offset = [0.0, 0.008]", "offsets = [[0.0, 0.0]]", "tendon[0].offsets", "a list of 5 (y, z) pairs"),
    ("offset = [0.0, 0.008]", "offsets = [[0.0, 0.0], [0.0, 0.03], [0, 0], [0, 0], [0, 0]]", "tendon[0].offsets[1]",
     "got [0.0, 0.03]"),
    ('end = "arm.node2"', 'end = "arm.start"', "tendon[1].end", "cannot end where it starts"),
    ('end = "arm.node2"', 'end = "arm.node9"', "tendon[1].end", "k = 0..4, got 'arm.node9'"),
    ("radius = 0.006", "radius = -0.006", "tendon[1].helix.radius", "expected a number >= 0 [m], got -0.006"),
    ("radius = 0.006", "radius = 0.02", "tendon[1].helix", "0.02 m beyond the section's outer radius 0.01 m"),
    ("turns = 0.5", "turns = inf", "tendon[1].helix.turns", "expected a finite number, got inf"),
    ('name = "straight"', 'name = "tendon1"', "tendon[1].name", "duplicate tendon name 'tendon1'"),
])
def test_bad_scene_tendons_name_line_field_and_value(old, new, field, text):
    """The one-line located errors of [[tendon]] (tests/test_tendons.py's version of this check asserts inside
    the pytest.raises block, after the raising call, so its message checks never run)."""
    from test_tendons import SCENE

    from flexwarp.errors import InputError
    from flexwarp.io.scene_loader import load_scene

    assert old in SCENE
    with pytest.raises(InputError) as e:
        load_scene(SCENE.replace(old, new, 1))
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("<scene>:") and f" {field}: " in msg and text in msg, msg


@pytest.mark.parametrize("new,text", [
    ("end_offset = [0, 0, 0]",
     "contact[0]: contact.end_offset: a capsule's end_offset must differ from its offset, got [0.0, 0.0, 0.0]"),
    ("end_offset = [0, 0, 0.1]\nsamples = 1",
     "contact[0]: contact.samples: a capsule needs samples >= 2 (its end spheres), got 1"),
])
def test_bad_capsule_contact_names_its_field(new, text):
    """Found here: a degenerate body capsule was reported as "contact[0]: contact: a capsule needs samples >= 2
    and end_offset != offset, got samples 2" (neither the field nor the value at fault); now each is named."""
    from test_contact_scene import SCENE

    from flexwarp.errors import InputError
    from flexwarp.io.scene_loader import load_scene

    with pytest.raises(InputError) as e:
        load_scene(SCENE.replace("stiffness = 1e4", "stiffness = 1e4\n" + new, 1))
    assert text in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_per_instance_friction_in_one_batch_sticks_or_slides_each_as_its_own():
    """Two balls on one 20-degree incline in a batch, mu = 0.5 (sticks: creeps at v_s q / sqrt(1 - q^2),
    q = tan(theta)/mu) and mu = 0.2 (slides at g (sin - mu cos)): the per-instance law parameters keep each
    instance's own behaviour."""
    th, vs, dt, k, d0, r = math.radians(20.0), 1e-3, 2e-3, 1e5, 1e-4, 0.05
    n = np.array([-math.sin(th), 0.0, math.cos(th)])
    down = np.array([-math.cos(th), 0.0, -math.sin(th)])

    def scene(mu):
        b = SceneBuilder(gravity=(0.0, 0.0, -G))
        ball = b.add_body(1.0, [1e-3] * 3, position=n * (r - G * math.cos(th) / k - 0.5 * d0))
        b.add_contact(ball, b.add_ground(normal=n), k, damping=20.0, friction=mu, slip_velocity=vs, smoothing=d0,
                      radius=r)
        return b

    model, state = finalize_batch([scene(0.5), scene(0.2)])
    assert model.contact.npoint_param.shape == (2, 1)
    vel = simulate(model, state, dt, 250, lambda s: s.v.numpy()[:, :3] @ down)
    q = math.tan(th) / 0.5
    assert vel[-1, 0] == pytest.approx(vs * q / math.sqrt(1 - q * q), rel=1e-6)
    t = dt * np.arange(1, 251)
    assert np.polyfit(t[t > 0.1], vel[t > 0.1, 1], 1)[0] == pytest.approx(G * (math.sin(th) - 0.2 * math.cos(th)),
                                                                          rel=1e-5)


def two_segment_tendon_rod(length, mid, stiffness, tension, route, tip_force, steps=4):
    """Rucker-Webster rod (flexwarp/verify/tendon_rod.py's rates) with a tendon terminating at s = mid: two
    segments mapped onto [0, 1] and solved together; at the termination n(mid-) - n(mid+) = -T t and
    m(mid-) - m(mid+) = r x (-T t) (its point load), at the tip n = R^T F, m = 0. Returns (p(mid), p(L))."""
    from scipy.integrate import solve_bvp

    from flexwarp.verify.tendon_rod import _rates

    kse, kbt, e1 = stiffness[:3, :3], stiffness[3:, 3:], np.array([1.0, 0.0, 0.0])
    sig = np.linspace(0, 1, 41)
    y = np.zeros((36, sig.size))
    y[0], y[18] = mid * sig, mid + (length - mid) * sig
    for o in (0, 18):
        y[o + 3 : o + 12], y[o + 12] = np.eye(3).reshape(-1, 1), 1.0
    for j in range(1, steps + 1):
        tk, fk = tension * j / steps, np.asarray(tip_force) * j / steps

        def fun(sg, yy, tk=tk):
            return np.vstack([mid * _rates(mid * sg, yy[:18], kse, kbt, [(tk, route)]),
                              (length - mid) * _rates(mid + (length - mid) * sg, yy[18:], kse, kbt, [])])

        def bc(ya, yb, tk=tk, fk=fk):
            v, u = yb[12:15], yb[15:18]
            rr, rd, _ = (x[0] for x in route(np.array([mid])))
            t = np.cross(u, rr) + rd + v
            t /= np.linalg.norm(t)
            return np.concatenate([ya[:3], ya[3:12] - np.eye(3).reshape(-1), ya[18:30] - yb[:12],
                                   kse @ (v - e1) - kse @ (ya[30:33] - e1) + tk * t,
                                   kbt @ u - kbt @ ya[33:36] + np.cross(rr, tk * t),
                                   kse @ (yb[30:33] - e1) - yb[21:30].reshape(3, 3).T @ fk, kbt @ yb[33:36]])

        sol = solve_bvp(fun, bc, sig, y, tol=1e-9, max_nodes=50000)
        assert sol.success, sol.message
        sig, y = sol.x, sol.y
    return y[0:3, -1], y[18:21, -1]


def test_tendon_ending_mid_beam_under_a_tip_load_converges_to_a_two_segment_rod_bvp():
    """A straight tendon terminating at mid-length plus a dead tip load across the bending plane: the mid node
    and the tip converge at order 2 to the Rucker-Webster rod with the termination's point load at s = L/2."""
    from flexwarp.verify.tendon_rod import HelicalRoute

    length, r, t, force = 0.4, 0.006, 0.3, np.array([0.0, 0.0, -0.03])
    p_mid, p_tip = two_segment_tendon_rod(length, length / 2, ROD.stiffness(SILICONE), t,
                                          HelicalRoute(r, 0.0, 0.0, length), force)
    err = []
    for n in (6, 12):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        beam = b.add_beam((0, 0, 0), (length, 0, 0), n, ROD, SILICONE)
        b.add_joint("rigid", None, beam.first)
        b.add_tendon(beam, offset=(r, 0.0), end=beam.nodes[n // 2], tension=t)
        b.add_load(beam.last, force=force)
        model, state = b.finalize()
        solve_static(model, state, load_steps=8, max_iter=100)
        pos = state.positions[0]
        err.append([np.linalg.norm(pos[-1] - p_tip), np.linalg.norm(pos[n // 2] - p_mid)])
    err = np.array(err)
    assert p_tip[1] > 0.01 and p_tip[2] < -0.07  # both loads matter
    assert np.all(err[1] < 1.5e-4) and np.all((err[0] / err[1] > 3.7) & (err[0] / err[1] < 4.3)), err
    # measured: tip 5.27e-4, 1.32e-4; mid node 2.72e-4, 6.8e-5
