"""Independent checks of issue 14's capabilities on cases the other derivative tests do not cover:
modes of a pinned-pinned beam (n pi), of a pinned beam under axial tension (omega^2 = (EI k^4 + T k^2)/(rho A)),
the axial and torsional modes of a clamped bar ((2n - 1)/(4 L) sqrt(E/rho), sqrt(G/rho)), a mass on a prismatic
spring and a body on a torsional spring (sqrt(k/m)), their damped eigenvalue, a compound double pendulum (the 2x2
small-oscillation eigenproblem), a heterogeneous batch; linearize at a contact state against finite differences;
`flexwarp modes --static` on every example scene; gradients against central differences of the full simulation
for a contact scene, joint springs (prismatic + torsional), a 210-step horizon with a checkpoint interval that does
not divide it; frozen instances and spherical joints refused."""
import sys

import numpy as np
import pytest
from derivative_cases import TIGHT, arm, central_fd
from harness import Evaluator, config_jacobian_fd
from scipy.linalg import eigh

import flexwarp
from flexwarp.builder import SceneBuilder, finalize_batch
from flexwarp.cli import main
from flexwarp.derivatives import (
    JointCoord,
    NodePoint,
    Param,
    Rollout,
    TrackingCost,
    Velocity,
    gradient,
    point_distance_cost,
    sensitivities,
)
from flexwarp.errors import InputError
from flexwarp.sections import Material, Section
from flexwarp.solver import SolverOptions, solve_static

G = 9.81
MAT = Material(E=2.1e11, nu=0.3, rho=7800.0)
D, L = 0.002, 1.0
AREA, EI = np.pi * D**2 / 4, MAT.E * np.pi * D**4 / 64
RHO_A = MAT.rho * AREA


def pinned_beam(n, device, eps0=None):
    """A round steel rod on spherical joints at both ends (torsion free: one rigid mode). eps0: a rest axial
    strain -eps0 (gamma_x input) pulls it taut, T = E A eps0; the multipliers are set to the reactions."""
    b = SceneBuilder(gravity=(0, 0, 0))
    beam = b.add_beam((0, 0, 0), (L, 0, 0), n, Section.circle(D), MAT)
    b.add_joint("spherical", None, beam.first, position=(0, 0, 0))
    b.add_joint("spherical", None, beam.last, position=(L, 0, 0))
    if eps0 is not None:
        b.add_rest_strain(beam, components=("gamma_x",))
    model, state = b.finalize(device=device)
    if eps0 is not None:
        state.strain_input.assign(np.full(state.strain_input.shape, -eps0))
        lin = flexwarp.linearize(model, state)  # straight and uniform: only the end reactions are unknown
        lam = np.linalg.lstsq(lin.B[0].T, -lin.residual[0], rcond=None)[0]
        state.lam.assign(lam[None])
    return model, state


def order(e1, e2):
    return np.log2(np.abs(e1) / np.abs(e2))


@pytest.mark.parametrize("eps0", [None, 1e-5])
def test_pinned_beam_with_and_without_tension(eps0, device):
    """Pinned-pinned: omega_n^2 = (EI k^4 + T k^2) / (rho A), k = n pi / L (T = 0: beta L = n pi); with
    T L^2 / (pi^2 EI) = 4 the first frequency more than doubles. Each frequency twice (y, z); O(h^2)."""
    t = 0.0 if eps0 is None else MAT.E * AREA * eps0
    k = np.pi * np.arange(1, 4) / L
    ref = np.repeat(np.sqrt((EI * k**4 + t * k**2) / RHO_A) / (2 * np.pi), 2)
    errs = []
    for n in (16, 32):
        model, state = pinned_beam(n, device, eps0)
        md = flexwarp.modes(model, state, count=6)
        assert md.n_rigid[0] == 1 and md.residual_norm[0] < 1e-9
        errs.append(md.frequencies[0] / ref - 1)
    assert np.abs(errs[1]).max() < 4e-3
    assert np.all((order(errs[0], errs[1]) > 1.85) & (order(errs[0], errs[1]) < 2.2))
    if eps0 is not None:
        assert ref[0] > 2.2 * np.sqrt(EI / RHO_A) * k[0] ** 2 / (2 * np.pi)


