"""Offset rigid masses (formula (3.1), Sec. 3) and the passive joint row's damping and applied force ((4.4),
Sec. 4.2) against independent references: the compound-pendulum ODE (SciPy DOP853), closed forms of a forced,
damped rotation and a forced slider, and the same body described from its centre of mass. Steps and tolerances
come from a convergence study (rho_inf = 0.5, t_end = 2 s) whose numbers each test's docstring gives."""
import math

import numpy as np
from scipy.integrate import solve_ivp

from flexwarp.builder import SceneBuilder, finalize_batch
from flexwarp.solver import GeneralizedAlpha, SolverOptions

G = 9.81
MASS = 2.0  # kg
OFFSET = 0.5  # m, COM from the node (pivot) along the node's x axis
I_COM = (0.03, 0.05, 0.04)  # principal inertia about the COM, node axes [kg m^2]
I_HINGE = I_COM[1] + MASS * OFFSET**2  # about the pivot, horizontal hinge (node y): parallel axes
I_VERTICAL = I_COM[2] + MASS * OFFSET**2  # about the pivot, vertical axis (node z)
THETA0 = 1.0  # rad from hanging straight down
T_END = 2.0
STEPS = (0.02, 0.01, 0.005)


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pendulum(damping=0.0, node_at_com=False):
    """Compound pendulum: hinge along -y through the origin, COM at OFFSET in direction (sin th, 0, -cos th), so
    the joint coordinate is q = th - THETA0. Either the node sits at the pivot and carries the mass at an offset,
    or the node is at the COM (add_body) and the joint frame sits at -OFFSET in it."""
    b = SceneBuilder(gravity=(0, 0, -G))
    r = rot_y(math.pi / 2 - THETA0)  # node x axis = (sin THETA0, 0, -cos THETA0)
    if node_at_com:
        node = b.add_body(MASS, I_COM, position=r @ np.array([OFFSET, 0.0, 0.0]), rotation=r)
    else:
        pose = np.eye(4)
        pose[:3, :3] = r
        node = b.add_node(pose)
        b.add_mass(node, MASS, I_COM, offset=(OFFSET, 0.0, 0.0))
    b.add_joint("revolute", None, node, position=(0, 0, 0), axis=(0, -1, 0), damping=damping)
    return b


def simulate(builders, h, device, t_end=T_END, batch=None, joint_force=None, atol=1e-12, rtol=1e-10,
             every_step=None):
    """Runs finalize_batch(builders) to t_end at step h; every_step(state) is called after each step."""
    model, state = finalize_batch(builders, device=device, batch=batch)
    if joint_force is not None:
        state.joint_force.assign(np.asarray(joint_force, dtype=np.float64).reshape(model.batch, -1))
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.5, atol=atol, rtol=rtol))
    sim.initialize(state)
    for _ in range(int(round(t_end / h))):
        sim.step(state)
        if every_step is not None:
            every_step(state)
    assert np.all(state.status.numpy() == 0)
    return state


