"""Independent checks of the issue-17 and issue-15 capabilities (helper Q3): statics by line search on a tip
moment rolling a cantilever into circles (exact for the SE(3) element's constant-curvature interpolation),
a batch whose instances need different load levels; joint spring-dampers and initial rates against the closed-form
(damped) oscillator; scene-file initial rates against the Python API; the retry of Sec. 5.6 bitwise inert where no
instance fails; the ZV/ZVD shapers against a direct simulation of a damped oscillator; nasty scene files."""
import math

import numpy as np
import pytest

from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.sections import Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static


# ---- statics: a tip moment rolls a cantilever into arcs of radius EI / M ----
def moment_cantilever(n, batch=1):
    b = SceneBuilder(gravity=(0, 0, 0))
    k = np.diag([1e4, 1e4 / 2.6, 1e4 / 2.6, 1.0, 1.0, 1.0])  # EI = 1 N m^2, L = 1 m
    beam = b.add_beam((0, 0, 0), (1.0, 0, 0), n, Section.user(k, np.eye(6)), None)
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    b.add_load(beam.last, moment=(0, 0, 2 * math.pi))  # M L / EI = 2 pi at load factor 1: a full circle
    return b, beam


@pytest.mark.parametrize("steps", [1, 3])
def test_tip_moment_rolls_the_cantilever_into_circles_by_line_search(steps, device):
    b, beam = moment_cantilever(8)
    model, state = b.finalize(batch=3, device=device)
    factors = np.array([0.25, 1.0, 2.0])  # M L / EI = pi / 2, 2 pi (closed circle), 4 pi (wound twice)
    state.load_factor.assign(factors)
    res = solve_static(model, state, load_steps=steps, method="line_search")
    assert res.converged.all() and np.all(state.status.numpy() == 0)
    assert max(int(i.max()) for i in res.iterations) <= 10
    pos = state.pose.numpy()[:, :, :3, 3]
    s = np.linspace(0.0, 1.0, 9)
    for i, lam in enumerate(factors):
        kappa = 2 * math.pi * lam  # exact arc: x = sin(kappa s) / kappa, y = (1 - cos(kappa s)) / kappa
        ref = np.stack([np.sin(kappa * s) / kappa, (1 - np.cos(kappa * s)) / kappa, 0 * s], axis=1)
        np.testing.assert_allclose(pos[i], ref, atol=1e-10)
        rot = state.pose.numpy()[i, beam.last, :3, :3]
        c, sn = math.cos(kappa), math.sin(kappa)
        np.testing.assert_allclose(rot, [[c, -sn, 0], [sn, c, 0], [0, 0, 1]], atol=1e-10)


# ---- joint spring-dampers and initial rates: m x'' + c x' + k x = 0, x(0) = x0, x'(0) = v0 ----
def damped_closed_form(t, m, c, k, x0, v0):
    sigma, wd = c / (2 * m), math.sqrt(k / m - (c / (2 * m)) ** 2)
    return np.exp(-sigma * t) * (x0 * np.cos(wd * t) + (v0 + sigma * x0) / wd * np.sin(wd * t))


def run_coordinate(build, h, t_end, device, coord=0):
    model, state = build(device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.9, atol=1e-13, rtol=1e-13))
    sim.initialize(state)
    qs = [state.q.numpy()[0, coord]]
    for _ in range(int(round(t_end / h))):
        sim.step(state)
        qs.append(state.q.numpy()[0, coord])
    assert np.all(state.status.numpy() == 0)
    return np.arange(len(qs)) * h, np.array(qs)


M_S, K_S, C_S, V0 = 2.0, 50.0, 1.2, 0.4  # kg, N/m, N s/m, m/s: omega = 5 rad/s, sigma = 0.3 1/s


def damped_slider(device):
    """A body on a damped prismatic spring along an oblique axis, gravity across it, started at q = 0 with an
    initial rate V0: q(t) = exp(-c t / 2m) V0 / wd sin(wd t)."""
    b = SceneBuilder(gravity=(0, 0, -9.81))
    body = b.add_body(M_S, [0.1, 0.2, 0.3], position=(0.3, 0.1, 0.0))
    axis = np.array([1.0, 2.0, 0.0]) / math.sqrt(5.0)  # horizontal: gravity does no work along it
    b.add_joint("prismatic", None, body, position=(0.3, 0.1, 0.0), axis=axis, stiffness=K_S, damping=C_S,
                initial_rate=V0)
    return b.finalize(device=device)


def test_damped_prismatic_spring_with_initial_rate_matches_the_damped_oscillator(device):
    errs = []
    for h in (0.02, 0.01, 0.005):
        ts, qs = run_coordinate(damped_slider, h, 2.0, device)
        errs.append(np.abs(qs - damped_closed_form(ts, M_S, C_S, K_S, 0.0, V0)).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 1.8), (errs, orders)
    assert errs[-1] < 2e-3 * V0 / 5.0
    # the decay rate c / 2m from successive maxima (one damped period apart)
    ts, qs = run_coordinate(damped_slider, 0.002, 4.0, device)
    peaks = np.nonzero((qs[1:-1] > qs[:-2]) & (qs[1:-1] >= qs[2:]))[0] + 1
    wd = math.sqrt(K_S / M_S - (C_S / (2 * M_S)) ** 2)
    rate = np.log(qs[peaks[0]] / qs[peaks[1]]) / (2 * math.pi / wd)
    assert rate == pytest.approx(C_S / (2 * M_S), rel=1e-3)