def test_axial_and_torsional_modes_of_a_clamped_bar(device):
    """Clamped-free bar (d 50 mm, L 0.5 m): f_n = (2n - 1)/(4 L) sqrt(E/rho) axial, sqrt(G/rho) torsion."""
    dt_, lt = 0.05, 0.5
    gmod = MAT.E / (2 * (1 + MAT.nu))
    refs = np.concatenate([(2 * np.arange(1, 3) - 1) / (4 * lt) * np.sqrt(e / MAT.rho) for e in (MAT.E, gmod)])
    errs = []
    for n in (20, 40):
        b = SceneBuilder(gravity=(0, 0, 0))
        beam = b.add_beam((0, 0, 0), (lt, 0, 0), n, Section.circle(dt_), MAT)
        b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
        model, state = b.finalize(device=device)
        f = flexwarp.modes(model, state, count=30).frequencies[0]
        errs.append(np.array([f[np.nanargmin(np.abs(f - r))] / r - 1 for r in refs]))
    assert np.abs(errs[1]).max() < 1e-3
    assert np.all((order(errs[0], errs[1]) > 1.9) & (order(errs[0], errs[1]) < 2.1))


def spring_body(kind, k, m, c=0.0, inertia=(0.01, 0.02, 0.03)):
    b = SceneBuilder(gravity=(0, 0, -G))
    nd = b.add_body(m, list(inertia), position=(0, 0, 0))
    b.add_joint(kind, None, nd, position=(0, 0, 0), axis=(0, 0, 1), stiffness=k, damping=c)
    return b, nd


def test_joint_springs_damped_and_heterogeneous_batch(device):
    """Prismatic spring (gravity along it: a static offset only) sqrt(k/m); torsional spring about z sqrt(k/J_z);
    with damping c: s = -zeta w + i w sqrt(1 - zeta^2); a batch of three springs = each alone."""
    model, state = spring_body("prismatic", 200.0, 1.5)[0].finalize(device=device)
    solve_static(model, state)
    md = flexwarp.modes(model, state, count=2)
    assert md.n_dof[0] == 1 and np.isnan(md.frequencies[0, 1])
    assert md.frequencies[0, 0] == pytest.approx(np.sqrt(200 / 1.5) / (2 * np.pi), rel=1e-9)
    model, state = spring_body("revolute", 3.0, 1.5)[0].finalize(device=device)
    assert flexwarp.modes(model, state, count=1).frequencies[0, 0] == pytest.approx(np.sqrt(3 / 0.03) / (2 * np.pi),
                                                                                   rel=1e-9)
    model, state = spring_body("prismatic", 200.0, 1.5, c=4.0)[0].finalize(device=device)
    solve_static(model, state)
    dm = flexwarp.damped_modes(model, state, count=1)
    wn, zeta = np.sqrt(200 / 1.5), 4.0 / (2 * np.sqrt(200 * 1.5))
    assert abs(dm.eigenvalues[0, 0] - complex(-zeta * wn, wn * np.sqrt(1 - zeta**2))) < 1e-9 * wn
    km = [(100.0, 1.0), (300.0, 2.0), (50.0, 0.7)]
    model, state = finalize_batch([spring_body("prismatic", k, m)[0] for k, m in km], device=device)
    solve_static(model, state)
    np.testing.assert_allclose(flexwarp.modes(model, state, count=1).frequencies[:, 0],
                               [np.sqrt(k / m) / (2 * np.pi) for k, m in km], rtol=1e-9)


