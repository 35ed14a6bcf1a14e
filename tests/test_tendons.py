"""Tendons (issue 13, formulation Sec. 11.1, 11.2): the load's tangent against central finite differences, a
straight tendon's exact circular arc, a helical route against an independent Cosserat-rod tendon model (Rucker and
Webster 2011) solved as a BVP with scipy, a dynamic smoke run, and the one-line errors of bad input."""
import numpy as np
import pytest
from harness import Evaluator, config_jacobian_fd
from test_tangents import jittered_state

from flexwarp import se3np
from flexwarp.actuation import helical_offsets, set_tendon_tension
from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static
from flexwarp.verify.tendon_rod import HelicalRoute, solve_tendon_rod

SILICONE = Material(E=1.0e6, nu=0.45, rho=1100.0)
ROD = Section.circle(0.02)


def tendon_scene(n_elem=2, offsets=None, end=None, second=True):
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    beam = b.add_beam((0, 0, 0), (0.4, 0.05, -0.02), n_elem, ROD, SILICONE, name="arm")
    b.add_joint("rigid", None, beam.first)
    offs = offsets if offsets is not None else [(0.006 * np.cos(k), 0.006 * np.sin(k)) for k in
                                               range(len(beam.nodes))]
    b.add_tendon(beam, offsets=offs, tension=3.0, name="helix")
    if second:
        b.add_tendon(beam, offset=(0.0, -0.008), end=beam.nodes[1] if end is None else end, tension=2.0)
    return b, beam


@pytest.mark.parametrize("n_elem", [1, 3])
def test_tendon_tangent_matches_finite_differences(n_elem, rng, device):
    """The assembled configuration tangent (beam + tendons, two tendons sharing an element, one ending mid-beam)
    equals the central differences of the assembled residual at random configurations."""
    b, _ = tendon_scene(n_elem)
    model, state = b.finalize(device=device)
    assert model.n_tendon == 2 and model.n_tendon_elem == n_elem
    ev = Evaluator(model, state)
    pose, q = jittered_state(b, model, rng, pose_scale=0.02, rot_scale=0.2)
    zero_v, lam = np.zeros(model.nq), np.zeros(model.nc)
    _, mat = ev.eval(pose, q, zero_v, zero_v, lam, (1.0, 1.0, 0.0, 0.0))
    fd = config_jacobian_fd(ev, pose, q, zero_v, zero_v, lam)
    np.testing.assert_allclose(mat[:, : model.nq], fd, atol=2e-7 * np.abs(fd).max())
    # the tendon part alone (the same scene without tension) is not negligible
    set_tendon_tension(model, state, 0.0)
    _, mat0 = ev.eval(pose, q, zero_v, zero_v, lam, (1.0, 1.0, 0.0, 0.0))
    assert np.abs(mat - mat0).max() > 1e-3 * np.abs(mat).max()