J_SPH, K_SPH = (0.02, 0.05, 0.08), (0.8, 3.0, 1.5)  # kg m^2 and N m/rad per axis


def spherical_spring(device, rates=(0.01, -0.02, 0.015)):
    """A body centred on a spherical joint with a spring on each coordinate, started at rest pose with small
    rates: each axis a torsional oscillator of frequency sqrt(k_i / J_i) to first order."""
    b = SceneBuilder(gravity=(0, 0, -9.81))
    body = b.add_body(1.0, list(J_SPH), position=(0, 0, 0))
    b.add_joint("spherical", None, body, position=(0, 0, 0), stiffness=list(K_SPH), initial_rate=list(rates))
    return b.finalize(device=device)


def test_spherical_joint_spring_small_angle_frequencies(device):
    h, t_end = 0.005, 2.0
    model, state = spherical_spring(device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.9, atol=1e-14, rtol=1e-13))
    sim.initialize(state)
    qs = [state.q.numpy()[0].copy()]
    for _ in range(int(round(t_end / h))):
        sim.step(state)
        qs.append(state.q.numpy()[0].copy())
    qs, ts = np.array(qs), np.arange(len(qs)) * h
    rates = (0.01, -0.02, 0.015)
    for i in range(3):
        w = math.sqrt(K_SPH[i] / J_SPH[i])
        ref = rates[i] / w * np.sin(w * ts)  # amplitude v0 / omega
        amp = abs(rates[i]) / w
        # generalized alpha's phase error (w h)^2 / 12 per radian and the coupling of the axes (second order
        # in the amplitude) bound the difference
        assert np.abs(qs[:, i] - ref).max() < amp * (0.02 + (w * h) ** 2 * w * t_end / 12 * 1.5), i


# ---- initial rates: a scene file and the Python API give the same State ----
RATE_SCENE = """
[scene]
name = "rates"
gravity = [0.0, 0.0, -9.81]

[[beam]]
name = "arm"
start = [0.0, 0.0, 0.0]
end = [0.6, 0.0, 0.0]
elements = 2
section = { type = "rectangle", width = 0.03, height = 0.02 }
material = { E = 2e9, nu = 0.3, rho = 1200.0 }

[[body]]
name = "tip"
mass = 0.4
inertia = [0.001, 0.002, 0.003]
position = [0.7, 0.0, 0.0]

[[joint]]
type = "revolute"
parent = "ground"
child = "arm.start"
position = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
qdot_init = 1.5

[[joint]]
type = "cylindrical"
parent = "arm.end"
child = "tip"
position = [0.6, 0.0, 0.0]
axis = [1.0, 0.0, 0.0]
qdot_init = [-2.0, 0.3]
stiffness = [4.0, 30.0]
rest = [0.1, 0.0]
"""


def test_scene_file_initial_rates_give_the_python_api_state(device):
    from flexwarp.io.scene_loader import load_scene
    from flexwarp.sections import Material

    b_file, _, _ = load_scene(RATE_SCENE)
    _, s_file = b_file.finalize(device=device)
    b = SceneBuilder(gravity=(0, 0, -9.81))
    tip = b.add_body(0.4, [0.001, 0.002, 0.003], position=(0.7, 0, 0))  # the loader adds bodies first
    beam = b.add_beam((0, 0, 0), (0.6, 0, 0), 2, Section.rectangle(0.03, 0.02), Material(E=2e9, nu=0.3, rho=1200.0))
    b.add_joint("revolute", None, beam.first, position=(0, 0, 0), axis=(0, 0, 1), initial_rate=1.5)
    j = b.add_joint("cylindrical", beam.last, tip, position=(0.6, 0, 0), axis=(1, 0, 0), stiffness=[4.0, 30.0],
                    rest=[0.1, 0.0])
    b.set_joint_rate(j, [-2.0, 0.3])
    _, s_api = b.finalize(device=device)
    a, f = s_api.to_numpy(), s_file.to_numpy()
    for name in a:
        np.testing.assert_array_equal(a[name], f[name], err_msg=name)
    # independent: the tip body's twist. Cylindrical coordinates are (slide, turn) along the joint frame's z, the
    # world x: the child slides at -2 m/s and turns at 0.3 rad/s, on top of the arm's rigid turn at 1.5 rad/s about
    # world z at r = 0.7 m.
    v = a["v"][0, 6 * tip : 6 * tip + 6]  # body-frame [u; w] (the body is not rotated: world axes)
    np.testing.assert_allclose(v, [-2.0, 1.5 * 0.7, 0.0, 0.3, 0.0, 1.5], atol=1e-12)