def test_double_pendulum_small_oscillations(device):
    """Two rigid bodies on revolute joints (axis y) hanging along -z: (K - w^2 M) y = 0 with
    M = [[m1 l1c^2 + J1 + m2 l1^2, m2 l1 l2c], [., m2 l2c^2 + J2]], K = g diag(m1 l1c + m2 l1, m2 l2c)."""
    m1, m2, l1, l1c, l2c, j1, j2 = 1.0, 0.7, 0.5, 0.3, 0.2, 0.02, 0.01
    b = SceneBuilder(gravity=(0, 0, -G))
    n1 = b.add_body(m1, [j1] * 3, position=(0, 0, -l1c))
    n2 = b.add_body(m2, [j2] * 3, position=(0, 0, -l1 - l2c))
    b.add_joint("revolute", None, n1, position=(0, 0, 0), axis=(0, 1, 0))
    b.add_joint("revolute", n1, n2, position=(0, 0, -l1), axis=(0, 1, 0))
    model, state = b.finalize(device=device)
    solve_static(model, state)
    md = flexwarp.modes(model, state, count=3)
    mm = np.array([[m1 * l1c**2 + j1 + m2 * l1**2, m2 * l1 * l2c], [m2 * l1 * l2c, m2 * l2c**2 + j2]])
    kk = G * np.diag([m1 * l1c + m2 * l1, m2 * l2c])
    ref = np.sqrt(eigh(kk, mm, eigvals_only=True)) / (2 * np.pi)
    assert md.n_dof[0] == 2 and np.isnan(md.frequencies[0, 2])
    np.testing.assert_allclose(md.frequencies[0, :2], ref, rtol=1e-9)


def test_linearize_at_a_contact_state(device):
    """The soft rod resting on the rock and the ground (line contact, Hunt-Crossley damping, friction): K against
    central differences of the residual along the tangent, C against differences in v (eps 1e-7: friction's
    regularisation is not quadratic in v)."""
    from flexwarp.io.scene_loader import load_scene
    b, _, _ = load_scene("examples/scenes/soft_beam_on_rock.toml")
    model, state = b.finalize(device=device)
    solve_static(model, state, load_steps=4)
    lin = flexwarp.linearize(model, state)
    ev = Evaluator(model, state)
    x = [state.pose.numpy()[0], state.q.numpy()[0], state.v.numpy()[0], state.vdot.numpy()[0], state.lam.numpy()[0]]
    nq, eps = model.nq, 1e-7
    fd = config_jacobian_fd(ev, *x)[:nq]
    assert np.abs(lin.K[0] - fd).max() < 1e-9 * np.abs(fd).max()
    cols = []
    for j in range(nq):
        vp, vm = x[2].copy(), x[2].copy()
        vp[j] += eps
        vm[j] -= eps
        rp = ev.eval(x[0], x[1], vp, x[3], x[4], (1.0, 1.0, 0.0, 0.0))[0]
        rm = ev.eval(x[0], x[1], vm, x[3], x[4], (1.0, 1.0, 0.0, 0.0))[0]
        cols.append((rp - rm)[:nq] / (2 * eps))
    fdv = np.array(cols).T
    assert np.abs(fdv).max() > 100.0  # contact damping and friction are there
    assert np.abs(lin.C[0] - fdv).max() < 1e-7 * np.abs(fdv).max()


@pytest.mark.parametrize("scene", ["four_bar", "soft_beam_on_rock", "two_link", "urdf_two_link", "spatial_arm"])
def test_modes_cli_on_every_example_scene(scene, capsys):
    """Every example scene: `--static` gives exit 0, or (the spatial arm: a passive spherical shoulder spins
    freely about the vertical, no isolated equilibrium) exit 3 with one line, and exit 0 with --hold passive."""
    path = f"examples/scenes/{scene}.toml"
    rc = main(["modes", path, "--static", "--count", "3"])
    out = capsys.readouterr()
    if scene == "spatial_arm":
        assert rc == 3 and "no isolated equilibrium" in out.err and len(out.err.strip().splitlines()) == 1
        assert main(["modes", path, "--static", "--hold", "passive", "--count", "3"]) == 0
        assert main(["modes", path, "--hold", "passive"]) == 2
    else:
        assert rc == 0 and "f [Hz]" in out.out


def block_on_ground(mu, damping):
    """A 2 kg block on four corner spheres, pressed into the ground, sliding and pitching."""
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    nd = b.add_body(2.0, [0.002, 0.004, 0.005], position=(0.0, 0.0, 0.01 - 2e-4))
    ground = b.add_ground()
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add_contact(nd, ground, 5e4, damping=damping, friction=mu, slip_velocity=1e-1, smoothing=1e-4,
                          radius=0.01, offset=(0.1 * sx, 0.05 * sy, -0.05))
    b.set_velocity(nd, [0.5, 0, 0, 0, 0.3, 0])
    return b, nd