def test_tendon_load_is_self_equilibrated_and_scaled(rng, device):
    """Without a joint, the tendon loads balance (zero resultant wrench about the origin), and res_scale/k_scale
    scale the rows as the kernels' coefficient convention says."""
    b, beam = tendon_scene(3)
    b.joints.clear()
    model, state = b.finalize(device=device)
    ev = Evaluator(model, state)
    pose, _ = jittered_state(b, model, rng, pose_scale=0.02, rot_scale=0.2)
    z = np.zeros(model.nq)
    r1, m1 = ev.eval(pose, np.zeros(1), z, z, np.zeros(1), (1.0, 1.0, 0.0, 0.0))
    set_tendon_tension(model, state, 0.0)
    r0, m0 = ev.eval(pose, np.zeros(1), z, z, np.zeros(1), (1.0, 1.0, 0.0, 0.0))
    total = np.zeros(6)
    for i in range(model.n_node):  # body wrench [n; m] at node i -> world [R n; R m + p x R n]
        rot, p, w = pose[i, :3, :3], pose[i, :3, 3], (r1 - r0)[6 * i : 6 * i + 6]
        total += np.concatenate([rot @ w[:3], rot @ w[3:] + np.cross(p, rot @ w[:3])])
    assert np.abs(r1 - r0).max() > 1e-2
    np.testing.assert_allclose(total, 0.0, atol=1e-12)
    set_tendon_tension(model, state, [3.0, 2.0])
    r2, m2 = ev.eval(pose, np.zeros(1), z, z, np.zeros(1), (0.5, 0.25, 0.0, 0.0))
    np.testing.assert_allclose(r2, 0.5 * r1, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(m2, 0.25 * m1, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("n_elem,turn", [(1, 0.9), (2, 1.0), (8, 1.0), (8, 1.6)])
def test_straight_tendon_bends_a_clamped_beam_into_the_exact_arc(n_elem, turn, device):
    """A straight tendon at offset r in a weightless clamped beam: every element has the strain
    (-T/EA, 0, 0, 0, 0, T r/EI) (constant moment T r, axial force -T), so the nodes lie on the helicoid of that
    strain at any element count; T is chosen for `turn` half turns (one element: below pi, the log branch)."""
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    length, r = 0.5, 0.008
    beam = b.add_beam((0, 0, 0), (length, 0, 0), n_elem, ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    k = ROD.stiffness(SILICONE)
    tension = turn * np.pi / length * k[5, 5] / r
    b.add_tendon(beam, offset=(r, 0.0), tension=tension)
    model, state = b.finalize(device=device)
    solve_static(model, state, load_steps=16, max_iter=100)
    eps = np.array([-tension / k[0, 0], 0, 0, 0, 0, tension * r / k[5, 5]])
    for i in range(n_elem + 1):
        h = se3np.exp(eps * length * i / n_elem + np.array([length * i / n_elem, 0, 0, 0, 0, 0]))
        np.testing.assert_allclose(state.pose.numpy()[0, i], h, atol=1e-10)
    rot = state.rotations[0, -1]
    assert abs(np.arctan2(rot[1, 0], rot[0, 0]) % (2 * np.pi) - turn * np.pi) < 1e-9  # toward the tendon's side


def test_reference_rod_model_gives_the_exact_arc_of_a_straight_tendon():
    """The Rucker-Webster BVP (flexwarp/verify/tendon_rod.py) itself, on the closed form: a straight tendon gives
    the arc of curvature T r / EI and axial strain -T / EA."""
    k = ROD.stiffness(SILICONE)
    length, r, tension = 0.3, 0.008, 2.0
    s, p, rot = solve_tendon_rod(length, k, [(tension, HelicalRoute(r, 0.0, 0.0, length))])
    kap, eps = tension * r / k[5, 5], -tension / k[0, 0]
    arc = (1 + eps) / kap * np.column_stack([np.sin(kap * s), 1 - np.cos(kap * s), 0 * s])
    np.testing.assert_allclose(p, arc, atol=1e-9)


def test_helical_tendons_converge_to_the_cosserat_rod_model_at_order_two(device):
    """A helical tendon (half a turn around the rod, 3 N) with a straight one (1 N) on a weightless clamped
    silicone rod, against the independent Rucker-Webster (2011) Cosserat-rod tendon model solved with solve_bvp:
    the tip converges at order 2 as the elements double (linear offset interpolation between eyelets)."""
    k = ROD.stiffness(SILICONE)
    length, rho = 0.3, 0.008
    routes = [(3.0, HelicalRoute(rho, 0.5, 0.0, length)), (1.0, HelicalRoute(0.006, 0.0, -0.5 * np.pi, length))]
    _, p_ref, rot_ref = solve_tendon_rod(length, k, routes)
    errors = []
    for n_elem in (4, 8, 16, 32):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        beam = b.add_beam((0, 0, 0), (length, 0, 0), n_elem, ROD, SILICONE)
        b.add_joint("rigid", None, beam.first)
        b.add_tendon(beam, offsets=helical_offsets(b, beam, rho, 0.5), tension=3.0)
        b.add_tendon(beam, offset=(0.0, -0.006), tension=1.0)
        model, state = b.finalize(device=device)
        solve_static(model, state, load_steps=2)
        errors.append(np.linalg.norm(state.positions[0, -1] - p_ref[-1]))
    assert np.linalg.norm(p_ref[-1] - [length, 0, 0]) > 0.05  # a large 3D deflection
    assert abs(p_ref[-1, 2]) > 0.02 and abs(p_ref[-1, 1]) > 0.02
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((rates > 1.8) & (rates < 2.2)), (errors, rates)
    assert errors[-1] < 2e-4


def test_dynamic_tendon_driven_beam_converges_with_generalized_alpha(device):
    """A heavy silicone cantilever, two instances: no tension, and a tension ramping to 12 N. Stepped at h = 1e-2,
    every step converges in a few iterations, and the tendon lifts the second tip above the first."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    beam = b.add_beam((0, 0, 0), (0.3, 0, 0), 6, ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    b.add_tendon(beam, offset=(0.0, 0.008), tension=0.0)
    model, state = b.finalize(batch=2, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2))
    sim.initialize(state)
    for n in range(40):
        set_tendon_tension(model, state, [[0.0], [min(n, 20) * 0.6]])
        sim.step(state)
        assert (state.status.numpy() == 0).all() and state.newton_iters.numpy().max() <= 8
    z = state.positions[:, -1, 2]
    assert z[1] > z[0] + 0.05


# ---- bad input ----
def test_bad_tendons_are_refused_with_one_line(device):
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    beam = b.add_beam((0, 0, 0), (0.4, 0, 0), 4, ROD, SILICONE, name="arm")
    other = b.add_beam((0, 0, 0.1), (0.4, 0, 0.1), 2, ROD, SILICONE, name="other")
    cases = [
        (dict(offset=(0.02, 0.0)), "outside the section"),
        (dict(offset=(0.001, 0.0), tension=-1.0), "cannot push"),
        (dict(offset=(0.001, 0.0), end=beam.first), "ends where it starts"),
        (dict(offset=(0.001, 0.0), end=other.last), "must be a node of beam 'arm'"),
        (dict(offsets=[(0.0, 0.0)] * 3), r"5 \(y, z\) pairs"),
        (dict(), "exactly one of"),
    ]
    for kw, text in cases:
        with pytest.raises(InputError, match=text) as e:
            b.add_tendon(beam, **kw)
        assert "\n" not in str(e.value)
    t = b.add_tendon(beam, offset=(0.005, 0.0), end=beam.nodes[2])
    assert (t.index, t.n_eyelets) == (0, 3)
    model, state = b.finalize(device=device)
    with pytest.raises(InputError, match=r"tendon_tension\[0, 0\] \('tendon0'\) must be >= 0"):
        set_tendon_tension(model, state, -2.0)


def test_helical_offsets_follow_the_helix():
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    beam = b.add_beam((0, 0, 0), (0.4, 0, 0), 4, ROD, SILICONE)
    offs = helical_offsets(b, beam, 0.005, 0.5, phase=0.25)
    phi = 0.25 + np.pi * np.arange(5) / 4
    np.testing.assert_allclose(offs, 0.005 * np.column_stack([np.cos(phi), np.sin(phi)]), atol=1e-15)


# ---- scene files ----
SCENE = """
[scene]
gravity = [0.0, 0.0, 0.0]

[[beam]]
name = "arm"
start = [0.0, 0.0, 0.0]
end = [0.4, 0.0, 0.0]
elements = 4
section = { type = "circle", d = 0.02 }
material = { E = 1.0e6, nu = 0.45, rho = 1100.0 }

[[joint]]
type = "rigid"
parent = "ground"
child = "arm.start"

[[tendon]]
name = "straight"
beam = "arm"
offset = [0.0, 0.008]
tension = 1.5

[[tendon]]
beam = "arm"
helix = { radius = 0.006, turns = 0.5, phase = 0.3 }
end = "arm.node2"
tension = 0.5
"""


def test_scene_file_tendons_reach_builder_and_state(device):
    from flexwarp.io.scene_loader import load_scene

    b, _, _ = load_scene(SCENE)
    ref = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    beam = ref.add_beam((0, 0, 0), (0.4, 0, 0), 4, ROD, SILICONE, name="arm")
    ref.add_tendon(beam, offset=(0.0, 0.008), tension=1.5, name="straight")
    ref.add_tendon(beam, offsets=helical_offsets(ref, beam, 0.006, 0.5, 0.3, end=beam.nodes[2]), end=beam.nodes[2],
                   tension=0.5)
    for mine, theirs in zip(b.tendons, ref.tendons):
        assert (mine.name, mine.nodes, mine.elements, mine.tension) == (theirs.name, theirs.nodes, theirs.elements,
                                                                        theirs.tension)
        np.testing.assert_allclose(mine.offsets, theirs.offsets, atol=1e-15)
    model, state = b.finalize(batch=2, device=device)
    np.testing.assert_array_equal(state.tendon_tension.numpy(), [[1.5, 0.5], [1.5, 0.5]])
    assert model.names["tendons"] == ["straight", "tendon1"]


@pytest.mark.parametrize("old,new,field,text", [
    ("tension = 1.5", "tension = -1.5", "tendon[0].tension", "expected a number >= 0 [N], got -1.5"),
    ("offset = [0.0, 0.008]", "offset = [0.0, 0.012]", "tendon[0].offset", "inside the section"),
    ('end = "arm.node2"', 'end = "arm.start"', "tendon[1].end", "cannot end where it starts"),
    ('name = "straight"\nbeam = "arm"', 'name = "straight"\nbeam = "amr"', "tendon[0].beam", "did you mean 'arm'"),
    ("offset = [0.0, 0.008]", "offsets = [[0.0, 0.0], [0.0, 0.03], [0, 0], [0, 0], [0, 0]]", "tendon[0].offsets[1]",
     "inside the section"),
    ("offset = [0.0, 0.008]", "offset = [0.0, 0.008]\nhelix = { radius = 0.001, turns = 1.0 }", "tendon[0]",
     "exactly one of"),
    ("turns = 0.5", "turns = 0.5, radius2 = 1", "tendon[1].helix.radius2", "did you mean 'radius'"),
])
def test_bad_scene_tendons_give_one_located_line(old, new, field, text):
    from flexwarp.io.scene_loader import load_scene

    assert old in SCENE
    with pytest.raises(InputError) as e:
        load_scene(SCENE.replace(old, new, 1))
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("<scene>:") and f" {field}: " in msg and text in msg, msg
