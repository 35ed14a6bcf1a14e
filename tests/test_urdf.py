"""URDF import: a rigid and a flexible two-link arm through the API, origins, axes and inertial frames, and bad
URDF files named with their line."""
import re

import numpy as np
import pytest
from scene_cases import URDF

from flexwarp.errors import InputError
from flexwarp.io.urdf import load_urdf
from flexwarp.sections import Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions


def test_load_urdf_api_rigid_and_flexible(device):
    b, info = load_urdf(URDF)
    assert [info["refs"][k][0] for k in ("base_link", "link1", "link2")] == ["ground", "body", "body"]
    assert info["joint_names"] == ["joint1", "joint2"] and len(b.node_pose) == 2
    b2, info2 = load_urdf(URDF, flexible={"link1": {"section": Section.tube(0.03, 0.027), "material": "aluminium_6061",
                                                    "elements": 3}})
    beam = info2["refs"]["link1"][1]
    assert len(beam.elements) == 3
    np.testing.assert_allclose(b2.node_pose[beam.last][:3, 3], [1.5, 0, 0], atol=1e-15)  # joint1 -> joint2 segment
    model, state = b2.finalize(batch=2, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2))
    sim.initialize(state)
    for _ in range(5):
        sim.step(state)
    assert np.all(state.status.numpy() == 0)


@pytest.mark.parametrize("old,new,expect", [
    ('<axis xyz="0 0 1"/>\n  </joint>\n  <joint name="joint2"', '<axis xyz="0 0"/>\n  </joint>\n  <joint name="joint2"',
     ["two_link.urdf:", "joint 'joint1'", "<axis xyz>", "'0 0'"]),
    ('<child link="link2"/>', '<child link="link9"/>', ["joint 'joint2'", "'link9'", "<child link>"]),
    ('type="continuous"', 'type="floating"', ["joint 'joint1'", "'floating'", "not supported"]),
    ('<mass value="0.1"/>', '<mass value="-0.1"/>', ["link 'tool'", "'-0.1'", ">= 0"]),
    ("</robot>", "</robt>", ["invalid XML", "mismatched tag"]),
])
def test_bad_urdf_messages(tmp_path, old, new, expect):
    text = URDF.read_text()
    assert old in text
    p = tmp_path / "two_link.urdf"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as e:
        load_urdf(p)
    for s in expect:
        assert s in str(e.value), (s, str(e.value))
    assert re.search(r"two_link\.urdf:\d+: ", str(e.value))


def test_urdf_origins_axes_and_inertial_frames(tmp_path):
    """Joint origin rpy and xyz compose down the tree; the axis is in the joint frame; the inertial origin sets the
    body node; a dict section works through the API."""
    p = tmp_path / "pendulum.urdf"
    p.write_text("""<robot name="p">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0 0 -0.5" rpy="0 0 0.3"/><mass value="2"/>
    <inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.01"/></inertial></link>
  <link name="tip"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 1" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><dynamics damping="0.3"/></joint>
  <joint name="wrist" type="prismatic"><parent link="arm"/><child link="tip"/><origin xyz="0 0 -1"/>
    <axis xyz="0 0 1"/></joint>
</robot>""")
    b, info = load_urdf(p)
    arm, tip = info["refs"]["arm"][1], info["refs"]["tip"][1]
    rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])
    np.testing.assert_allclose(b.node_pose[arm][:3, 3], [0, 0, 1] + rx @ [0, 0, -0.5], atol=1e-15)
    np.testing.assert_allclose(b.joints[0].ca[:3, 2], [0, -1, 0], atol=1e-15)  # world axis R_x(90) z
    assert b.joints[0].damping[0] == 0.3 and b.joints[1].kind == "prismatic"
    np.testing.assert_allclose(b.node_pose[tip][:3, 3], [0, 0, 1] + rx @ [0.1, 0, -1], atol=1e-15)
    b2, info2 = load_urdf(p, flexible={"arm": {"section": {"type": "circle", "d": 0.02}, "material": "steel",
                                               "elements": 2}})
    beam = info2["refs"]["arm"][1]
    np.testing.assert_allclose(b2.node_pose[beam.last][:3, 3], [0, 0, 1] + rx @ [0, 0, -1], atol=1e-15)
    assert b2.joints[1].parent == beam.last
    with pytest.raises(InputError, match=r"flexible\.arm\.section\.d: expected a positive number \[m\], got -0.02"):
        load_urdf(p, flexible={"arm": {"section": {"type": "circle", "d": -0.02}, "material": "steel", "elements": 2}})