# ---- the retry of a failed step (Sec. 5.6) leaves a run that never fails bit for bit unchanged ----
def test_retry_is_bitwise_inert_when_no_instance_fails(device):
    outs = []
    for retry in (True, False):
        model, state = damped_slider(device)
        sim = GeneralizedAlpha(model, SolverOptions(dt=0.01, rho_inf=0.8), retry=retry)
        sim.initialize(state)
        for _ in range(50):
            sim.step(state)
        assert np.all(state.status.numpy() == 0)
        outs.append(state.to_numpy())
    for name in outs[0]:
        np.testing.assert_array_equal(outs[0][name], outs[1][name], err_msg=name)


# ---- statics with a joint: a beam on a revolute hinge with a torsional spring, a tip moment ----
@pytest.mark.parametrize("method", ["line_search", "arc_length"])
def test_hinge_spring_and_beam_under_a_tip_moment_match_the_closed_form(method, device):
    """The moment M is carried by the hinge spring (k (theta - rest) = M) and bends the beam into an arc of
    curvature M / EI: the nodes lie on that arc turned by theta (exact for the SE(3) element)."""
    k_hinge, rest, moment, n = 4.0, 0.2, 2.0, 6
    b = SceneBuilder(gravity=(0, 0, 0))
    k = np.diag([1e4, 1e4 / 2.6, 1e4 / 2.6, 1.0, 1.0, 1.0])
    b.add_beam((0, 0, 0), (1.0, 0, 0), n, Section.user(k, np.eye(6)), None)
    b.add_joint("revolute", None, 0, position=(0, 0, 0), axis=(0, 0, 1), stiffness=k_hinge, rest=rest)
    b.add_load(n, moment=(0, 0, moment))
    model, state = b.finalize(device=device)
    res = solve_static(model, state, load_steps=4, method=method)
    assert res.converged.all()
    theta = rest + moment / k_hinge
    assert state.q.numpy()[0, 0] == pytest.approx(theta, abs=1e-12)
    s = np.linspace(0.0, 1.0, n + 1)
    arc = np.stack([np.sin(moment * s), 1 - np.cos(moment * s)], axis=1) / moment
    turn = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    np.testing.assert_allclose(state.pose.numpy()[0, :, :2, 3], arc @ turn.T, atol=1e-12)


