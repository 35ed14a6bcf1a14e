"""Initial rates of passive joint coordinates (issue 17): the node velocities finalize derives satisfy the
velocity-level constraint of every joint (central differences of Phi along the motion, in NumPy), match the
rigid-chain kinematics, and a pendulum released with a rate rises to the height energy conservation predicts."""

import numpy as np
import pytest
from scene_cases import SCENES

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.io.scene_loader import load_scene
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions

MAT = Material(E=2.0e9, nu=0.3, rho=1000.0)
SEC = Section.rectangle(0.02, 0.03)


def phi(jt, ha, hb, q):
    """Phi = log(exp(-A q) C_A^-1 H_A^-1 H_B C_B) (formulation Sec. 4.2), in NumPy."""
    x = se3np.inv(jt.ca) @ se3np.inv(ha) @ hb @ jt.cb
    return se3np.log(se3np.exp(-(jt.axes[:, : jt.ncoord] @ q)) @ x)


def velocity_constraint(b, model, state, eps=1e-5):
    """dPhi/dt of every joint at t = 0, by central differences along H exp(t v), q + t qdot."""
    pose, v, q = state.pose.numpy()[0], state.v.numpy()[0], state.q.numpy()[0]
    adr = model.joint_coord_adr.numpy()
    def at(j, t):
        jt = b.joints[j]
        hs = [np.eye(4) if n < 0 else pose[n] @ se3np.exp(t * v[6 * n : 6 * n + 6]) for n in (jt.parent, jt.child)]
        k = jt.ncoord
        qj = q[adr[j] : adr[j] + k] + t * v[6 * model.n_node + adr[j] : 6 * model.n_node + adr[j] + k]
        return phi(jt, hs[0], hs[1], qj)

    return np.array([(at(j, eps) - at(j, -eps)) / (2 * eps) for j in range(len(b.joints))])


def spatial_chain():
    """Ground -revolute- beam -spherical- body -prismatic- body -planar- body, built from rest, all with rates."""
    b = SceneBuilder(gravity=(0, 0, -9.81))
    beam = b.add_beam((0, 0, 0), (0.5, 0.1, 0.0), 3, SEC, MAT)
    b1 = b.add_body(1.0, [0.01, 0.02, 0.03], position=(0.7, 0.1, 0.1), rotation=se3np.so3_exp([0.1, 0.2, 0.3]))
    b2 = b.add_body(0.5, [0.01, 0.01, 0.01], position=(0.9, 0.0, 0.2))
    b3 = b.add_body(0.3, [0.01, 0.01, 0.01], position=(1.0, 0.2, 0.2))
    b.add_joint("revolute", None, beam.first, axis=(0, 0.3, 1), initial_rate=1.5)
    b.add_joint("spherical", beam.last, b1, position=(0.55, 0.1, 0.05), initial_rate=(0.3, -0.7, 1.1),
                q_init=(0.2, 0.1, -0.3))
    b.add_joint("prismatic", b1, b2, position=(0.8, 0.05, 0.15), axis=(1, 1, 0), initial_rate=0.4)
    j = b.add_joint("planar", b2, b3, position=(0.95, 0.1, 0.2), axis=(0, 1, 1))
    b.set_joint_rate(j, (0.2, -0.1, 2.0))
    return b


def test_node_velocities_satisfy_every_joints_velocity_constraint(device):
    b = spatial_chain()
    model, state = b.finalize(device=device)
    v = state.v.numpy()[0]
    nn = model.n_node
    np.testing.assert_allclose(v[6 * nn :], [1.5, 0.3, -0.7, 1.1, 0.4, 0.2, -0.1, 2.0])
    assert np.abs(v[: 6 * nn]).min() >= 0 and np.abs(v[: 6 * nn]).max() > 0.5
    np.testing.assert_allclose(velocity_constraint(b, model, state), 0.0, atol=1e-9)


