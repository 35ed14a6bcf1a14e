"""Joint spring-dampers k (q - q0) on passive coordinates (issue 17): the residual row and its tangent against
finite differences for every joint type with coordinates, a mass on a prismatic spring against the harmonic
oscillator (period 2 pi sqrt(m/k), order 2 in h), a torsional-spring pendulum's static deflection against the
root of k theta = m g L cos(theta), and the scene-file fields."""
import math

import numpy as np
import pytest
from harness import Evaluator, config_jacobian_fd
from scipy.optimize import brentq

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.kernels.codes import JointType
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

MAT = Material(E=2.0e7, nu=0.3, rho=1000.0)
SEC = Section.rectangle(0.05, 0.08)


def spring_scene(kind):
    b = SceneBuilder(gravity=(0.3, -1.0, -9.81))
    beam = b.add_beam((0, 0, 0), (1.0, 0.2, 0.1), 2, SEC, MAT)
    body = b.add_body(2.0, [0.1, 0.2, 0.3], position=(1.3, 0.3, 0.2),
                      rotation=se3np.so3_exp(np.array([0.2, -0.1, 0.4])))
    b.add_joint("spherical", None, beam.first, position=(0, 0, 0), stiffness=(3.0, 4.0, 5.0), rest=(0.1, -0.2, 0.3))
    k = JointType.from_label(kind).ncoord
    b.add_joint(kind, beam.last, body, position=(1.15, 0.25, 0.15), axis=(0.2, 0.3, 1.0), pitch=0.05, damping=0.7,
                stiffness=np.arange(1.0, k + 1) * 7.0, rest=np.linspace(-0.3, 0.2, k))
    return b


@pytest.mark.parametrize("kind", ["revolute", "prismatic", "screw", "cylindrical", "planar", "spherical"])
def test_spring_row_and_tangent_match_the_closed_form_and_finite_differences(kind, rng, device):
    b = spring_scene(kind)
    model, state = b.finalize(device=device)
    ev = Evaluator(model, state)
    pose = np.array(b.node_pose)
    for i in range(len(pose)):
        pose[i] = pose[i] @ se3np.exp(np.concatenate([rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.3]))
    q = rng.normal(size=model.n_jcoord) * 0.3
    nq, nc, nn = model.nq, model.nc, model.n_node
    zero = np.zeros(nq)
    res, mat = ev.eval(pose, q, zero, zero, np.zeros(nc), (1.0, 1.0, 0.0, 0.0))
    # with lambda = 0, no rate and no applied force, a coordinate's row is its spring force alone
    k_all = np.concatenate([[3.0, 4.0, 5.0], np.arange(1.0, len(q) - 2) * 7.0])
    q0_all = np.concatenate([[0.1, -0.2, 0.3], np.linspace(-0.3, 0.2, len(q) - 3)])
    np.testing.assert_allclose(res[6 * nn : nq], k_all * (q - q0_all), rtol=1e-14, atol=1e-14)
    fd = config_jacobian_fd(ev, pose, q, zero, zero, np.zeros(nc))
    np.testing.assert_allclose(mat[:, :nq], fd, atol=2e-7 * np.abs(fd).max())
    np.testing.assert_allclose(np.diag(mat)[6 * nn : nq], k_all, rtol=1e-8)
    # k_scale multiplies the spring's tangent (dynamics: s; initialisation: 0)
    _, mat0 = ev.eval(pose, q, zero, zero, np.zeros(nc), (1.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(np.diag(mat0)[6 * nn : nq], 0.0, atol=1e-12)


MASS, K_SPRING, AMP = 2.0, 50.0, 0.1
OMEGA = math.sqrt(K_SPRING / MASS)


def slider(device, damping=0.0):
    """A body on a prismatic spring along x, released from q = AMP at rest (the rest value is 0)."""
    b = SceneBuilder(gravity=(0, 0, -9.81))
    body = b.add_body(MASS, [0.1, 0.1, 0.1], position=(0, 0, 0))
    b.add_joint("prismatic", None, body, position=(0, 0, 0), axis=(1, 0, 0), q_init=[AMP], stiffness=K_SPRING,
                rest=0.0, damping=damping)
    return b.finalize(device=device)


def run_slider(h, t_end, device):
    model, state = slider(device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.8, atol=1e-12, rtol=1e-12))
    sim.initialize(state)
    ts, qs = [0.0], [AMP]
    for n in range(int(round(t_end / h))):
        sim.step(state)
        ts.append((n + 1) * h)
        qs.append(state.q.numpy()[0, 0])
    assert np.all(state.status.numpy() == 0)
    return np.array(ts), np.array(qs)


def test_mass_on_a_prismatic_spring_oscillates_at_sqrt_k_over_m(device):
    period = 2 * math.pi / OMEGA
    t_end = 2 * period
    errs = []
    for h in (period / 40, period / 80, period / 160):
        ts, qs = run_slider(h, t_end, device)
        errs.append(np.abs(qs - AMP * np.cos(OMEGA * ts)).max())
        if h == period / 160:
            # downward zero crossings (linear interpolation): one period apart
            idx = np.nonzero((qs[:-1] > 0) & (qs[1:] <= 0))[0]
            cross = ts[idx] - qs[idx] * (ts[idx + 1] - ts[idx]) / (qs[idx + 1] - qs[idx])
            assert len(cross) == 2
            assert cross[1] - cross[0] == pytest.approx(period, rel=1e-3)
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 1.9), (errs, orders)
    assert errs[-1] < 2e-3 * AMP


def test_torsional_spring_pendulum_static_deflection_matches_the_closed_form(device):
    """An arm of length L with a point mass m on a horizontal hinge with a torsional spring at rest horizontal:
    k theta = m g L cos(theta) (theta the droop)."""
    m, g, arm = 1.5, 9.81, 0.8
    for k in (5.0, 20.0, 200.0):
        b = SceneBuilder(gravity=(0, 0, -g))
        node = b.add_node()
        b.add_mass(node, m, [1e-3, 1e-3, 1e-3], offset=(arm, 0, 0))
        b.add_joint("revolute", None, node, position=(0, 0, 0), axis=(0, 1, 0), stiffness=k)
        model, state = b.finalize(device=device)
        solve_static(model, state, load_steps=1, max_iter=100)
        theta = brentq(lambda th, k=k: k * th - m * g * arm * math.cos(th), 0.0, math.pi / 2)
        # axis +y: a positive rotation tips +x downwards
        assert state.q.numpy()[0, 0] == pytest.approx(theta, rel=1e-10)


def test_spring_inputs_are_checked(device):
    b = SceneBuilder()
    n = b.add_body(1.0, [0.1, 0.1, 0.1])
    with pytest.raises(InputError, match="stiffness must be >= 0"):
        b.add_joint("revolute", None, n, stiffness=-1.0)
    with pytest.raises(InputError, match="rigid joint has no coordinate"):
        b.add_joint("rigid", None, n, stiffness=1.0)
    with pytest.raises(InputError, match="2 finite numbers"):
        b.add_joint("cylindrical", None, n, rest=(1.0, 2.0, 3.0))
    from flexwarp.builder import Drive
    with pytest.raises(InputError, match="only passive"):
        b.add_joint("revolute", None, n, drive=Drive.sine(0.1, 1.0), stiffness=3.0)