# ---- ZV / ZVD shapers on a damped oscillator, against SciPy's ODE solve ----
def shaped_step_residual(shaper, omega, zeta, t_after=3.0):
    """x'' + 2 zeta omega x' + omega^2 x = omega^2 u(t), u the shaped unit step, integrated by SciPy piecewise
    between impulses; returns the amplitude of x - 1 after the last impulse, measured at t_N by fitting
    exp(-sigma (t - t_N)) (a cos + b sin)(omega_d (t - t_N)) to the samples."""
    from scipy.integrate import solve_ivp

    times, amps = list(shaper.times), list(shaper.amplitudes)
    y, u = np.zeros(2), 0.0
    edges = times + [times[-1] + t_after]
    for i in range(len(times)):
        u += amps[i]
        f = (lambda uu: lambda t, s: [s[1], omega ** 2 * (uu - s[0]) - 2 * zeta * omega * s[1]])(u)
        t_eval = np.linspace(edges[i], edges[i + 1], 400) if i == len(times) - 1 else None
        sol = solve_ivp(f, (edges[i], edges[i + 1]), y, rtol=1e-12, atol=1e-14, method="DOP853", t_eval=t_eval)
        y = sol.y[:, -1]
    tau = sol.t - times[-1]
    wd, sigma = omega * math.sqrt(1 - zeta ** 2), zeta * omega
    basis = np.exp(-sigma * tau)[:, None] * np.stack([np.cos(wd * tau), np.sin(wd * tau)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, sol.y[0] - 1.0, rcond=None)
    return math.hypot(*coef)


@pytest.mark.parametrize("zeta", [0.0, 0.1])
def test_shapers_leave_no_residual_at_design_and_residual_ratio_matches_the_ode(zeta):
    from flexwarp.control.shapers import residual_ratio, zv, zvd

    f = 1.3  # Hz
    w = 2 * math.pi * f
    unshaped = shaped_step_residual(zv(f, zeta).__class__(np.array([0.0]), np.array([1.0])), w, zeta)
    for make in (zv, zvd):
        sh = make(f, zeta)
        assert shaped_step_residual(sh, w, zeta) < 1e-8 * unshaped  # zero vibration at the design point
        for mis in (0.8, 1.25):  # a mismatched plant: V against a unit step at the last impulse time
            measured = shaped_step_residual(sh, mis * w, zeta) / shaped_step_residual(
                sh.__class__(np.array([0.0]), np.array([1.0])), mis * w, zeta)
            assert float(residual_ratio(sh, mis * w, zeta)) == pytest.approx(measured, rel=1e-6)
    # ZVD is flat at the design point: V ~ (delta omega)^2 x const for ZV, ~ (delta omega)^2 for ZVD -> ratio
    small = 1.02 * w
    assert shaped_step_residual(zvd(f, zeta), small, zeta) < 0.05 * shaped_step_residual(zv(f, zeta), small, zeta)


# ---- Replicator: heterogeneous plants, K = 1 and K = 4 ----
def slider_builder(mass, stiffness, rate):
    b = SceneBuilder(gravity=(0, 0, -9.81))
    body = b.add_body(mass, [0.1, 0.2, 0.3], position=(0.0, 0.0, 0.0))
    b.add_joint("prismatic", None, body, position=(0, 0, 0), axis=(1, 0, 0), stiffness=stiffness, damping=0.3,
                initial_rate=rate)
    return b


@pytest.mark.parametrize("k", [1, 4])
def test_replicator_copies_a_heterogeneous_plant_batch_and_the_copies_step_like_their_plants(k, device):
    from dataclasses import fields

    from flexwarp.builder import finalize_batch
    from flexwarp.control.replicate import Replicator

    params = [(1.0, 10.0, 0.5), (2.5, 40.0, -0.2), (0.7, 3.0, 1.1)]
    plant_m, plant = finalize_batch([slider_builder(*p) for p in params], device=device)
    ctrl_m, ctrl = finalize_batch([slider_builder(*p) for p in params for _ in range(k)], device=device)
    opts = SolverOptions(dt=0.01, rho_inf=0.8)
    sim_p, sim_c = GeneralizedAlpha(plant_m, opts), GeneralizedAlpha(ctrl_m, opts)
    sim_p.initialize(plant)
    sim_c.initialize(ctrl)
    for _ in range(7):
        sim_p.step(plant)
    rep = Replicator(plant, ctrl, k)
    rep(plant, ctrl)
    for f in fields(plant):
        a, c = getattr(plant, f.name).numpy(), getattr(ctrl, f.name).numpy()
        np.testing.assert_array_equal(np.repeat(a, k, axis=0), c, err_msg=f.name)
    for _ in range(5):
        sim_p.step(plant)
        sim_c.step(ctrl)
    for name in ("pose", "q", "v", "vdot", "a", "lam"):
        a, c = getattr(plant, name).numpy(), getattr(ctrl, name).numpy()
        np.testing.assert_array_equal(np.repeat(a, k, axis=0), c, err_msg=name)
    assert len({float(x) for x in plant.q.numpy()[:, 0]}) == 3  # the plants do differ


# ---- MPPI on a 1-D double integrator: the iterated update reaches the LQ optimum ----
H_DI, DT_DI, R_DI = 10, 0.1, 0.1


class DoubleIntegratorRollouts:
    """What MPPI asks of a Rollouts (p, k, n_inputs, cost_t, evaluate) for x'' = u in torch (semi-implicit:
    x <- x + dt v, then v <- v + dt u), cost sum_t (x_t - target_t)^2 + r u_t^2."""

    def __init__(self, x0, k):
        self.x0 = torch_tensor(x0)
        self.p, self.k, self.n_inputs = len(x0), k, 1
        self.cost_t = torch_tensor(np.zeros(self.p * k))

    def evaluate(self, u, targets, hold):
        x = self.x0[:, None, 0].expand(self.p, self.k).clone()
        v = self.x0[:, None, 1].expand(self.p, self.k).clone()
        cost = 0.0 * x
        for t in range(u.shape[2]):
            x = x + DT_DI * v
            v = v + DT_DI * u[:, :, t, 0]
            cost = cost + (x - targets[:, None, t, 0]) ** 2 + R_DI * u[:, :, t, 0] ** 2
        return cost


def torch_tensor(a):
    import torch

    return torch.as_tensor(np.asarray(a, dtype=np.float64))


def lq_optimum(x0):
    """Least squares: x_t = x0 + t dt v0 + dt^2 sum_{j < t-1} (t - 1 - j) u_j, minimise |x|^2 + r |u|^2."""
    a = np.array([[DT_DI ** 2 * (t - 1 - j) if j < t - 1 else 0.0 for j in range(H_DI)] for t in range(1, H_DI + 1)])
    free = np.array([x0[0] + t * DT_DI * x0[1] for t in range(1, H_DI + 1)])
    stacked = np.vstack([a, math.sqrt(R_DI) * np.eye(H_DI)])
    return np.linalg.lstsq(stacked, -np.concatenate([free, np.zeros(H_DI)]), rcond=None)[0]


def test_mppi_reaches_the_lq_optimum_of_a_double_integrator_per_plant():
    import torch

    from flexwarp.control.mppi import MPPI

    x0 = [[1.0, 0.0], [-0.5, 2.0]]  # two plants, each its own optimum
    ro = DoubleIntegratorRollouts(x0, 1024)
    mp = MPPI(ro, horizon=H_DI, hold=1, sigma=0.5, u_limit=100.0, temperature=0.1, seed=1)
    tg = torch.zeros((2, H_DI, 3), dtype=torch.float64)
    for _ in range(100):
        u0 = mp(tg)
        mp.u_nom = torch.cat([u0[:, None], mp.u_nom[:, :-1]], dim=1)  # undo the shift: the same problem again
    ref = np.stack([lq_optimum(x) for x in x0])
    assert np.abs(mp.u_nom[:, :, 0].numpy() - ref).max() < 0.05 * np.abs(ref).max()
    best = ro.evaluate(torch_tensor(ref)[:, None, :, None].expand(2, ro.k, H_DI, 1), tg, 1)[:, 0]
    got = ro.evaluate(mp.u_nom[:, None].expand(2, ro.k, H_DI, 1), tg, 1)[:, 0]
    assert torch.all(got < best * (1 + 1e-3)) and torch.all(got >= best * (1 - 1e-12))


# ---- statics under the inputs the load factor scales (tendons, follower moments, rest strains) ----
def input_cantilever(kind, n=8):
    b = SceneBuilder(gravity=(0, 0, 0))
    k = np.diag([1e4, 1e4 / 2.6, 1e4 / 2.6, 1.0, 1.0, 1.0])  # EI = 1 N m^2, L = 1 m
    beam = b.add_beam((0, 0, 0), (1.0, 0, 0), n, Section.user(k, np.eye(6)), None)
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    if kind == "rest":
        b.add_rest_strain(beam, components=("kappa_z",), initial=[math.pi])  # curls into a half circle
    elif kind == "tendon":
        b.add_tendon(beam, offset=(0.01, 0.0), tension=50.0)  # a pure moment T e = 0.5 N m on the clamped beam
    else:
        b.add_follower_moment(beam, components=("m_z",), initial=[6.0])  # mu = 6 N m/m
    return b, beam


@pytest.mark.parametrize("method", ["line_search", "arc_length"])
@pytest.mark.parametrize("kind,curvature,stretch", [("rest", math.pi, 1.0), ("tendon", 0.5, 1 - 50.0 / 1e4)])
def test_rest_strain_and_tendon_statics_are_exact_arcs(kind, curvature, stretch, method, device):
    """Regression (Q3): arc length took dr/dlambda from the dead node loads alone, so a scene loaded only by a
    tendon, rest strain or follower moment was declared 'unloaded' and returned the undeformed beam as
    converged. The tendon also compresses the beam by T / EA: the arc is shortened by that strain."""
    b, beam = input_cantilever(kind)
    model, state = b.finalize(device=device)
    res = solve_static(model, state, load_steps=4, method=method)
    assert res.converged.all()
    s = np.linspace(0.0, 1.0, 9)
    arc = np.stack([np.sin(curvature * s), 1 - np.cos(curvature * s)], axis=1) / curvature * stretch
    np.testing.assert_allclose(state.pose.numpy()[0, :, :2, 3], arc, atol=1e-9)


@pytest.mark.parametrize("method", ["line_search", "arc_length"])
def test_uniform_follower_moment_matches_the_quadrature_at_order_two(method, device):
    """A uniform distributed moment mu (no force anywhere): M(s) = mu (L - s), theta(s) = mu (s - s^2 / 2) / EI.
    The lumped element moments make each element an exact arc of the curvature at its midpoint, so the tip angle
    mu L^2 / 2 EI is exact and the positions converge at order 2 to the quadrature of (cos, sin) theta."""
    from scipy.integrate import quad

    mu = 6.0
    ref = np.array([quad(lambda s, f=f: f(mu * (s - s * s / 2)), 0, 1, epsabs=1e-13)[0] for f in (math.cos, math.sin)])
    errs = []
    for n in (8, 16):
        b, beam = input_cantilever("moment", n)
        model, state = b.finalize(device=device)
        assert solve_static(model, state, load_steps=3, method=method).converged.all()
        tip = state.pose.numpy()[0, beam.last]
        assert math.atan2(tip[1, 0], tip[0, 0]) == pytest.approx(mu / 2, abs=1e-12)
        errs.append(np.abs(tip[:2, 3] - ref).max())
    assert errs[1] < 2e-3 and 3.9 < errs[0] / errs[1] < 4.1, errs


def test_initial_rates_of_a_revolute_screw_chain_give_the_rigid_twists(device):
    """Revolute (rate w1 about world z, at q_init = 0.4) then screw (rate w2, pitch p, along the turned link):
    body 1 turns at w1 z, v = w1 z x p1; body 2 at w1 z + w2 a, v = w1 z x p2 + p w2 a (world), both given in
    the body frames."""
    from flexwarp import se3np

    w1, w2, q1, pitch = 1.3, -0.7, 0.4, 0.05
    rot = se3np.so3_exp(np.array([0, 0, q1]))
    p1, pj, p2 = (rot @ np.array([x, 0.0, 0.0]) for x in (0.5, 1.0, 1.5))
    b = SceneBuilder(gravity=(0, 0, 0))
    b1 = b.add_body(1.0, [0.01, 0.02, 0.03], position=p1, rotation=rot)
    b2 = b.add_body(1.0, [0.01, 0.02, 0.03], position=p2, rotation=rot)
    b.add_joint("revolute", None, b1, position=(0, 0, 0), axis=(0, 0, 1), q_init=[q1], initial_rate=w1)
    a = rot @ np.array([1.0, 0, 0])
    b.add_joint("screw", b1, b2, position=pj, axis=a, pitch=pitch, initial_rate=w2)
    _, state = b.finalize(device=device)
    v = state.v.numpy()[0]
    z = np.array([0, 0, 1.0])
    om1, om2 = w1 * z, w1 * z + w2 * a
    vel1, vel2 = np.cross(om1, p1), np.cross(w1 * z, p2) + pitch * w2 * a
    np.testing.assert_allclose(v[:6], np.concatenate([rot.T @ vel1, rot.T @ om1]), atol=1e-14)
    np.testing.assert_allclose(v[6:12], np.concatenate([rot.T @ vel2, rot.T @ om2]), atol=1e-14)
    np.testing.assert_array_equal(v[12:], [w1, w2])


# ---- the retry (Sec. 5.6) engaged: the answer still converges at order 2 as h -> 0 ----
def spinning_beam_tip(h, device, t_end=0.4):
    """A stiff steel-like beam on a hinge, spun up by an initial joint rate of 8 rad/s under gravity: at h = 0.05
    the first step's ordinary solve fails (50 iterations) and is retried; at h <= 0.025 it is not."""
    from flexwarp.sections import Material

    b = SceneBuilder(gravity=(0, 0, -9.81))
    beam = b.add_beam((0, 0, 0), (1.0, 0, 0), 4, Section.circle(0.02), Material(E=2e9, nu=0.3, rho=1000.0))
    b.add_joint("revolute", None, beam.first, position=(0, 0, 0), axis=(0, 1, 0), initial_rate=8.0)
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, max_iter=50))
    sim.initialize(state)
    iters = []
    for _ in range(int(round(t_end / h))):
        sim.step(state)
        iters.append(int(state.newton_iters.numpy()[0]))
    assert state.status.numpy()[0] == 0
    return state.positions[0, -1].copy(), iters


