"""solve_static(..., hold=...): held passive coordinates give the equilibrium of the mechanism with those
coordinates driven to their current values (the "static twin" built with target drives)."""
import math

import numpy as np
import pytest

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.errors import InputError
from flexwarp.sections import ALUMINIUM_6061, Section
from flexwarp.solver import solve_static

ELBOW = 0.7  # elbow angle [rad]


def ff_arm(gravity, elbow_by_target_drive=False, elements=2):
    """Two-link FF arm (tube links of 1.5 m in the xy plane, joint axes z), shoulder driven rest-to-rest (q = 0 at
    t = 0), elbow passive at ELBOW, or driven there by a target drive (the twin)."""
    b = SceneBuilder(gravity=gravity)
    sec = Section.tube(0.030, 0.027, ALUMINIUM_6061.nu)
    link1 = b.add_beam((0, 0, 0), (1.5, 0, 0), elements, sec, ALUMINIUM_6061)
    end = (1.5 + 1.5 * math.cos(ELBOW), 1.5 * math.sin(ELBOW), 0.0)
    link2 = b.add_beam((1.5, 0, 0), end, elements, sec, ALUMINIUM_6061)
    b.add_mass(link2.last, 0.5)
    b.add_joint("revolute", None, link1.first, position=(0, 0, 0), axis=(0, 0, 1),
                drive=Drive.rest_to_rest(2 * math.pi, 2 * math.pi))
    if elbow_by_target_drive:
        b.add_joint("revolute", link1.last, link2.first, position=(1.5, 0, 0), axis=(0, 0, 1),
                    drive=Drive.target(ELBOW))
    else:
        b.add_joint("revolute", link1.last, link2.first, position=(1.5, 0, 0), axis=(0, 0, 1), q_init=[ELBOW])
    return b


# gravity along -z: the elbow carries no torque (passive statics is singular); along -y it does
@pytest.mark.parametrize("gravity", [(0.0, 0.0, -9.81), (0.0, -9.81, 0.0)])
@pytest.mark.parametrize("hold", ["passive", [1]])
def test_held_elbow_gives_the_equilibrium_of_the_target_driven_twin(gravity, hold, device):
    model, state = ff_arm(gravity).finalize(batch=2, device=device)
    twin_model, twin_state = ff_arm(gravity, elbow_by_target_drive=True).finalize(batch=2, device=device)
    assert model.n_jcoord == 1 and twin_model.n_jcoord == 0
    q_before = state.q.numpy().copy()
    np.testing.assert_array_equal(q_before, ELBOW)
    solve_static(model, state, load_steps=2, hold=hold)
    solve_static(twin_model, twin_state, load_steps=2)
    pose, twin_pose = state.pose.numpy(), twin_state.pose.numpy()
    sag = np.abs(pose[:, :, :3, 3] - ff_arm(gravity).finalize(device=device)[1].pose.numpy()[:1, :, :3, 3]).max()
    assert sag > 1e-4  # the arm did deflect
    np.testing.assert_allclose(pose, twin_pose, rtol=0, atol=1e-10)
    lam, twin_lam = state.lam.numpy(), twin_state.lam.numpy()
    np.testing.assert_allclose(lam, twin_lam, rtol=0, atol=1e-10 * max(1.0, np.abs(twin_lam).max()))
    np.testing.assert_array_equal(state.q.numpy(), q_before)  # the held coordinate did not move


def test_unheld_elbow_under_in_plane_gravity_moves(device):
    model, state = ff_arm((0.0, -9.81, 0.0)).finalize(device=device)
    solve_static(model, state, load_steps=4, max_iter=100)
    assert abs(state.q.numpy()[0, 0] - ELBOW) > 0.1  # without hold the elbow swings towards hanging


@pytest.mark.parametrize("hold, words", [
    ([0], ["joint 0", "driven", "rest_to_rest"]),
    ([2], ["0..1", "2"]),
    ([-1], ["0..1", "-1"]),
    ([True], ["0..1", "True"]),
    ("all", ["'passive'", "'all'"]),
    (1, ["sequence", "1"]),
])
def test_hold_of_a_driven_or_unknown_joint_is_a_one_line_input_error(hold, words, device):
    model, state = ff_arm((0.0, 0.0, -9.81)).finalize(device=device)
    with pytest.raises(InputError) as err:
        solve_static(model, state, hold=hold)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_hold_of_a_rigid_joint_is_an_input_error(device):
    b = SceneBuilder(gravity=(0, 0, -9.81))
    sec = Section.tube(0.030, 0.027, ALUMINIUM_6061.nu)
    beam = b.add_beam((0, 0, 0), (1.0, 0, 0), 2, sec, ALUMINIUM_6061)
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    model, state = b.finalize(device=device)
    with pytest.raises(InputError, match="joint 0.*has no coordinate"):
        solve_static(model, state, hold=[0])
