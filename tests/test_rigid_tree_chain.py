"""Joint coordinates on a revolute-prismatic-revolute chain (formulation Sec. 15) against an independent model
written here: D'Alembert's principle (Kane's equations) with the chain's kinematics in closed form, with gravity in
two directions, a dead load (force and moment, scaled by the load factor), a spring, damper and applied force on
every joint; the residual at random states, the motion (scipy, order 2 in h) and a heterogeneous batch."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.finalize import finalize_batch
from flexwarp.kernels.codes import Status
from flexwarp.solver import SolverOptions
from flexwarp.solver.rigid_tree import JointCoordinates, make_solver

GRAV = np.array([2.0, -9.81])  # in-plane gravity [m/s^2] (x, y)
LOAD_F, LOAD_N, LOAD_FACTOR = np.array([0.4, -0.9]), 0.25, 0.7  # dead load on body 3 [N, N m], its factor
K = np.array([3.0, 40.0, 1.5])  # joint springs [N m/rad, N/m, N m/rad]
REST = np.array([0.2, 0.05, -0.3])  # their rest values [rad, m, rad]
C = np.array([0.1, 0.8, 0.05])  # joint damping [N m s/rad, N s/m, N m s/rad]
TAU = np.array([0.3, -0.5, 0.1])  # applied joint forces [N m, N, N m]
Q0, QD0 = np.array([0.5, 0.1, -0.4]), np.array([0.0, 0.3, 1.0])


def params(scale=1.0):
    """m1, m2, m3 [kg], I1, I2, I3 about the COMs (z) [kg m^2], a1 (COM 1), d0 (slider at q2 = 0), c (slider to
    joint 3), a3 (joint 3 to COM 3) [m]."""
    return dict(m=np.array([1.2, 0.6, 0.4]) * scale, i=np.array([0.08, 0.01, 0.02]) * scale, a1=0.35 * scale,
                d0=0.5 * scale, c=0.1 * scale, a3=0.25 * scale)


def builder(p):
    """The chain in the x-y plane, along +x at q = 0: joint 1 about z at the origin, joint 2 slides body 2 along link
    1 (+x at q = 0), joint 3 about z at the end of body 2."""
    b = SceneBuilder(gravity=(GRAV[0], GRAV[1], 0.0))
    m, i, a1, d0, c, a3 = p["m"], p["i"], p["a1"], p["d0"], p["c"], p["a3"]
    n1 = b.add_body(m[0], [1e-3, 1e-3, i[0]], position=(a1, 0, 0))
    n2 = b.add_body(m[1], [1e-3, 1e-3, i[1]], position=(d0, 0, 0))
    n3 = b.add_body(m[2], [1e-3, 1e-3, i[2]], position=(d0 + c + a3, 0, 0))
    for j, (kind, par, child, pos, axis) in enumerate([("revolute", None, n1, (0, 0, 0), (0, 0, 1)),
                                                      ("prismatic", n1, n2, (d0, 0, 0), (1, 0, 0)),
                                                      ("revolute", n2, n3, (d0 + c, 0, 0), (0, 0, 1))]):
        b.add_joint(kind, par, child, position=pos, axis=axis, damping=C[j], stiffness=K[j], rest=REST[j])
    b.add_load(n3, force=(LOAD_F[0], LOAD_F[1], 0.0), moment=(0.0, 0.0, LOAD_N))
    return b


def kane(p, q, qd):
    """Mass matrix M(q) and the rest of the residual, bias(q, qd) = r(q, qd, 0): r = M qdd + bias =
    sum_i [m_i J_i^T (p_i'' - g) + I_i Jw_i^T phi_i''] - J_3^T f - Jw_3^T n + K (q - rest) + C qd - tau."""
    m, inert, a1, d0, c, a3 = p["m"], p["i"], p["a1"], p["d0"], p["c"], p["a3"]
    e1, n1 = np.array([np.cos(q[0]), np.sin(q[0])]), np.array([-np.sin(q[0]), np.cos(q[0])])
    e13, n13 = np.array([np.cos(q[0] + q[2]), np.sin(q[0] + q[2])]), np.array([-np.sin(q[0] + q[2]),
                                                                              np.cos(q[0] + q[2])])
    s, r = d0 + q[1], d0 + q[1] + c
    jv = [np.column_stack([a1 * n1, 0 * e1, 0 * e1]), np.column_stack([s * n1, e1, 0 * e1]),
          np.column_stack([r * n1 + a3 * n13, e1, a3 * n13])]
    jw = [np.array([1.0, 0, 0]), np.array([1.0, 0, 0]), np.array([1.0, 0, 1.0])]
    w1, w13 = qd[0], qd[0] + qd[2]
    # velocity-product accelerations (qdd = 0) of the COMs and angular accelerations (zero: planar)
    acc = [-a1 * w1**2 * e1, 2 * qd[1] * w1 * n1 - s * w1**2 * e1,
           2 * qd[1] * w1 * n1 - r * w1**2 * e1 - a3 * w13**2 * e13]
    mass = sum(m[k] * jv[k].T @ jv[k] + inert[k] * np.outer(jw[k], jw[k]) for k in range(3))
    bias = sum(m[k] * jv[k].T @ (acc[k] - GRAV) for k in range(3))
    bias = bias - LOAD_FACTOR * (jv[2].T @ LOAD_F + jw[2] * LOAD_N) + K * (q - REST) + C * qd - TAU
    return mass, bias


def _setup(builders, device, h=1e-2):
    model, state = finalize_batch(builders, device=device)
    nb = model.batch
    tau = state.joint_force.numpy()
    tau[:, :3] = TAU
    state.joint_force.assign(tau)
    state.load_factor.assign(np.full(nb, LOAD_FACTOR))
    return model, state, JointCoordinates(model, SolverOptions(dt=h))


def test_residual_and_mass_matrix_are_kanes_equations(device, rng):
    """r(q, qdot, qddot) and M(q) of the kernel equal the closed-form Kane model at random states, for two
    instances of different size in one batch."""
    ps = [params(1.0), params(1.4)]
    model, state, sim = _setup([builder(p) for p in ps], device)
    assert model.n_jcoord == 3
    q, qd, qdd = (rng.uniform(-1.5, 1.5, (2, 3)) for _ in range(3))
    r, mass, _ = sim.evaluate(q, qd, qdd, state)
    for b, p in enumerate(ps):
        m_ref, bias = kane(p, q[b], qd[b])
        np.testing.assert_allclose(mass[b], m_ref, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(r[b], m_ref @ qdd[b] + bias, rtol=1e-11, atol=1e-12)


def _run(builders, device, h, t_end=1.0):
    model, state, sim = _setup(builders, device, h)
    nb = model.batch
    state.q.assign(np.tile(Q0, (nb, 1)))
    v = state.v.numpy()
    v[:, 6 * model.n_node:6 * model.n_node + 3] = QD0
    state.v.assign(v)
    sim.initialize(state)
    for _ in range(int(round(t_end / h))):
        sim.step(state)
    assert np.all(state.status.numpy() == Status.OK)
    return state.q.numpy(), state


def test_chain_motion_converges_to_kane_at_order_two(device):
    """q(1 s) of the chain (two sizes in one batch) against scipy's DOP853 solve of the Kane model: error < 1e-3 and
    falling at order two; the node poses written back are the chain's forward kinematics."""
    ps = [params(1.0), params(1.4)]
    refs = []
    for p in ps:
        def rhs(_, y, p=p):
            m_ref, bias = kane(p, y[:3], y[3:])
            return np.concatenate([y[3:], np.linalg.solve(m_ref, -bias)])

        refs.append(solve_ivp(rhs, (0, 1.0), [*Q0, *QD0], method="DOP853", rtol=1e-11, atol=1e-12).y[:3, -1])
    errs = []
    for h in (0.01, 0.005):
        q, state = _run([builder(p) for p in ps], device, h)
        errs.append(max(np.abs(q[b] - refs[b]).max() for b in range(2)))
    assert errs[1] < 1e-3 and errs[0] / errs[1] > 3.5, errs
    pose = state.pose.numpy()
    for b, p in enumerate(ps):
        qb = q[b]
        e13 = np.array([np.cos(qb[0] + qb[2]), np.sin(qb[0] + qb[2])])
        e1 = np.array([np.cos(qb[0]), np.sin(qb[0])])
        np.testing.assert_allclose(pose[b, 2, :2, 3], (p["d0"] + qb[1] + p["c"]) * e1 + p["a3"] * e13, atol=1e-12)
        np.testing.assert_allclose(pose[b, 1, :2, 3], (p["d0"] + qb[1]) * e1, atol=1e-12)