def test_a_retried_step_keeps_the_order_two_convergence(device):
    ref, _ = spinning_beam_tip(0.0025, device)
    tip_c, it_c = spinning_beam_tip(0.05, device)
    tip_f, it_f = spinning_beam_tip(0.025, device)
    assert it_c[0] > 50 and max(it_c[1:]) <= 50  # the first step was retried, the rest were not
    assert max(it_f) <= 50
    e_c, e_f = np.abs(tip_c - ref).max(), np.abs(tip_f - ref).max()
    assert e_c < 0.03 and 3.0 < e_c / e_f < 5.5, (e_c, e_f)  # measured 0.0224, 0.0054: order 2.04


# ---- statics with contact: a cantilever's tip pressed on the ground ----
@pytest.mark.parametrize("method", ["line_search", "arc_length"])
def test_cantilever_pressed_on_the_ground_matches_the_spring_in_parallel(method, device):
    """Tip sphere (radius r) a gap g above the ground, tip load P down: with the discrete beam's own tip
    compliance c (the same beam without contact, linear at these loads) and the penalty's linear branch
    N = k (delta - delta_0 / 2), P = w / c + k (w - g - delta_0 / 2) gives the tip deflection w."""
    p, gap, r, kc, d0 = 3e-3, 5e-4, 0.01, 100.0, 1e-5

    def deflection(contact):
        b = SceneBuilder(gravity=(0, 0, 0))
        k = np.diag([1e4, 1e4 / 2.6, 1e4 / 2.6, 1.0, 1.0, 1.0])
        beam = b.add_beam((0, 0, 0), (1.0, 0, 0), 8, Section.user(k, np.eye(6)), None)
        b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
        b.add_load(beam.last, force=(0, 0, -p))
        if contact:
            b.add_contact(beam.last, b.add_ground(point=(0, 0, -gap - r)), kc, radius=r, smoothing=d0)
        model, state = b.finalize(device=device)
        assert solve_static(model, state, load_steps=2, method=method).converged.all()
        return -state.pose.numpy()[0, beam.last, 2, 3]

    compliance = deflection(False) / p
    assert compliance == pytest.approx(1 / 3 + 2.6e-4, rel=5e-3)  # Timoshenko tip compliance, 8 elements
    w = deflection(True)
    assert w - gap > d0  # on the penalty's linear branch
    assert w == pytest.approx((p + kc * (gap + d0 / 2)) / (1 / compliance + kc), rel=1e-6)  # measured 2.2e-8