def pendulum_ode(damping, t_end=T_END):
    """I_pivot th'' = -m g d sin th - c th', from rest at THETA0 (minimal coordinates, DOP853)."""
    def rhs(_, y):
        return [y[1], (-MASS * G * OFFSET * math.sin(y[0]) - damping * y[1]) / I_HINGE]

    sol = solve_ivp(rhs, (0.0, t_end), [THETA0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[:, -1]


def energy(theta, rate):
    return 0.5 * I_HINGE * rate**2 + MASS * G * OFFSET * (1.0 - np.cos(theta))


def com_position(state, node_at_com):
    h = state.pose.numpy()[:, 0].copy()  # on the CPU numpy() aliases the state
    return h[:, :3, 3] if node_at_com else h[:, :3, 3] + h[:, :3, :3] @ np.array([OFFSET, 0.0, 0.0])


def orders(errs):
    return np.log2(np.array(errs[:-1]) / np.array(errs[1:]))


def test_offset_mass_compound_pendulum_matches_the_ode_at_order_two(device):
    """Released from 1 rad, t = 2 s. Measured angle errors 6.26e-3, 1.57e-3, 3.94e-4 (order 1.99, 2.00)."""
    ref = pendulum_ode(0.0)
    errs = []
    for h in STEPS:
        state = simulate([pendulum()], h, device)
        com = com_position(state, node_at_com=False)[0]
        theta = math.atan2(com[0], -com[2])
        assert abs(np.linalg.norm(com) - OFFSET) < 1e-12  # the COM stays on its circle
        assert abs(theta - (THETA0 + state.q.numpy()[0, 0])) < 1e-12  # the joint coordinate is the angle
        errs.append(abs(theta - ref[0]))
    rates = orders(errs)
    assert errs[-1] < 1e-3, errs
    assert np.all(np.abs(rates - 2.0) < 0.3), (errs, rates)


def test_offset_mass_and_body_at_its_com_give_one_trajectory(device):
    """One mechanism, two descriptions: node at the pivot with the mass at an offset, or node at the COM with the
    joint frame at an offset. The scheme is invariant under a change of body reference point, so the COM paths
    agree to round-off once Newton is converged to it (measured 1.1e-15 m at h = 0.01; integrator error 1.6e-3)."""
    paths = {}
    for at_com in (False, True):
        path = []
        simulate([pendulum(0.0, at_com), pendulum(0.3, at_com)], 0.01, device, atol=1e-14, rtol=0.0,
                 every_step=lambda s, a=at_com, p=path: p.append(com_position(s, a)))
        paths[at_com] = np.array(path)
    assert np.abs(paths[False] - paths[True]).max() < 1e-12
    assert np.abs(paths[False][-1, 0] - paths[False][-1, 1]).max() > 1e-2  # the damped instance differs


def test_joint_damping_matches_the_damped_ode_and_no_damping_keeps_energy(device):
    """c = 0.3 N m s/rad (amplitude e^-0.55 after 2 s) beside c = 0 in one batch. Measured: damped angle errors
    3.78e-3, 9.46e-4, 2.36e-4 and final-energy errors 4.28e-3, 1.10e-3, 2.80e-4 J (order 2.0); undamped, the
    largest relative energy deviation over the run 7.46e-4, 1.70e-4, 4.02e-5 (order 2.14, 2.08)."""
    damping = 0.3
    ref0, ref_c = pendulum_ode(0.0), pendulum_ode(damping)
    e_start = energy(THETA0, 0.0)
    angle_err, energy_err, drift = [], [], []
    for h in STEPS:
        worst = [0.0]

        def watch(state, worst=worst):
            e = energy(THETA0 + state.q.numpy()[0, 0], state.v.numpy()[0, 6])
            worst[0] = max(worst[0], abs(e - e_start) / e_start)

        state = simulate([pendulum(0.0), pendulum(damping)], h, device, every_step=watch)
        q, rate = state.q.numpy()[1, 0], state.v.numpy()[1, 6]
        angle_err.append(abs(THETA0 + q - ref_c[0]))
        energy_err.append(abs(energy(THETA0 + q, rate) - energy(*ref_c)))
        drift.append(worst[0])
    for errs in (angle_err, energy_err, drift):
        assert np.all(np.abs(orders(errs) - 2.0) < 0.3), (errs, orders(errs))
    assert angle_err[-1] < 1e-3 and energy_err[-1] < 1e-3 and drift[-1] < 1e-4
    # the damping removed what the ODE says it removes: far more than the integrator's error
    assert energy(*ref0) - energy(*ref_c) > 100 * energy_err[0]


def test_applied_joint_torque_on_a_vertical_axis_gives_the_closed_form(device):
    """Constant tau per instance on a vertical revolute carrying the offset mass (gravity is held by the
    constraint): th = tau t^2 / (2 I_axis), which generalized-alpha reproduces exactly for a constant
    acceleration (measured <= 4.4e-14 rad, 1.2e-13 rad/s)."""
    tau = np.array([0.5, -1.0, 2.0])
    b = SceneBuilder(gravity=(0, 0, -G))
    node = b.add_node()
    b.add_mass(node, MASS, I_COM, offset=(OFFSET, 0.0, 0.0))
    b.add_joint("revolute", None, node, position=(0, 0, 0), axis=(0, 0, 1))
    for h in (0.04, 0.01):
        state = simulate([b], h, device, batch=len(tau), joint_force=tau)
        np.testing.assert_allclose(state.q.numpy()[:, 0], tau * T_END**2 / (2 * I_VERTICAL), rtol=0, atol=1e-11)
        np.testing.assert_allclose(state.v.numpy()[:, 6], tau * T_END / I_VERTICAL, rtol=0, atol=1e-11)
        com = com_position(state, node_at_com=False)
        angle = np.arctan2(com[:, 1], com[:, 0])
        assert np.abs(np.remainder(angle - state.q.numpy()[:, 0] + np.pi, 2 * np.pi) - np.pi).max() < 1e-12
        assert np.abs(com[:, 2]).max() < 1e-12


def test_applied_torque_against_joint_damping_gives_the_closed_form_at_order_two(device):
    """I th'' + c th' = tau from rest: th = (tau/c)(t - (I/c)(1 - exp(-c t/I))). Measured angle errors 1.01e-4,
    2.53e-5, 6.32e-6 rad (order 2.000) for tau = 2 N m, c = 0.4 N m s/rad."""
    tau = np.array([0.5, -1.0, 2.0])
    damping = 0.4
    b = SceneBuilder(gravity=(0, 0, -G))
    node = b.add_node()
    b.add_mass(node, MASS, I_COM, offset=(OFFSET, 0.0, 0.0))
    b.add_joint("revolute", None, node, position=(0, 0, 0), axis=(0, 0, 1), damping=damping)
    tc = I_VERTICAL / damping
    exact = tau / damping * (T_END - tc * (1.0 - math.exp(-T_END / tc)))
    rate = tau / damping * (1.0 - math.exp(-T_END / tc))
    errs, rate_errs = [], []
    for h in STEPS:
        state = simulate([b], h, device, batch=len(tau), joint_force=tau)
        errs.append(np.abs(state.q.numpy()[:, 0] - exact).max())
        rate_errs.append(np.abs(state.v.numpy()[:, 6] - rate).max())
    assert errs[-1] < 2e-5 and rate_errs[-1] < 1e-5, (errs, rate_errs)
    for e in (errs, rate_errs):
        assert np.all(np.abs(orders(e) - 2.0) < 0.3), (e, orders(e))


def test_applied_force_on_a_prismatic_joint_gives_the_closed_form(device):
    """Constant F per instance along a horizontal slider (gravity held by the constraint): x = F t^2 / (2 m),
    exact for a constant acceleration (measured <= 8.4e-15 m, 5.5e-14 m/s)."""
    force = np.array([3.0, -1.5, 0.0])
    start = np.array([0.2, 0.1, 0.3])
    b = SceneBuilder(gravity=(0, 0, -G))
    node = b.add_body(MASS, I_COM, position=start)
    b.add_joint("prismatic", None, node, axis=(1, 0, 0))
    for h in (0.04, 0.01):
        state = simulate([b], h, device, batch=len(force), joint_force=force)
        x = state.q.numpy()[:, 0]
        np.testing.assert_allclose(x, force * T_END**2 / (2 * MASS), rtol=0, atol=1e-11)
        np.testing.assert_allclose(state.v.numpy()[:, 6], force * T_END / MASS, rtol=0, atol=1e-11)
        pos = state.pose.numpy()[:, 0, :3, 3]
        np.testing.assert_allclose(pos, start + np.outer(x, [1.0, 0.0, 0.0]), rtol=0, atol=1e-12)
