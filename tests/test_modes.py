"""flexwarp.modes against independent references: the Euler-Bernoulli clamped beam (beta_n L = 1.8751, 4.6941,
...), with a tip mass and tip rotary inertia (its transcendental frequency equation solved by brentq), converging at
the FE rate O(h^2) with both inertias; the frequency of a free-vibration run of GeneralizedAlpha; the compound
pendulum on a revolute joint (sqrt(m g l / J_O)) and its inverted (unstable) position; rigid-body modes of a free
beam; the `flexwarp modes` command on a scene file."""
import json

import numpy as np
import pytest
from scipy.optimize import brentq, curve_fit

import flexwarp
from flexwarp.builder import SceneBuilder
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

MAT = Material(E=2.1e11, nu=0.3, rho=7800.0)
D, L = 0.002, 1.0  # slender circle: shear and rotary-inertia corrections ~1e-6
AREA, INERTIA = np.pi * D**2 / 4, np.pi * D**4 / 64
RHO_A = MAT.rho * AREA


def tip_determinant(bl, mu, jr):
    """Frequency equation of a clamped beam with tip mass mu = m/(rho A L) and rotary inertia jr = J/(rho A L^3):
    W = a (cosh - cos) + b (sinh - sin) (clamped at 0); at the tip EI W''' = -m w^2 W, EI W'' = J w^2 W'."""
    c, s, ch, sh = np.cos(bl), np.sin(bl), np.cosh(bl), np.sinh(bl)
    w0 = np.array([ch - c, sh - s])
    w1 = bl * np.array([sh + s, ch - c])
    w2 = bl**2 * np.array([ch + c, sh + s])
    w3 = bl**3 * np.array([sh - s, ch + c])
    r1, r2 = w3 + mu * bl**4 * w0, w2 - jr * bl**4 * w1
    return (r1[0] * r2[1] - r1[1] * r2[0]) / ch**2


def beta_l(mu, jr, n):
    grid = np.linspace(0.1, 20.0, 4000)
    vals = [tip_determinant(x, mu, jr) for x in grid]
    roots = [brentq(tip_determinant, a, b, args=(mu, jr), xtol=1e-14)
             for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]) if fa * fb < 0]
    return np.array(roots[:n])


def eb_frequencies(mu=0.0, jr=0.0, n=4):
    return beta_l(mu, jr, n) ** 2 * np.sqrt(MAT.E * INERTIA / RHO_A) / (2 * np.pi * L**2)


def cantilever(n_elem, inertia, tip=None, gravity=(0.0, 0.0, 0.0), tip_load=None):
    b = SceneBuilder(gravity=gravity, inertia=inertia)
    beam = b.add_beam((0, 0, 0), (L, 0, 0), n_elem, Section.circle(D), MAT)
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    if tip is not None:
        b.add_mass(beam.last, tip[0], [0.0, tip[1], tip[1]])  # no torsional inertia: bending modes stay lowest
    if tip_load is not None:
        b.add_load(beam.last, force=tip_load)
    return b, beam


def bending(builder, device, count=8):
    """The bending frequencies of a round cantilever (each one twice, in y and in z)."""
    model, state = builder.finalize(device=device)
    md = flexwarp.modes(model, state, count=count)
    f = md.frequencies[0]
    np.testing.assert_allclose(f[0::2], f[1::2], rtol=1e-8)
    return f[0::2], md


def test_reference_roots():
    np.testing.assert_allclose(beta_l(0.0, 0.0, 4), [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349],
                               rtol=1e-9)


@pytest.mark.parametrize("inertia", ["lumped", "consistent"])
@pytest.mark.parametrize("tip", [None, (0.5 * RHO_A * L, 0.01 * RHO_A * L**3)], ids=["bare", "tip_mass"])
def test_cantilever_converges_to_euler_bernoulli(inertia, tip, device):
    ref = eb_frequencies(*(() if tip is None else (tip[0] / (RHO_A * L), tip[1] / (RHO_A * L**3))))
    errs = []
    for ne in (8, 16, 32):
        f, md = bending(cantilever(ne, inertia, tip)[0], device)
        assert md.n_rigid[0] == 0 and md.n_dof[0] == 6 * ne
        errs.append(np.abs(f - ref) / ref)
    errs = np.array(errs)
    rate = np.log2(errs[1] / errs[2])  # 16 -> 32 elements
    assert np.all((rate > 1.85) & (rate < 2.2)), rate  # O(h^2) for both inertias
    assert errs[-1, 0] < 4e-4 and errs[-1, 3] < 6e-3, errs[-1]