def test_globalised_statics_refuse_bad_settings_in_one_line(device):
    """Regression (Q3): max_iter 2.5 escaped as a TypeError from arc length; max_iter 0, tol <= 0 or NaN, psi NaN,
    max_steps 0 ran and reported a failure; load_steps True and mixed 'no' were taken."""
    b, _ = moment_cantilever(8)  # (2 elements would turn pi each at the full circle: the log map's singularity)
    model, state = b.finalize(device=device)
    bad = [({"load_steps": True}, "load_steps"), ({"max_iter": 2.5}, "max_iter"), ({"max_iter": 0}, "max_iter"),
           ({"tol": 0.0}, "tol"), ({"tol": float("nan")}, "tol"), ({"mixed": "no"}, "mixed")]
    for method in ("line_search", "arc_length"):
        for kwargs, key in bad + ([({"continuation": 1}, "continuation")] if method == "line_search" else
                                  [({"psi": float("nan")}, "psi"), ({"max_steps": 0}, "max_steps"),
                                   ({"target_iterations": 0}, "target_iterations")]):
            with pytest.raises(InputError, match=f"solve_static: {key} must be") as e:
                solve_static(model, state, method=method, **kwargs)
            assert "\n" not in str(e.value)
    assert solve_static(model, state, method="arc_length", max_steps=None, psi=0).converged.all()