def test_batch_instances_equal_their_single_runs(device):
    """Each instance of a heterogeneous batch is stepped as if alone (bit for bit)."""
    ps = [params(1.0), params(1.4)]
    q_batch, _ = _run([builder(p) for p in ps], device, 0.01, t_end=0.2)
    for b, p in enumerate(ps):
        q_one, _ = _run([builder(p)], device, 0.01, t_end=0.2)
        np.testing.assert_array_equal(q_batch[b], q_one[0])


def _hanging_chain(n_links):
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    prev = None
    for k in range(n_links):
        node = b.add_body(1.0, [0.1, 0.1, 0.1], position=(k + 0.5, 0, 0))
        b.add_joint("revolute", prev, node, position=(k, 0, 0))
        prev = node
    return b


def test_more_refusals_are_one_line(device):
    """Scenes the joint-coordinate solver does not take, each refused by one InputError line naming why: too many
    coordinates, a body hanging from nothing, joints that close on themselves away from the ground, a contact pair
    on a rigid body, a two-coordinate joint."""
    b9 = _hanging_chain(9)
    free = _hanging_chain(1)
    free.add_body(1.0, [0.1, 0.1, 0.1], position=(3.0, 0, 0))
    cycle = SceneBuilder()
    n1 = cycle.add_body(1.0, [1, 1, 1], position=(1, 0, 0))
    n2 = cycle.add_body(1.0, [1, 1, 1], position=(2, 0, 0))
    cycle.add_joint("revolute", n1, n2, position=(1.5, 0, 0))
    cycle.add_joint("revolute", n2, n1, position=(1.5, 0, 0))
    contact = _hanging_chain(2)
    contact.add_contact(1, contact.add_ground(point=(0, 0, -1.0)), stiffness=1e4, radius=0.1)
    cyl = SceneBuilder()
    cyl.add_joint("cylindrical", None, cyl.add_body(1.0, [1, 1, 1], position=(1, 0, 0)), position=(0, 0, 0))
    for builder, why in ((b9, "at most 8 passive coordinates"), (free, "node 1 is not the child of a joint"),
                         (cycle, "loop that does not reach the ground"), (contact, "contact pair"),
                         (cyl, "joint 0 is cylindrical")):
        model, _ = builder.finalize(batch=1, device=device)
        with pytest.raises(InputError, match=why) as e:
            JointCoordinates(model, SolverOptions(dt=1e-2))
        assert "\n" not in str(e.value)