def test_revolute_chain_velocities_are_the_rigid_chain_kinematics(device):
    """Two links on parallel vertical hinges from rest: the tip body turns at w1 + w2 and moves at
    w1 x r_tip + w2 x (r_tip - r_elbow)."""
    w1, w2 = 0.8, -2.1
    b = SceneBuilder(gravity=(0, 0, 0))
    l1 = b.add_body(1.0, [0.01, 0.01, 0.01], position=(0.5, 0, 0))
    l2 = b.add_body(1.0, [0.01, 0.01, 0.01], position=(1.3, 0.2, 0), rotation=se3np.so3_exp([0, 0, 0.4]))
    b.add_joint("revolute", None, l1, position=(0, 0, 0), initial_rate=w1)
    b.add_joint("revolute", l1, l2, position=(1.0, 0, 0), initial_rate=w2)
    model, state = b.finalize(device=device)
    v = state.v.numpy()[0]
    r2 = b.node_pose[l2][:3, :3]
    omega = np.array([0, 0, w1 + w2])
    vel = np.cross([0, 0, w1], [1.3, 0.2, 0]) + np.cross([0, 0, w2], [0.3, 0.2, 0])
    np.testing.assert_allclose(r2 @ v[6 * l2 + 3 : 6 * l2 + 6], omega, atol=1e-14)
    np.testing.assert_allclose(r2 @ v[6 * l2 : 6 * l2 + 3], vel, atol=1e-14)


def test_pendulum_released_with_a_rate_rises_to_the_energy_height(device):
    """A compound pendulum hanging straight down, given w0: (1/2) I_hinge w0^2 = m g dz (rho_inf = 0.9, h = 2 ms:
    the numerical dissipation over the quarter swing is below 1e-4 of the height)."""
    m, arm, g, w0 = 2.0, 0.6, 9.81, 3.0
    i_com = 0.02
    b = SceneBuilder(gravity=(0, 0, -g))
    body = b.add_body(m, [i_com, i_com, i_com], position=(0, 0, -arm))
    b.add_joint("revolute", None, body, position=(0, 0, 0), axis=(0, 1, 0), initial_rate=w0)
    model, state = b.finalize(device=device)
    np.testing.assert_allclose(velocity_constraint(b, model, state), 0.0, atol=1e-9)
    sim = GeneralizedAlpha(model, SolverOptions(dt=2e-3, rho_inf=0.9, atol=1e-12, rtol=1e-12))
    sim.initialize(state)
    z_max = -arm
    for _ in range(400):
        sim.step(state)
        z_max = max(z_max, state.pose.numpy()[0, body, 2, 3])
    assert np.all(state.status.numpy() == 0)
    rise = 0.5 * (i_com + m * arm**2) * w0**2 / (m * g)
    assert rise < 2 * arm
    assert z_max + arm == pytest.approx(rise, rel=1e-4)


def test_initial_rate_in_a_closed_loop_or_on_a_driven_joint_is_refused():
    b, _, _ = load_scene(SCENES / "four_bar.toml")
    b.set_joint_rate(1, 1.0)
    with pytest.raises(InputError, match="closes a loop"):
        b.finalize()
    from flexwarp.builder import Drive
    b = SceneBuilder()
    n = b.add_body(1.0, [0.1, 0.1, 0.1])
    with pytest.raises(InputError, match="only passive"):
        b.add_joint("revolute", None, n, drive=Drive.sine(0.1, 1.0), initial_rate=1.0)


SCENE = """
[scene]
name = "rates"
gravity = [0.0, 0.0, -9.81]

[[body]]
name = "link"
mass = 1.0
inertia = [0.01, 0.01, 0.01]
position = [0.5, 0.0, 0.0]

[[joint]]
name = "hinge"
type = "revolute"
parent = "ground"
child = "link"
position = [0.0, 0.0, 0.0]
axis = [0.0, 1.0, 0.0]
qdot_init = 2.0
stiffness = 40.0
rest = 0.25

[solver]
dt = 0.01
"""


def test_scene_file_rates_and_springs_reach_the_model(device):
    b, _, _ = load_scene(SCENE)
    model, state = b.finalize(device=device)
    assert model.joint_stiffness.numpy()[0, 0, 0] == 40.0 and model.joint_rest.numpy()[0, 0, 0] == 0.25
    v = state.v.numpy()[0]
    # the link turns about +y at 2 rad/s: its centre moves along -z at 1 m/s
    np.testing.assert_allclose(v[:6], [0, 0, -1.0, 0, 2.0, 0], atol=1e-15)
    with pytest.raises(InputError, match=r"joint\[0\]\.stiffness"):
        load_scene(SCENE.replace("stiffness = 40.0", "stiffness = -1.0"))
    driven = SCENE.replace("qdot_init = 2.0", 'drive = { type = "sine", amplitude = 0.1, rate = 1.0 }')
    with pytest.raises(InputError, match="no stiffness on a driven joint"):
        load_scene(driven)
