"""Joint coordinates for rigid trees (flexwarp.solver.rigid_tree, formulation Sec. 15) against independent
references: the double pendulum's Lagrange equations written here by hand (integrated by scipy), flexwarp's nodal
formulation, energy conservation, the analytic slider, and finite differences of every tangent."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.errors import InputError
from flexwarp.kernels.codes import Status
from flexwarp.scenes import two_link
from flexwarp.solver import SolverOptions
from flexwarp.solver.rigid_tree import JointCoordinates, make_solver

G = 9.81
M1, M2, L1, L2, J1, J2 = 1.3, 0.7, 0.9, 0.6, 0.05, 0.02  # masses, lengths, inertias about the COMs (z)
Q0 = (0.4, -0.3)  # initial joint angles [rad]
T_END = 1.0


def pendulum(q_init=Q0, batch=1, device="cpu", damping=0.0):
    """Double pendulum in the x-y plane, gravity -y: links along +x at q = 0, joints about z."""
    b = SceneBuilder(gravity=(0.0, -G, 0.0))
    n1 = b.add_body(M1, [1e-3, J1, J1], position=(L1 / 2, 0, 0))
    n2 = b.add_body(M2, [1e-3, J2, J2], position=(L1 + L2 / 2, 0, 0))
    b.add_joint("revolute", None, n1, position=(0, 0, 0), axis=(0, 0, 1), damping=damping)
    b.add_joint("revolute", n1, n2, position=(L1, 0, 0), axis=(0, 0, 1), damping=damping)
    model, state = b.finalize(batch=batch, device=device)
    q = state.q.numpy()
    q[:, :] = q_init
    return model, state, q


def lagrange(q, qd):
    """M(q), Coriolis/centrifugal c(q, qd) and gravity g(q) of the double pendulum (COMs at mid-length)."""
    a1, a2 = L1 / 2, L2 / 2
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m11 = J1 + M1 * a1**2 + J2 + M2 * (L1**2 + a2**2 + 2 * L1 * a2 * c2)
    m12 = J2 + M2 * (a2**2 + L1 * a2 * c2)
    m22 = J2 + M2 * a2**2
    h = M2 * L1 * a2 * s2
    c = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
    g = np.array([M1 * G * a1 * np.cos(q[0]) + M2 * G * (L1 * np.cos(q[0]) + a2 * np.cos(q[0] + q[1])),
                  M2 * G * a2 * np.cos(q[0] + q[1])])
    return np.array([[m11, m12], [m12, m22]]), c, g


def energy(q, qd):
    a1, a2 = L1 / 2, L2 / 2
    m, _, _ = lagrange(q, qd)
    v = M1 * G * a1 * np.sin(q[0]) + M2 * G * (L1 * np.sin(q[0]) + a2 * np.sin(q[0] + q[1]))
    return 0.5 * qd @ m @ qd + v


def reference(t_end=T_END):
    def rhs(_, y):
        m, c, g = lagrange(y[:2], y[2:])
        return np.concatenate([y[2:], np.linalg.solve(m, -c - g)])

    sol = solve_ivp(rhs, (0, t_end), [*Q0, 0, 0], method="DOP853", rtol=1e-11, atol=1e-12)
    return sol.y[:2, -1]


def joint_run(h, device, rho_inf=0.5, t_end=T_END, record=None):
    model, state, q = pendulum(device=device)
    state.q.assign(q)
    sim = JointCoordinates(model, SolverOptions(dt=h, rho_inf=rho_inf))
    sim.initialize(state)
    for _ in range(int(round(t_end / h))):
        sim.step(state)
        if record is not None:
            record.append((state.q.numpy()[0].copy(), state.v.numpy()[0, 12:14].copy()))
    assert state.status.numpy()[0] == Status.OK
    return state.q.numpy()[0], state


def test_double_pendulum_converges_to_lagrange_at_order_two(device):
    ref = reference()
    errs = [np.abs(joint_run(h, device)[0] - ref).max() for h in (0.01, 0.005, 0.0025)]
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 1e-3
    assert np.all(rates > 1.8), (errs, rates)


def test_residual_is_the_lagrange_equation(device, rng):
    """RNEA residual = M qdd + c + g of the hand-written Lagrange model at random states (no integration)."""
    model, state, _ = pendulum(batch=4, device=device)
    sim = JointCoordinates(model, SolverOptions(dt=1e-2))
    q, qd, qdd = (rng.uniform(-2, 2, (4, 2)) for _ in range(3))
    r, mass, _ = sim.evaluate(q, qd, qdd, state)
    for b in range(4):
        m, c, g = lagrange(q[b], qd[b])
        np.testing.assert_allclose(r[b], m @ qdd[b] + c + g, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mass[b], m, rtol=1e-12, atol=1e-14)


def test_tangents_against_finite_differences(device, rng):
    """CRBA's M = dr/dqdd and the iteration matrix dr/dx = M + cv C + cq K (its C, K by directional differences)
    against central differences of the residual; the driven two-link arm covers prescribed coordinates."""
    cases = [pendulum(batch=2, device=device)[:2]]
    b, _ = two_link(model="RR")
    b.add_load(1, force=(0.3, -0.2, 0.5), moment=(0.1, 0.0, -0.4))
    b.joints[1].stiffness[0], b.joints[1].damping[0] = 2.0, 0.3
    cases.append(b.finalize(batch=2, device=device))
    for model, state in cases:
        sim = JointCoordinates(model, SolverOptions(dt=1e-2))
        n = model.n_jcoord
        q, qd, x = (rng.uniform(-1, 1, (2, n)) for _ in range(3))
        state.time.assign(np.array([0.7, 2.1]))
        cq, cv = 0.3, 0.8
        _, mass, jac = sim.evaluate(q, qd, x, state, cq=cq, cv=cv)
        eps = 1e-6
        for c in range(n):
            e = np.zeros((2, n))
            e[:, c] = eps
            rp = sim.evaluate(q, qd, x + e, state)[0]
            rm = sim.evaluate(q, qd, x - e, state)[0]
            np.testing.assert_allclose(mass[:, :, c], (rp - rm) / (2 * eps), rtol=1e-7, atol=1e-8)
            rp = sim.evaluate(q + cq * e, qd + cv * e, x + e, state)[0]
            rm = sim.evaluate(q - cq * e, qd - cv * e, x - e, state)[0]
            np.testing.assert_allclose(jac[:, :, c], (rp - rm) / (2 * eps), rtol=1e-5, atol=1e-6)


def _tip_after(scene, coordinates, h, device, t_end):
    model, state, tip_node, tip_offset = scene(device)
    sim = make_solver(model, SolverOptions(dt=h), coordinates=coordinates)
    sim.initialize(state)
    for _ in range(int(round(t_end / h))):
        sim.step(state)
    assert state.status.numpy()[0] == Status.OK
    np.testing.assert_allclose(state.time.numpy()[0], t_end, rtol=1e-12)
    pose = state.pose.numpy()[0, tip_node]
    return pose[:3, 3] + pose[:3, :3] @ tip_offset, state.q.numpy()[0].copy()


def _driven_rr(device):
    b, hd = two_link(model="RR")
    return (*b.finalize(batch=1, device=device), hd.tip_node, hd.tip_offset)


def _free_pendulum(device):
    model, state, _ = pendulum(q_init=(0.0, 0.0), device=device)  # released from the horizontal (nodal poses agree)
    return model, state, 1, np.array([L2 / 2, 0.0, 0.0])


@pytest.mark.parametrize("scene", [_driven_rr, _free_pendulum], ids=["driven RR arm", "free pendulum, gravity"])
def test_joint_and_nodal_coordinates_approach_one_motion(device, scene):
    """The RR arm (joint 1 rest-to-rest, joint 2 passive) and the free double pendulum under gravity: joint and nodal
    coordinates approach one motion, their difference shrinking at order two (both are second-order integrators of
    the same equations)."""
    diffs = []
    for h in (0.01, 0.005):
        tip_j, q_j = _tip_after(scene, "joint", h, device, 1.0)
        tip_n, q_n = _tip_after(scene, "nodal", h, device, 1.0)
        diffs.append(max(np.abs(tip_j - tip_n).max(), np.abs(q_j - q_n).max()))
    assert diffs[1] < 1e-2 and diffs[0] / diffs[1] > 3.0, diffs


def test_energy_of_the_free_pendulum_at_rho_one(device):
    """Largest |E - E_0| over 2 s (E from the hand-written Lagrange model) falls as h^2 (no numerical damping)."""
    e0 = energy(np.array(Q0), np.zeros(2))
    drift, kinetic = [], 0.0
    for h in (0.01, 0.005):
        rec = []
        joint_run(h, device, rho_inf=1.0, t_end=2.0, record=rec)
        drift.append(max(abs(energy(q, qd) - e0) for q, qd in rec))
        kinetic = max(0.5 * qd @ lagrange(q, qd)[0] @ qd for q, qd in rec)
    assert drift[1] < 2e-3 * kinetic and drift[0] / drift[1] > 3.5, drift


def _slider(device, stiffness=0.0, mass=2.0):
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    n = b.add_body(mass, [0.1, 0.1, 0.1], position=(0.2, 0.0, 1.0))
    b.add_joint("prismatic", None, n, position=(0.2, 0.0, 1.0), axis=(0, 0, -1), stiffness=stiffness)
    return b.finalize(batch=1, device=device)


def test_prismatic_slider_is_analytic(device):
    """Free fall along the slider is integrated exactly (constant acceleration); on a spring k the motion is
    q = (m g / k)(1 - cos w t), reached at order two."""
    model, state = _slider(device)
    sim = JointCoordinates(model, SolverOptions(dt=0.05))
    sim.initialize(state)
    for _ in range(20):
        sim.step(state)
    np.testing.assert_allclose(state.q.numpy()[0, 0], 0.5 * G * 1.0**2, rtol=1e-12)
    np.testing.assert_allclose(state.pose.numpy()[0, 0, :3, 3], [0.2, 0.0, 1.0 - 0.5 * G], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(state.v.numpy()[0, 2], -G * 1.0, rtol=1e-12)  # body twist along world -z
    k, m = 50.0, 2.0
    w = np.sqrt(k / m)
    errs = []
    for h in (0.02, 0.01):
        model, state = _slider(device, stiffness=k, mass=m)
        sim = JointCoordinates(model, SolverOptions(dt=h))
        sim.initialize(state)
        for _ in range(int(round(1.0 / h))):
            sim.step(state)
        errs.append(abs(state.q.numpy()[0, 0] - m * G / k * (1 - np.cos(w * 1.0))))
    assert errs[1] < 1e-3 and errs[0] / errs[1] > 3.5, errs


def test_refusals_are_one_line(device):
    b, _ = two_link(model="RF")
    model, _ = b.finalize(batch=1, device=device)
    with pytest.raises(InputError, match="beam element") as e:
        JointCoordinates(model, SolverOptions(dt=1e-2))
    assert "\n" not in str(e.value)
    b = SceneBuilder()
    n = b.add_body(1.0, [1, 1, 1], position=(1, 0, 0))
    b.add_joint("spherical", None, n, position=(0, 0, 0))
    with pytest.raises(InputError, match="spherical") as e:
        JointCoordinates(b.finalize(batch=1, device=device)[0], SolverOptions(dt=1e-2))
    assert "\n" not in str(e.value)
    b = SceneBuilder()
    n1 = b.add_body(1.0, [1, 1, 1], position=(1, 0, 0))
    n2 = b.add_body(1.0, [1, 1, 1], position=(2, 0, 0))
    b.add_joint("revolute", None, n1, position=(0, 0, 0))
    b.add_joint("revolute", n1, n2, position=(1.5, 0, 0))
    b.add_joint("revolute", None, n2, position=(2.5, 0, 0))
    with pytest.raises(InputError, match="loop"):
        JointCoordinates(b.finalize(batch=1, device=device)[0], SolverOptions(dt=1e-2))
    with pytest.raises(InputError, match="coordinates"):
        make_solver(model, SolverOptions(dt=1e-2), coordinates="modal")


def test_a_failing_instance_leaves_the_others_alone(device):
    model, state, q = pendulum(batch=3, device=device)
    state.q.assign(q)
    tau = state.joint_force.numpy()
    tau[1, 0] = np.nan
    state.joint_force.assign(tau)
    sim = JointCoordinates(model, SolverOptions(dt=0.01))
    sim.initialize(state)
    for _ in range(10):
        sim.step(state)
    st = state.status.numpy()
    assert st[1] != Status.OK and state.frozen.numpy()[1] == 1 and st[0] == st[2] == Status.OK
    alone, _ = joint_run(0.01, device, t_end=0.1)
    np.testing.assert_array_equal(state.q.numpy()[0], alone)
    np.testing.assert_array_equal(state.q.numpy()[2], alone)


def test_prescribed_coordinates_follow_their_law(device):
    """A fully driven arm has no unknowns: its node poses follow the drive law by forward kinematics."""
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    n = b.add_body(1.0, [0.1, 0.1, 0.1], position=(1.0, 0, 0))
    b.add_joint("revolute", None, n, position=(0, 0, 0), axis=(0, 0, 1), drive=Drive.sine(0.5, 3.0))
    model, state = b.finalize(batch=1, device=device)
    sim = JointCoordinates(model, SolverOptions(dt=0.01))
    sim.initialize(state)
    for _ in range(37):
        sim.step(state)
    th = 0.5 * np.sin(3.0 * 0.37)
    np.testing.assert_allclose(state.pose.numpy()[0, 0, :3, 3], [np.cos(th), np.sin(th), 0.0], atol=1e-12)
    np.testing.assert_allclose(state.v.numpy()[0, 5], 1.5 * np.cos(3.0 * 0.37), rtol=1e-12)


def test_two_link_cli_runs_rr_on_joint_coordinates(device, tmp_path, capsys):
    """`flexwarp two-link --model RR --coordinates joint` writes the same kind of npz as the nodal run, with the
    same motion to integrator accuracy; a flexible model is refused in one line (exit 2)."""
    from flexwarp.cli import EXIT_INPUT, EXIT_OK, main

    tips = {}
    for coords in ("nodal", "joint"):
        out = tmp_path / f"{coords}.npz"
        assert main(["two-link", "--model", "RR", "--dt", "0.01", "--t-end", "1", "--quiet", "--device", device,
                     "--coordinates", coords, "--out", str(out)]) == EXIT_OK
        tips[coords] = np.load(out)["tip"]
    assert tips["joint"].shape == tips["nodal"].shape
    assert np.abs(tips["joint"] - tips["nodal"]).max() < 1e-3
    capsys.readouterr()
    assert main(["two-link", "--model", "RF", "--quiet", "--device", device, "--coordinates", "joint"]) == EXIT_INPUT
    err = capsys.readouterr().err.strip()
    assert "beam element" in err and "\n" not in err


def test_screw_joint_descends_at_the_closed_form_rate(device):
    """A body on a vertical screw of pitch p under gravity: (m p^2 + J) qddot = -m g p, constant, so integrated
    exactly; the pose turns by q and drops by p q."""
    m, jz, p = 1.5, 0.02, 0.05
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    n = b.add_body(m, [0.03, 0.03, jz], position=(0.0, 0.0, 2.0))
    b.add_joint("screw", None, n, position=(0.0, 0.0, 2.0), axis=(0, 0, 1), pitch=p)
    model, state = b.finalize(batch=1, device=device)
    sim = JointCoordinates(model, SolverOptions(dt=0.02))
    sim.initialize(state)
    for _ in range(25):
        sim.step(state)
    q = -0.5 * m * G * p / (m * p * p + jz) * 0.5**2
    np.testing.assert_allclose(state.q.numpy()[0, 0], q, rtol=1e-11)
    h = state.pose.numpy()[0, 0]
    np.testing.assert_allclose(h[:3, 3], [0.0, 0.0, 2.0 + p * q], atol=1e-12)
    np.testing.assert_allclose(h[:2, :2], [[np.cos(q), -np.sin(q)], [np.sin(q), np.cos(q)]], atol=1e-12)


def test_rigid_joint_welds_the_links_into_one_compound_pendulum(device):
    """Link 2 welded to link 1 by a rigid joint: the compound pendulum I_O theta'' = -g(theta, 0)_1 (the Lagrange
    model above with q2 = 0), integrated by scipy; joint coordinates reach it at order two."""
    m11 = lagrange(np.zeros(2), np.zeros(2))[0][0, 0]

    def rhs(_, y):
        return [y[1], -lagrange(np.array([y[0], 0.0]), np.zeros(2))[2][0] / m11]

    ref = solve_ivp(rhs, (0, T_END), [Q0[0], 0.0], method="DOP853", rtol=1e-11, atol=1e-12).y[0, -1]
    errs = []
    for h in (0.01, 0.005):
        b = SceneBuilder(gravity=(0.0, -G, 0.0))
        n1 = b.add_body(M1, [1e-3, J1, J1], position=(L1 / 2, 0, 0))
        n2 = b.add_body(M2, [1e-3, J2, J2], position=(L1 + L2 / 2, 0, 0))
        b.add_joint("revolute", None, n1, position=(0, 0, 0), axis=(0, 0, 1), q_init=0.0)
        b.add_joint("rigid", n1, n2, position=(L1, 0, 0))
        model, state = b.finalize(batch=1, device=device)
        state.q.assign(np.array([[Q0[0]]]))
        sim = JointCoordinates(model, SolverOptions(dt=h))
        sim.initialize(state)
        for _ in range(int(round(T_END / h))):
            sim.step(state)
        errs.append(abs(state.q.numpy()[0, 0] - ref))
        # the welded body keeps its place on link 1
        h1, h2 = state.pose.numpy()[0]
        weld = np.eye(4)
        weld[0, 3] = (L1 + L2) / 2
        np.testing.assert_allclose(np.linalg.inv(h1) @ h2, weld, atol=1e-12)
    assert errs[1] < 1e-4 and errs[0] / errs[1] > 3.5, errs