def test_rho_inf_one_warns_once_with_joints_only(device):
    import warnings

    from flexwarp.solver.options import UndampedConstraintWarning

    for joint, rho, expected in ((True, 1.0, 1), (True, 0.9, 0), (False, 1.0, 0)):
        b = SceneBuilder(gravity=(0, 0, -9.81))
        node = b.add_body(1.0, [1e-3, 1e-3, 1e-3], position=(1.0, 0, 0))
        if joint:
            b.add_joint("revolute", None, node, position=(0, 0, 0), axis=(0, 1, 0))
        model, state = b.finalize(device=device)
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            sim = GeneralizedAlpha(model, SolverOptions(dt=0.01, rho_inf=rho))
            sim.initialize(state)
            sim.step(state)
        hits = [w for w in got if issubclass(w.category, UndampedConstraintWarning)]
        assert len(hits) == expected, (joint, rho)
        assert all("\n" not in str(w.message) and "stability" in str(w.message) for w in hits)


# ---- hand-made nasty scene files: one line naming file and field ----
NASTY_BASE = RATE_SCENE + """
[solver]
dt = 0.01
t_end = 1.0
"""
NASTY = [
    ("qdot_init = 1.5", "qdot_init = " + "[" * 200 + "]" * 200, "qdot_init", "nesting"),
    ("qdot_init = 1.5", "qdot_init = " + "7" * 400, "qdot_init", "digits"),
    ("qdot_init = 1.5", "qdot_init = 1e400", "qdot_init", "finite"),
    ("qdot_init = 1.5", 'qdot_init = "fast"', "qdot_init", "a number"),
    ("qdot_init = 1.5", "qdot_init = [1.0, 2.0]", "qdot_init", "list of 1"),
    ("stiffness = [4.0, 30.0]", "stiffness = [4.0, nan]", "stiffness", "finite"),
    ("stiffness = [4.0, 30.0]", "stiffness = [4.0, -30.0]", "stiffness", ">= 0"),
    ("rest = [0.1, 0.0]", "rest = [0.1, 1e-320]", "rest", "magnitude"),
    ("dt = 0.01", "dt = 5e-324", "dt", "magnitude"),
    ("t_end = 1.0", "t_end = 1e7", "dt", "steps"),
    ("elements = 2", "elements = -2", "elements", ""),
    ("elements = 2", "elements = 99999999", "beam[0]", "nodes"),
    ("qdot_init = 1.5", '"q\u00e9t" = 1.5', "q\u00e9t", "unknown key"),
    ("qdot_init = 1.5", '"qdot\\u0000\\n_init" = 1.5', "qdot", "unknown key"),  # NUL and break shown escaped
    ("qdot_init = 1.5", '"qdot\\u202e_init" = 1.5', "qdot", "unknown key"),  # a bidi override shown escaped
]