@pytest.mark.parametrize("mu,damping", [(0.0, 0.0), (0.5, 30.0)])
def test_contact_sensitivity_against_central_differences(mu, damping, device):
    """Contact (penalty, Hunt-Crossley damping, regularised friction): dy/d(mass scale) of the forward method
    against central differences of the full simulation (20 steps of 2 ms)."""
    b, nd = block_on_ground(mu, damping)
    model, state = b.finalize(device=device)
    opts = SolverOptions(dt=2e-3, atol=1e-13, rtol=1e-13, max_iter=60)
    ro = Rollout(model, opts, [NodePoint(nd, (0.1, 0.0, 0.0)), Velocity((0, 1, 2))], params=[Param.scale("node_mass")])
    u0 = ro.default_inputs(state, 20)
    _, dy, _ = sensitivities(ro, state, u0, np.zeros((1, 1)))
    fd = central_fd(lambda th: ro.run(state, u0, th[None])[0], np.zeros(1), 0, 1e-5)
    assert np.abs(fd).max() > 1e-4
    assert np.abs(dy[..., 0] - fd).max() < 1e-6 * np.abs(fd).max()


def spring_chain(device, batch=1, k1=200.0, k2=3.0):
    b = SceneBuilder(gravity=(0.0, -G, -G))
    n1 = b.add_body(1.5, [0.01, 0.02, 0.03], position=(0, 0, 0))
    b.add_joint("prismatic", None, n1, position=(0, 0, 0), axis=(0, 0.6, 0.8), stiffness=k1, rest=0.01,
                damping=0.7)
    n2 = b.add_body(0.5, [0.001, 0.002, 0.003], position=(0.2, 0, 0))
    b.add_joint("revolute", n1, n2, position=(0.1, 0, 0), axis=(0, 1, 0), stiffness=k2, rest=0.2, damping=0.05)
    model, state = b.finalize(batch=batch, device=device)
    return model, state, n2


def rollout_spring_chain(model, n2, **kw):
    return Rollout(model, TIGHT, [NodePoint(n2, (0.05, 0, 0)), JointCoord((0, 1))],
                   params=[Param.scale("node_mass"), Param.scale("joint_damping")], initialize=True, **kw)


def test_joint_spring_gradients_and_uneven_checkpoints(device):
    """A prismatic spring carrying a torsional spring: dJ/du_n (both joint forces) and dJ/dtheta (mass, damping)
    against central differences; checkpoint 7 of 30 steps (not a divisor) gives the stored tape's gradient."""
    model, state, n2 = spring_chain(device)
    ro = rollout_spring_chain(model, n2)
    u0 = ro.default_inputs(state, 30) + np.array([0.3, 0.01])
    cost = TrackingCost(np.array([0.1, 0.0, 0.05, 0.02, 0.1]), weights=1.0, terminal=3.0)
    _, gu, gth, _ = gradient(ro, state, cost, u0)
    for k in range(2):
        fd = central_fd(lambda th: cost(ro.run(state, u0, th[None])[0])[0][0], np.zeros(2), k, 1e-5)
        assert abs(gth[0, k] - fd) < 1e-7 * abs(fd)
    for idx in [(0, 0), (5, 1), (17, 0), (29, 1)]:
        fd = central_fd(lambda uu: cost(ro.run(state, uu[None])[0])[0][0], u0[0], idx, 1e-4)
        assert abs(gu[0][idx] - fd) < 1e-7 * np.abs(gu).max()
    _, gu7, gth7, _ = gradient(rollout_spring_chain(model, n2, checkpoint=7), state, cost, u0)
    np.testing.assert_allclose(gu7, gu, rtol=0, atol=1e-12 * np.abs(gu).max())
    np.testing.assert_allclose(gth7, gth, rtol=0, atol=1e-12 * np.abs(gth).max())


