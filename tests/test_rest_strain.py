"""Rest-strain (curvature) actuation (issue 13, formulation Sec. 11.3): an input strain u added to the reference
strain of chosen elements. A weightless clamped beam takes the exact helicoid of eps0 + u (any components, per
element or shared, per instance), and the assembled tangent with inputs set equals central finite differences."""
import numpy as np
import pytest
from harness import Evaluator, config_jacobian_fd
from test_tangents import jittered_state

from flexwarp import se3np
from flexwarp.actuation import set_strain_input
from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.sections import Material, Section
from flexwarp.solver import solve_static

SILICONE = Material(E=1.0e6, nu=0.45, rho=1100.0)
ROD = Section.circle(0.02)
E1 = np.array([1.0, 0, 0, 0, 0, 0])


def clamped(n_elem, length=0.5):
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    beam = b.add_beam((0, 0, 0), (length, 0, 0), n_elem, ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    return b, beam


def chain(strains, le):
    """Node frames of a clamped chain whose element k has the strain e1 + strains[k] (helicoids, Sec. 2.1)."""
    h = [np.eye(4)]
    for eps in strains:
        h.append(h[-1] @ se3np.exp(le * (E1 + eps)))
    return np.array(h)


@pytest.mark.parametrize("n_elem", [1, 4])
def test_rest_curvature_gives_the_exact_arc(n_elem, device):
    """Rest curvature k0 (3/4 of a turn about local z at 4 elements) on a weightless clamped beam: an arc of
    curvature k0 exactly, with no strain energy left."""
    b, beam = clamped(n_elem)
    k0 = (0.9 if n_elem == 1 else 1.5) * np.pi / 0.5
    h = b.add_rest_strain(beam, components=("kappa_z",), initial=k0)
    assert h.columns == (0,) and h.components == ("kappa_z",)
    model, state = b.finalize(device=device)
    solve_static(model, state, load_steps=16, max_iter=100)
    eps = np.zeros((n_elem, 6))
    eps[:, 5] = k0
    np.testing.assert_allclose(state.pose.numpy()[0], chain(eps, 0.5 / n_elem), atol=1e-10)


def test_all_six_components_per_element_and_per_instance(device):
    """Every component, one input per element and component, different in each of two instances: each element
    takes the helicoid of its own eps0 + u."""
    b, beam = clamped(3)
    h = b.add_rest_strain(beam, components="all", per_element=True)
    assert len(h.columns) == 18
    model, state = b.finalize(batch=2, device=device)
    rng = np.random.default_rng(7)
    u = rng.normal(size=(2, 3, 6)) * np.array([0.02, 0.01, 0.01, 1.0, 1.5, 1.5])
    set_strain_input(model, state, u.reshape(2, 18))
    solve_static(model, state, load_steps=16, max_iter=100)
    for i in range(2):
        np.testing.assert_allclose(state.pose.numpy()[i], chain(u[i], 0.5 / 3), atol=1e-10)


def test_shared_input_on_some_elements_and_load_stepping(device):
    """A curvature input shared by elements 1 and 2 only (element 0 stays straight); solve_static's load stepping
    ramps it with State.load_factor and ends on the same arc."""
    b, beam = clamped(3)
    b.add_rest_strain(beam, components=("kappa_y", "kappa_z"), elements=[1, 2])
    model, state = b.finalize(device=device)
    set_strain_input(model, state, [2.0, 4.0])
    solve_static(model, state, load_steps=16, max_iter=100)
    eps = np.zeros((3, 6))
    eps[1:, 4:] = [2.0, 4.0]
    np.testing.assert_allclose(state.pose.numpy()[0], chain(eps, 0.5 / 3), atol=1e-10)


def test_rest_strain_tangent_matches_finite_differences(rng, device):
    b, beam = clamped(3)
    b.add_rest_strain(beam, components="all", initial=[0.01, -0.02, 0.03, 1.0, -2.0, 3.0])
    model, state = b.finalize(device=device)
    ev = Evaluator(model, state)
    pose, q = jittered_state(b, model, rng, pose_scale=0.02, rot_scale=0.2)
    z, lam = np.zeros(model.nq), np.zeros(model.nc)
    r1, mat = ev.eval(pose, q, z, z, lam, (1.0, 1.0, 0.0, 0.0))
    fd = config_jacobian_fd(ev, pose, q, z, z, lam)
    np.testing.assert_allclose(mat[:, : model.nq], fd, atol=2e-7 * np.abs(fd).max())
    set_strain_input(model, state, 0.0)
    r0, _ = ev.eval(pose, q, z, z, lam, (1.0, 1.0, 0.0, 0.0))
    assert np.abs(r1 - r0).max() > 1e-3  # the inputs do act


def test_bad_rest_strain_input_is_refused():
    b, beam = clamped(2)
    for kw, text in [(dict(components=("kappa_w",)), "kappa_w"), (dict(elements=[2]), "0..1"),
                     (dict(components=("kappa_y", "kappa_y")), "twice"), (dict(initial=[1.0, 2.0, 3.0]), "2 finite")]:
        with pytest.raises(InputError, match=text) as e:
            b.add_rest_strain(beam, **kw)
        assert "\n" not in str(e.value)


SCENE = """
[[body]]
name = "hub"
mass = 1.0
inertia = [0.01, 0.01, 0.01]

[[beam]]
name = "arm"
start = [0.0, 0.0, 0.0]
end = [0.5, 0.0, 0.0]
elements = 3
section = { type = "circle", d = 0.02 }
material = { E = 1.0e6, nu = 0.45, rho = 1100.0 }

[[joint]]
type = "rigid"
parent = "ground"
child = "arm.start"

[[joint]]
type = "rigid"
parent = "ground"
child = "hub"

[[rest_strain]]
beam = "arm"
components = ["kappa_y", "kappa_z"]
elements = [1, 2]
per_element = true
initial = [0.5, 1.0, 1.5, 2.0]
"""


def test_scene_file_rest_strain_reaches_builder_and_state(device):
    from flexwarp.io.scene_loader import load_scene

    b, _, _ = load_scene(SCENE)
    (rec,) = b.rest_strains
    assert rec.components == (4, 5) and rec.per_element and rec.elements == [1, 2]
    model, state = b.finalize(device=device)
    np.testing.assert_array_equal(state.strain_input.numpy(), [[0.5, 1.0, 1.5, 2.0]])
    assert model.names["strain_inputs"] == ["rest_strain0.kappa_y[1]", "rest_strain0.kappa_z[1]",
                                            "rest_strain0.kappa_y[2]", "rest_strain0.kappa_z[2]"]


@pytest.mark.parametrize("old,new,field,text", [
    ('"kappa_y", "kappa_z"]', '"kappa_q"]', "rest_strain[0].components", "distinct names"),
    ("elements = [1, 2]", "elements = [1, 3]", "rest_strain[0].elements", "0..2"),
    ("initial = [0.5, 1.0, 1.5, 2.0]", "initial = [0.5, 1.0]", "rest_strain[0].initial", "a list of 4 numbers"),
    ('beam = "arm"\ncomponents', 'beam = "hub"\ncomponents', "rest_strain[0].beam", "the name of a [[beam]]"),
])
def test_bad_scene_rest_strain_gives_one_located_line(old, new, field, text):
    from flexwarp.io.scene_loader import load_scene

    assert old in SCENE
    with pytest.raises(InputError) as e:
        load_scene(SCENE.replace(old, new, 1))
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("<scene>:") and f" {field}: " in msg and text in msg, msg