@pytest.mark.parametrize("old,new,field,words", NASTY)
def test_nasty_scene_files_give_one_line_naming_file_and_field(old, new, field, words, tmp_path):
    from flexwarp.io.scene_loader import load_scene

    assert old in NASTY_BASE
    path = tmp_path / "nasty.toml"
    path.write_text(NASTY_BASE.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(InputError) as e:
        b, _, _ = load_scene(str(path))
        b.finalize()
    msg = str(e.value)
    assert "\n" not in msg and "\x00" not in msg and "\u202e" not in msg and msg.startswith(str(path)), msg
    assert field in msg and words in msg, msg


def test_spherical_initial_rate_at_a_turned_q_init_matches_finite_differences(device):
    """Rotation-vector coordinates at q0 != 0: the body's angular velocity is d exp(q) / dt exp(q0)^T (world, here
    also the body frame), by central differences of so3_exp along qdot; its centre at p moves at w x p."""
    from flexwarp import se3np

    q0, qd, p = np.array([0.5, -0.3, 0.8]), np.array([1.0, 2.0, -0.5]), np.array([0.2, 0.1, 0.0])
    b = SceneBuilder(gravity=(0, 0, 0))
    body = b.add_body(1.0, [0.01, 0.02, 0.03], position=p)
    b.add_joint("spherical", None, body, position=(0, 0, 0), q_init=q0, initial_rate=qd)
    _, state = b.finalize(device=device)
    eps = 1e-6
    spin = (se3np.so3_exp(q0 + eps * qd) - se3np.so3_exp(q0 - eps * qd)) / (2 * eps) @ se3np.so3_exp(q0).T
    w = np.array([spin[2, 1], spin[0, 2], spin[1, 0]])
    np.testing.assert_allclose(state.v.numpy()[0, :6], np.concatenate([np.cross(w, p), w]), atol=1e-9)


def test_a_two_mode_shaper_leaves_no_residual_on_either_mode():
    from flexwarp.control.shapers import zv, zvd

    two = zv(0.9, 0.05).then(zvd(2.7, 0.02))
    assert two.amplitudes.sum() == pytest.approx(1.0, abs=1e-15) and np.all(np.diff(two.times) >= 0)
    assert two.duration == pytest.approx(zv(0.9, 0.05).duration + zvd(2.7, 0.02).duration, abs=1e-15)
    step = two.__class__(np.array([0.0]), np.array([1.0]))
    for f, zeta in ((0.9, 0.05), (2.7, 0.02)):
        w = 2 * math.pi * f
        assert shaped_step_residual(two, w, zeta) < 1e-8 * shaped_step_residual(step, w, zeta)


class PoisonedRollouts(DoubleIntegratorRollouts):
    """Two of the rollouts fail with a NaN and an infinite cost."""

    def evaluate(self, u, targets, hold):
        cost = super().evaluate(u, targets, hold)
        cost[:, 5], cost[:, 7] = float("nan"), float("inf")
        return cost


def test_mppi_ignores_failed_rollouts_instead_of_poisoning_the_nominal():
    """Regression (Q3): one NaN (or infinite) rollout cost made the softmax weights NaN, so the plant's nominal
    sequence, and every later control of that plant, became NaN."""
    import torch

    from flexwarp.control.mppi import MPPI, mppi_update

    x0 = [[1.0, 0.0], [-0.5, 2.0]]
    mp = MPPI(PoisonedRollouts(x0, 1024), horizon=H_DI, hold=1, sigma=0.5, u_limit=100.0, temperature=0.1, seed=1)
    tg = torch.zeros((2, H_DI, 3), dtype=torch.float64)
    for _ in range(100):
        u0 = mp(tg)
        mp.u_nom = torch.cat([u0[:, None], mp.u_nom[:, :-1]], dim=1)
    ref = np.stack([lq_optimum(x) for x in x0])
    assert np.abs(mp.u_nom[:, :, 0].numpy() - ref).max() < 0.05 * np.abs(ref).max()
    u = torch.zeros((1, 2, 1), dtype=torch.float64)  # all rollouts of a plant failed: its nominal is kept
    eps = torch.ones((1, 3, 2, 1), dtype=torch.float64)
    assert torch.equal(mppi_update(u, eps, torch.full((1, 3), float("nan"), dtype=torch.float64), 1.0), u)


def test_finalize_refuses_a_bool_batch_in_one_line(device):
    """Regression (Q3): batch=True passed the integer check (bool is an int) and escaped from Warp as TypeError."""
    from flexwarp.builder import finalize_batch

    b = SceneBuilder()
    b.add_joint("revolute", None, b.add_body(1.0, [0.1, 0.1, 0.1]), stiffness=1.0)
    for call in (lambda: b.finalize(batch=True, device=device), lambda: finalize_batch([b], device, batch=True)):
        with pytest.raises(InputError, match="batch must be an integer >= 1, got True"):
            call()


@pytest.mark.parametrize("rates", [(0.01, -0.012, 0.0), (0.0, 0.0, 0.02)])
def test_planar_joint_springs_small_amplitude_frequencies(rates, device):
    """A body of mass m and inertia Jz on a planar joint (plane normal z, its centre at the joint origin) with
    springs (kx, ky, kt) and small initial rates: each coordinate q_i = v_i / w_i sin(w_i t), w = sqrt(k / m) for
    x and y and sqrt(kt / Jz) for the turn. The slides and the turn are excited apart: through exp of the planar
    twist the position is V(theta) (x, y), whose coupling m x y'' is not small against Jz theta'' here."""
    m, jz, ks = 2.0, 0.05, (8.0, 18.0, 0.2)
    b = SceneBuilder(gravity=(0, 0, -9.81))  # gravity along the plane's normal: carried by the constraint
    body = b.add_body(m, [0.03, 0.04, jz], position=(0, 0, 0))
    b.add_joint("planar", None, body, position=(0, 0, 0), axis=(0, 0, 1), stiffness=list(ks), initial_rate=list(rates))
    model, state = b.finalize(device=device)
    h, t_end = 0.005, 3.0
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.9, atol=1e-14, rtol=1e-13))
    sim.initialize(state)
    qs = [state.q.numpy()[0].copy()]
    for _ in range(int(round(t_end / h))):
        sim.step(state)
        qs.append(state.q.numpy()[0].copy())
    qs, ts = np.array(qs), np.arange(len(qs)) * h
    for i, w in enumerate((math.sqrt(ks[0] / m), math.sqrt(ks[1] / m), math.sqrt(ks[2] / jz))):
        err = np.abs(qs[:, i] - rates[i] / w * np.sin(w * ts)).max()
        if rates[i]:
            assert err < abs(rates[i]) / w * (0.02 + (w * h) ** 2 * w * t_end / 12 * 1.5), (i, err)
    if rates[0] == 0:  # the turn alone leaves the centre at the origin: the slides stay at rest exactly
        assert np.abs(qs[:, :2]).max() < 1e-12