def test_long_horizon_adjoint(device):
    """210 steps (2.1 s) of the FF arm with checkpoint 23: dJ/dtheta and dJ/du at the first, middle and last
    step against central differences (the backward pass stays accurate, no growth of error)."""
    b, hd = arm(drive_amplitude=1.0, drive_duration=0.5)
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, [NodePoint(hd.tip_node, tuple(hd.tip_offset))],
                 params=[Param.scale("elem_stiffness"), Param.scale("joint_damping")], initialize=True, checkpoint=23)
    u0 = ro.default_inputs(state, 210) + 0.05
    cost = point_distance_cost((2.9, 0.5, 0.0), weights=1.0)
    _, gu, gth, _ = gradient(ro, state, cost, u0)
    for k in range(2):
        fd = central_fd(lambda th: cost(ro.run(state, u0, th[None])[0])[0][0], np.zeros(2), k, 1e-5)
        assert abs(gth[0, k] - fd) < 1e-7 * abs(fd)
    for idx in [(0, 0), (100, 0), (209, 0)]:
        fd = central_fd(lambda uu: cost(ro.run(state, uu[None])[0])[0][0], u0[0], idx, 1e-4)
        assert abs(gu[0][idx] - fd) < 1e-8 * np.abs(gu).max()


def test_frozen_instance_is_refused_not_a_silent_zero(device):
    """A batch whose instance 1 is frozen (it never moves) but whose status reads OK: before the fix its gradient
    came back as exact zeros; now the rollout refuses it, naming the instance. Instance 0 alone is unaffected."""
    model, state, n2 = spring_chain(device, batch=2)
    ro = rollout_spring_chain(model, n2)
    u0 = ro.default_inputs(state, 5) + 0.1
    cost = TrackingCost(np.zeros(5), weights=1.0)
    _, gu_ok, _, _ = gradient(ro, state, cost, u0)
    fr = state.frozen.numpy()
    fr[1] = 1
    state.frozen.assign(fr)
    with pytest.raises(RuntimeError, match=r"instance\(s\) \[1\] failed .*frozen"):
        gradient(ro, state, cost, u0)
    assert np.abs(gu_ok[1]).max() > 0 and np.allclose(gu_ok[0], gu_ok[1])


def test_passive_spherical_joint_is_refused(device):
    b = SceneBuilder(gravity=(0.0, 0, -G))
    nd = b.add_body(1.5, [0.01, 0.02, 0.03], position=(0.3, 0, 0))
    b.add_joint("spherical", None, nd, position=(0, 0, 0))
    model, _ = b.finalize(device=device)
    with pytest.raises(InputError, match="spherical"):
        Rollout(model, TIGHT, [NodePoint(nd)])


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))


def test_damped_modes_against_a_free_vibration_run(device):
    """A flexible tube on a revolute spring-damper with a tip mass (no closed form): GeneralizedAlpha (dt 1 ms,
    rho_inf 0.9) released with a joint rate; a decaying sinusoid fitted to q(t) over 2.1 s (3 periods) has the
    decay rate -Re s and the frequency Im s of damped_modes' lowest pair (measured 2e-5 and 7e-6)."""
    from scipy.optimize import curve_fit

    from flexwarp.solver import GeneralizedAlpha
    al = Material(E=68.9e9, nu=0.33, rho=2700.0)
    b = SceneBuilder(gravity=(0, 0, 0))
    beam = b.add_beam((0, 0, 0), (0.5, 0, 0), 4, Section.tube(0.02, 0.017), al)
    b.add_mass(beam.last, 0.2, [0, 0, 0])
    b.add_joint("revolute", None, beam.first, position=(0, 0, 0), axis=(0, 0, 1), stiffness=5.0, damping=0.05,
                initial_rate=0.05)
    model, state = b.finalize(device=device)
    s = flexwarp.damped_modes(model, state, count=1).eigenvalues[0, 0]
    dt = 1e-3
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.9, atol=1e-12, rtol=1e-12))
    sim.initialize(state)
    q = []
    for _ in range(2100):
        sim.step(state)
        q.append(state.q.numpy()[0, 0])
    t, q = dt * np.arange(1, len(q) + 1), np.array(q)
    p, _ = curve_fit(lambda t, a, sg, w, ph: a * np.exp(-sg * t) * np.sin(w * t + ph), t, q,
                     p0=[0.05 / s.imag, -s.real, s.imag, 0.0])
    assert p[1] == pytest.approx(-s.real, rel=2e-4) and p[2] == pytest.approx(s.imag, rel=1e-4)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_damped_modes_of_a_steady_spin(axis, device):
    """A free rigid body spinning at Omega about a principal axis (a moving state: v != 0, residual 0): the
    gyroscopic C gives Euler's stability result s^2 = -Omega^2 (I_a - I_b)(I_a - I_c)/(I_b I_c): oscillation about
    the major and minor axes, a real pair (instability) about the intermediate one; and s = i Omega for the
    body-frame translational velocity, which rotates with the body."""
    inertia, om = np.array([0.3, 0.2, 0.1]), 5.0
    b = SceneBuilder(gravity=(0, 0, 0))
    nd = b.add_body(2.0, list(inertia), position=(0, 0, 0))
    v = np.zeros(6)
    v[3 + axis] = om
    b.set_velocity(nd, list(v))
    model, state = b.finalize(device=device)
    s = flexwarp.damped_modes(model, state, count=3).eigenvalues[0]
    o = [i for i in range(3) if i != axis]
    s2 = -om**2 * (inertia[axis] - inertia[o[0]]) * (inertia[axis] - inertia[o[1]]) / (inertia[o[0]] * inertia[o[1]])
    s = s[~np.isnan(s)]
    euler = np.sqrt(complex(s2))
    assert np.min(np.abs(s - euler)) < 1e-9 * om and np.min(np.abs(s - 1j * om)) < 1e-9 * om
    if axis == 1:  # unstable: both real roots listed
        assert np.min(np.abs(s + euler)) < 1e-9 * om