def test_node_twists_that_are_not_joint_rates_are_refused(device):
    """A body given a spin by SceneBuilder.set_rotation_about (node twists only, joint rate 0) moves in the nodal
    formulation but would stand still on joint coordinates: initialize refuses it in one line and leaves the State
    as it was; the same spin given as the joint's initial_rate runs, and both formulations then agree."""
    def spun(as_rate):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        n = b.add_body(1.0, [0.1, 0.1, 0.1], position=(1.0, 0, 0))
        b.add_joint("revolute", None, n, position=(0, 0, 0), axis=(0, 0, 1), initial_rate=2.0 if as_rate else None)
        if not as_rate:
            b.set_rotation_about((0.0, 0.0, 2.0), nodes=[n])
        return b.finalize(batch=2, device=device)

    model, state = spun(False)
    before = state.to_numpy()
    with pytest.raises(InputError, match="initial twist of node 0") as e:
        JointCoordinates(model, SolverOptions(dt=0.01)).initialize(state)
    assert "\n" not in str(e.value)
    for key, val in state.to_numpy().items():
        np.testing.assert_array_equal(val, before[key])
    angles = {}
    for coords, as_rate in (("joint", True), ("nodal", False)):
        model, state = spun(as_rate)
        sim = make_solver(model, SolverOptions(dt=0.01), coordinates=coords)
        sim.initialize(state)
        for _ in range(10):
            sim.step(state)
        pose = state.pose.numpy()[0, 0]
        angles[coords] = np.arctan2(pose[1, 3], pose[0, 3])
    np.testing.assert_allclose(angles["joint"], 0.2, rtol=1e-12)  # free spin at 2 rad/s for 0.1 s
    np.testing.assert_allclose(angles["nodal"], 0.2, rtol=1e-9)
