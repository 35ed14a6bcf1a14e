"""Scene files with [ground], [[obstacle]] and [[contact]] (flexwarp.io.contact_tables): they build the same
contact model as the Python API, and bad contact input is one line naming the file, the field and the value."""
import numpy as np
import pytest

from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.io.scene_loader import load_scene
from flexwarp.sections import Material, Section

SCENE = """
[scene]
gravity = [0, 0, -9.81]

[[body]]
name = "ball"
mass = 1.0
inertia = [0.001, 0.001, 0.001]
position = [0.0, 0.0, 0.3]
free = true

[[beam]]
name = "rod"
start = [1.0, 0.0, 0.05]
end = [2.0, 0.0, 0.05]
elements = 4
section = { type = "circle", d = 0.02 }
material = { E = 5e6, nu = 0.45, rho = 1100 }

[[joint]]
type = "spherical"
parent = "ground"
child = "rod.start"

[ground]
normal = [0, 0, 1]

[[obstacle]]
name = "rock"
type = "box"
position = [1.5, 0, -0.1]
half_extents = [0.2, 0.2, 0.1]

[[contact]]
at = "ball"
obstacle = "ground"
radius = 0.05
stiffness = 1e4
damping = 10.0
friction = 0.3

[[contact]]
at = "rod"
obstacle = "rock"
stiffness = 2e5
friction = 0.5
samples = 3
"""


def api_builder():
    b = SceneBuilder()
    ball = b.add_body(1.0, [0.001] * 3, position=(0, 0, 0.3))
    rod = b.add_beam((1.0, 0, 0.05), (2.0, 0, 0.05), 4, Section.circle(0.02, 0.45), Material(5e6, 0.45, 1100.0))
    b.add_joint("spherical", None, rod.first)
    g = b.add_ground()
    rock = b.add_obstacle("box", (1.5, 0, -0.1), size=(0.2, 0.2, 0.1))
    b.add_contact(ball, g, 1e4, radius=0.05, damping=10.0, friction=0.3)
    b.add_contact(rod, rock, 2e5, friction=0.5, samples=3)
    return b


def test_scene_file_builds_the_api_contact_model():
    b, _, _ = load_scene(SCENE)
    cm, ref = b.finalize()[0].contact, api_builder().finalize()[0].contact
    assert (cm.n_obstacle, cm.n_npoint, cm.n_celem, cm.n_epoint) == (2, 1, 4, 12)
    for name in ("obstacle_kind", "obstacle_pose", "obstacle_size", "npoint_param", "npoint_offset", "epoint_s",
                 "epoint_weight", "epoint_param", "celem_elem", "cnode_node"):
        np.testing.assert_allclose(getattr(cm, name).numpy(), getattr(ref, name).numpy(), rtol=1e-15, err_msg=name)
    # the rod's radius defaults to its section's outer radius, 1 cm
    np.testing.assert_allclose(cm.epoint_param.numpy()[0, :, 0], 0.01, rtol=1e-14)


@pytest.mark.parametrize("old,new,expect", [
    ("half_extents = [0.2, 0.2, 0.1]", "half_extents = [0.2, 0.0, 0.1]",
     r"s\.toml:{line}: obstacle\[0\]\.half_extents: expected 3 positive numbers \[m\], got \[0\.2, 0\.0, 0\.1\]"),
    ("half_extents = [0.2, 0.2, 0.1]", "radius = -0.1",
     r"s\.toml:{line}: obstacle\[0\]\.radius: expected a positive number \[m\], got -0\.1"),
    ('type = "box"', 'type = "cone"', r"s\.toml:{line}: obstacle\[0\]\.type: expected one of \['plane', 'sphere', "
                                      r"'capsule', 'box'\], got 'cone'"),
    ('type = "box"', 'type = "sphere"', r"s\.toml:\d+: obstacle\[0\].half_extents: expected no half_extents: a "
                                        r"sphere takes \['radius'\]"),
    ("friction = 0.3", "friction = -0.2", r"s\.toml:{line}: contact\[0\]\.friction: expected a number >= 0, got -0\.2"),
    ("stiffness = 1e4", "stiffness = 0", r"s\.toml:{line}: contact\[0\]\.stiffness: expected a positive number "
                                         r"\[N/m or N/m\^2\], got 0"),
    ("radius = 0.05", "radius = -0.05",
     r"s\.toml:{line}: contact\[0\]\.radius: expected a number >= 0 \[m\], got -0\.05"),
    ("radius = 0.05", "", r"s\.toml:\d+: contact\[0\]: missing required key 'radius' for a body or node"),
    ('obstacle = "rock"', 'obstacle = "rok"', r"contact\[1\]\.obstacle: expected the name of an \[\[obstacle\]\] or "
                                              r"\[ground\]; known: ground, rock \(did you mean 'rock'\?\), got 'rok'"),
    ("samples = 3", "samples = 0", r"contact\[1\]\.samples: expected an integer in 1\.\.16, got 0"),
    ("samples = 3", "offset = [0, 0, 1]", r"contact\[1\]\.offset: expected no offset on a beam"),
    ('type = "box"', 'type = "box"\nshape = 3', r"obstacle\[0\]\.shape: unknown key 'shape'"),
])
def test_bad_contact_input_names_file_field_and_value(tmp_path, old, new, expect):
    assert old in SCENE
    p = tmp_path / "s.toml"
    text = SCENE.replace(old, new, 1)
    p.write_text(text)
    line = text[: text.index(new.split("\n")[-1])].count("\n") + 1 if new else r"\d+"
    with pytest.raises(InputError, match=expect.replace("{line}", str(line))) as e:
        load_scene(p)
    assert "\n" not in str(e.value)


FREE_BEAM = """
[[beam]]
name = "rod"
start = [0.0, 0.0, 0.0101]
end = [0.5, 0.0, 0.0101]
elements = 5
section = { type = "circle", d = 0.02 }
material = { E = 1e7, nu = 0.4, rho = 1100 }
free = true

[ground]

[[contact]]
at = "rod"
obstacle = "ground"
stiffness = 1e5
damping = 1.0
"""


def test_free_beam_held_only_by_contact_settles_carrying_its_weight(device):
    """[[beam]] free = true: a beam no joint ties to ground loads from a scene file (refused without it) and, dropped
    on the ground, ends carrying its weight rho A L g through the contact (statics of the free body)."""
    from flexwarp.contact import contact_forces
    from flexwarp.solver import GeneralizedAlpha, SolverOptions

    with pytest.raises(InputError, match="reaches ground"):
        load_scene(FREE_BEAM.replace("free = true\n", ""))
    builder, _, _ = load_scene(FREE_BEAM)
    model, state = builder.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=2e-3, rho_inf=0.5))
    sim.initialize(state)
    for _ in range(1000):
        sim.step(state)
    assert int(state.status.numpy()[0]) == 0
    weight = 1100 * np.pi * 0.01 ** 2 * 0.5 * 9.81
    total = contact_forces(model, state)["total"][0]
    np.testing.assert_allclose(total, [0.0, 0.0, weight], atol=1e-3 * weight)