def test_free_vibration_frequency(device):
    """Released from the equilibrium under gravity plus a small tip load, the sagging cantilever swings about its
    gravity equilibrium at the frequency modes() gives there for its vertical bending mode (the sag splits the
    vertical and horizontal ones by 0.6 %): a sinusoid fitted to the tip displacement, its frequency guessed from
    the zero crossings."""
    b, beam = cantilever(6, "consistent", gravity=(0.0, 0.0, -9.81), tip_load=(0.0, 0.0, -2e-4))
    model, state = b.finalize(device=device)
    solve_static(model, state, load_steps=2)
    start = state.copy()
    state.load_factor.zero_()
    solve_static(model, state)
    z_eq = state.positions[0, beam.last, 2]
    md = flexwarp.modes(model, state, count=2)
    assert md.residual_norm[0] < 1e-8 and md.asymmetry[0] < 1e-8
    tip = md.node_shapes(model.n_node)[0, :, beam.last, :3] @ state.rotations[0, beam.last].T  # world, (k, 3)
    vertical = int(np.argmax(np.abs(tip[:, 2]) / np.linalg.norm(tip, axis=1)))
    f_v, f_h = md.frequencies[0, vertical], md.frequencies[0, 1 - vertical]
    assert abs(f_v - f_h) > 3e-3 * f_v
    start.load_factor.zero_()
    dt = 1e-3
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.9))
    sim.initialize(start)
    z = []
    for _ in range(int(round(3.0 / (f_v * dt)))):
        sim.step(start)
        z.append(start.positions[0, beam.last, 2] - z_eq)
    z = np.array(z)
    t = dt * np.arange(1, len(z) + 1)
    k = np.flatnonzero(np.sign(z[:-1]) != np.sign(z[1:]))
    cross = t[k] - z[k] * dt / (z[k + 1] - z[k])
    f0 = (len(cross) - 1) / (2 * (cross[-1] - cross[0]))
    p, _ = curve_fit(lambda t, a, b, c, f: a * np.cos(2 * np.pi * f * t) + b * np.sin(2 * np.pi * f * t) + c,
                     t, z, p0=(z[0], 0.0, 0.0, f0))
    assert abs(p[3] - f_v) / f_v < 1e-4, (p[3], f_v)


def pendulum(height_sign=-1.0, joint="revolute"):
    """Rigid body of mass m, inertia J_c about its COM, at distance l from a pivot on the ground."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    body = b.add_body(2.0, [0.03, 0.05, 0.04], position=(0.0, 0.0, height_sign * 0.7))
    b.add_joint(joint, None, body, position=(0, 0, 0), axis=(0, 1, 0))
    return b


def test_compound_pendulum(device):
    model, state = pendulum().finalize(device=device)
    md = flexwarp.modes(model, state, count=3)
    m, arm, jc = 2.0, 0.7, 0.05  # rotation about y: J_c = 0.05
    j_o = jc + m * arm**2
    np.testing.assert_allclose(md.frequencies[0, 0], np.sqrt(m * 9.81 * arm / j_o) / (2 * np.pi), rtol=1e-9)
    assert md.n_dof[0] == 1 and np.isnan(md.frequencies[0, 1])
    # inverted: unstable, omega^2 = -m g l / J_O, listed as a negative frequency
    model, state = pendulum(+1.0).finalize(device=device)
    md = flexwarp.modes(model, state, count=1)
    np.testing.assert_allclose(md.omega2[0, 0], -m * 9.81 * arm / j_o, rtol=1e-9)
    assert md.frequencies[0, 0] < 0
    # spherical: two pendulum modes about x and y, and a rigid spin about the vertical
    model, state = pendulum(joint="spherical").finalize(device=device)
    md = flexwarp.modes(model, state, count=3, include_rigid=True)
    ref = np.sqrt(m * 9.81 * arm / (np.array([0.03, 0.05]) + m * arm**2)) / (2 * np.pi)
    assert md.n_rigid[0] == 1 and md.rigid[0].tolist() == [True, False, False]
    np.testing.assert_allclose(md.frequencies[0, 1:], ref[::-1], rtol=1e-9)


def test_free_beam_rigid_modes(device):
    """A free beam has six rigid-body modes; its first elastic ones are the free-free beam's (4.7300 ...)."""
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0), inertia="consistent")
    b.add_beam((0, 0, 0), (L, 0, 0), 24, Section.circle(D), MAT)
    model, state = b.finalize(device=device)
    md = flexwarp.modes(model, state, count=2)
    assert md.n_rigid[0] == 6
    ref = 4.730040745**2 * np.sqrt(MAT.E * INERTIA / RHO_A) / (2 * np.pi * L**2)
    np.testing.assert_allclose(md.frequencies[0], ref, rtol=3e-3)
    shapes = md.node_shapes(model.n_node)
    assert shapes.shape == (1, 2, model.n_node, 6)


def test_modes_cli(tmp_path, capsys):
    from flexwarp.cli import main

    out = tmp_path / "modes.json"
    scene = "examples/scenes/four_bar.toml"
    assert main(["modes", scene, "--count", "3", "--static", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert len(data["frequencies_hz"]) == 3 and "f [Hz]" in text
    assert main(["modes", scene, "--count", "0"]) == 2