def test_joint_stiffness_parameter(device):
    """Param.scale("joint_stiffness") (was refused: not a parameter field): dy/dtheta of the prismatic and the
    torsional spring against central differences of simulations of rebuilt scenes (k (1 +- eps)); the static
    equilibrium of a mass on a prismatic spring, q = rest - m g_axis / (k (1 + theta)), dq/dtheta = rest - q."""
    from flexwarp.derivatives import static_sensitivity
    model, state, n2 = spring_chain(device)
    outs = [NodePoint(n2, (0.05, 0, 0)), JointCoord((0, 1))]
    ro = Rollout(model, TIGHT, outs, params=[Param.scale("joint_stiffness", [0]),
                                             Param.scale("joint_stiffness", [1], name="k2")], initialize=True)
    u0 = ro.default_inputs(state, 20)
    _, dy, _ = sensitivities(ro, state, u0, np.zeros((1, 2)))

    def run(**kw):
        m2, s2, _ = spring_chain(device, **kw)
        r2 = Rollout(m2, TIGHT, outs, initialize=True)
        return r2.run(s2, r2.default_inputs(s2, 20))[0]
    e = 1e-5
    for k, (key, base) in enumerate((("k1", 200.0), ("k2", 3.0))):
        fd = (run(**{key: base * (1 + e)}) - run(**{key: base * (1 - e)})) / (2 * e)
        assert np.abs(fd).max() > 0.1 and np.abs(dy[..., k] - fd).max() < 1e-8 * np.abs(fd).max()
    b, nd = spring_body("prismatic", 200.0, 1.5)
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, [JointCoord((0,))], params=[Param.scale("joint_stiffness")])
    solve_static(ro.model, state)
    q = state.q.numpy()[0, 0]
    assert q == pytest.approx(-1.5 * G / 200.0, rel=1e-10)
    _, dq, _ = static_sensitivity(ro, state)
    assert dq[0, 0, 0] == pytest.approx(-q, rel=1e-9)


def test_torch_loss_coupling_a_heterogeneous_batch(device):
    """rollout_torch on finalize_batch of two spring chains (k1 = 200, 80 N/m), checkpoint 4 of 10 steps, a loss
    that couples the instances: u.grad and theta.grad (joint-stiffness scale) against central differences."""
    torch = pytest.importorskip("torch")
    from flexwarp.derivatives.torch_rollout import rollout_torch
    builders = []
    for k1 in (200.0, 80.0):
        b = SceneBuilder(gravity=(0.0, -G, -G))
        n1 = b.add_body(1.5, [0.01, 0.02, 0.03], position=(0, 0, 0))
        b.add_joint("prismatic", None, n1, position=(0, 0, 0), axis=(0, 0.6, 0.8), stiffness=k1, rest=0.01,
                    damping=0.7)
        n2 = b.add_body(0.5, [0.001, 0.002, 0.003], position=(0.2, 0, 0))
        b.add_joint("revolute", n1, n2, position=(0.1, 0, 0), axis=(0, 1, 0), stiffness=3.0, rest=0.2, damping=0.05)
        builders.append(b)
    model, state = finalize_batch(builders, device=device)
    ro = Rollout(model, TIGHT, [NodePoint(n2, (0.05, 0, 0)), JointCoord((0, 1))],
                 params=[Param.scale("joint_stiffness")], initialize=True, checkpoint=4)
    u0 = ro.default_inputs(state, 10) + 0.2

    def loss(u, th):
        y = rollout_torch(ro, state, u, th)
        return ((y[0] - y[1]) ** 2).sum() + (y[:, -1, 3] ** 2).sum()

    def value(uu, tt):
        with torch.no_grad():
            return loss(torch.tensor(uu), torch.tensor(tt)).item()
    u = torch.tensor(u0, dtype=torch.float64, requires_grad=True)
    th = torch.zeros((2, 1), dtype=torch.float64, requires_grad=True)
    loss(u, th).backward()
    z = np.zeros((2, 1))
    for i in range(2):
        fd = central_fd(lambda t: value(u0, t), z, (i, 0), 1e-5)
        assert abs(th.grad[i, 0].item() - fd) < 1e-7 * abs(fd)
    for idx in [(0, 3, 0), (1, 9, 1)]:
        fd = central_fd(lambda uu: value(uu, z), u0, idx, 1e-4)
        assert abs(u.grad[idx].item() - fd) < 1e-7 * u.grad.abs().max().item()


def test_linearized_input_matrices_give_the_static_responses(device):
    """A target-driven prismatic slide (x) carrying a mass on a prismatic spring (z, k = 100 N/m) under gravity:
    [K B^T; B 0] [dx; dlam] = [0; G_drive] moves both bodies by one unit of target along x, and
    [F_joint; 0] changes the spring's coordinate by 1/k per unit joint force."""
    from flexwarp.builder import Drive
    b = SceneBuilder(gravity=(0, 0, -G))
    n1 = b.add_body(1.0, [0.01] * 3, position=(0, 0, 0))
    b.add_joint("prismatic", None, n1, position=(0, 0, 0), axis=(1, 0, 0), drive=Drive.target(0.0))
    n2 = b.add_body(0.5, [0.01] * 3, position=(0.3, 0, 0))
    b.add_joint("prismatic", n1, n2, position=(0.3, 0, 0), axis=(0, 0, 1), stiffness=100.0)
    model, state = b.finalize(device=device)
    solve_static(model, state)
    lin = flexwarp.linearize(model, state)
    nq, nc = model.nq, model.nc
    a = np.block([[lin.K[0], lin.B[0].T], [lin.B[0], np.zeros((nc, nc))]])
    dx = np.linalg.solve(a, np.concatenate([np.zeros(nq), lin.G_drive[0][:, 0]]))
    unit_x = np.array([1.0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(dx[:12], np.concatenate([unit_x, unit_x]), atol=1e-12)
    dq = np.linalg.solve(a, np.concatenate([lin.F_joint[0][:, 0], np.zeros(nc)]))[12:nq]
    np.testing.assert_allclose(dq, [1 / 100.0], rtol=1e-12)


def test_static_sensitivity_refuses_a_failed_instance(device):
    """An instance whose static solve failed (method="line_search" reports it in State.status instead of raising)
    sits off equilibrium: static_sensitivity refuses it, naming it, instead of a silently wrong dx0/dtheta."""
    from flexwarp.derivatives import static_sensitivity
    from flexwarp.kernels.codes import Status
    model, state = spring_body("prismatic", 200.0, 1.5)[0].finalize(batch=2, device=device)
    ro = Rollout(model, TIGHT, [JointCoord((0,))], params=[Param.scale("joint_stiffness")])
    res = solve_static(ro.model, state, method="line_search")
    assert np.all(res.converged)
    _, dq, _ = static_sensitivity(ro, state)
    np.testing.assert_allclose(dq[:, 0, 0], 1.5 * G / 200.0, rtol=1e-9)
    st = state.status.numpy()
    st[1] = Status.NOT_CONVERGED
    state.status.assign(st)
    with pytest.raises(RuntimeError, match=r"instance\(s\) \[1\] failed"):
        static_sensitivity(ro, state)
