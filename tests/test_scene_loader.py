"""Scene files (issue 8): examples load and run and build the same instances as the Python builders, bad input
gives one precise located InputError, random mutations never raise anything else, attachments, payloads, loads
and initial velocities reach the builder, and over-constrained or floating mechanisms are refused."""
import copy
import re
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scene_cases import EXAMPLES, SCENES, TWO_LINK, URDF, line_of, run_builder

from flexwarp.errors import InputError
from flexwarp.io.mechanism_checks import constraint_jacobian
from flexwarp.io.scene_loader import load_scene
from flexwarp.scenes import two_link
from flexwarp.solver import Workspace, assemble, dense_matrix
from flexwarp.studies.scene_run import run_scene


# ---------------------------------------------------------------------------------------------------------------
# examples
# ---------------------------------------------------------------------------------------------------------------
def test_examples_exist():
    names = {p.stem for p in EXAMPLES}
    assert {"two_link", "spatial_arm", "four_bar", "urdf_two_link"} <= names


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_loads_and_runs(path, device):
    scene = load_scene(path)
    b, rec, sol = scene
    res = run_scene(scene, batch=2, t_end=5 * sol.dt, device=device)
    nt, nf = 6, len(rec.frames)
    assert res.positions.shape == (2, nt, nf, 3) and res.rotations.shape == (2, nt, nf, 3, 3)
    assert res.t.shape == (nt,) and np.allclose(res.t, np.arange(nt) * sol.dt)
    assert np.all(res.status == 0) and np.all(np.isfinite(res.positions))
    r = res.rotations[0, -1]
    assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(3), atol=1e-12)


@pytest.mark.parametrize("inertia", ["lumped", "consistent"])
def test_two_link_scene_is_the_seed_arm(inertia, device):
    b, rec, sol = load_scene(TWO_LINK.replace('inertia = "lumped"', f'inertia = "{inertia}"'))
    ref, _ = two_link(model="FF", elements=2, inertia=inertia)
    np.testing.assert_array_equal(np.array(b.node_pose), np.array(ref.node_pose))
    np.testing.assert_array_equal(run_builder(b, sol.dt, 30, device), run_builder(ref, sol.dt, 30, device))


def test_four_bar_scene_matches_four_bar_builder(device):
    from test_dynamics import four_bar_builder

    b, _, sol = load_scene(SCENES / "four_bar.toml")
    ref = four_bar_builder()
    mine, theirs = np.array(b.node_pose), np.array(ref.node_pose)
    perm = [int(np.argmin(np.abs(theirs - h).reshape(len(theirs), -1).max(1))) for h in mine]  # bodies come first
    assert sorted(perm) == list(range(len(theirs)))
    np.testing.assert_allclose(mine, theirs[perm], atol=1e-15)
    np.testing.assert_allclose(run_builder(b, sol.dt, 60, device), run_builder(ref, sol.dt, 60, device)[perm],
                               atol=1e-12)


def test_constraint_jacobian_equals_dense_matrix_rows():
    """constraint_jacobian reads the CPU assembly by design (a host-side check before any run)."""
    b, _, _ = load_scene(SCENES / "four_bar.toml")
    jac = constraint_jacobian(b)
    model, state = b.finalize(device="cpu")
    ws = Workspace(model)
    ws.active.fill_(1)
    assemble(model, ws, state, state.pose, ws.identity_tan, state.q, state.v, state.vdot, state.lam, 1.0, 1.0, 0.0, 0.0)
    dense = dense_matrix(model, ws).numpy()[0]
    np.testing.assert_array_equal(jac, dense[model.nq :, : model.nq])
    assert np.linalg.matrix_rank(jac) == jac.shape[0]  # flexible coupler: independent constraints


# ---------------------------------------------------------------------------------------------------------------
# URDF
# ---------------------------------------------------------------------------------------------------------------
def test_urdf_link_made_flexible_matches_rf_arm(device):
    b, rec, sol = load_scene(SCENES / "urdf_two_link.toml")
    info = b.scene_info.refs
    assert info["link1"][0] == "body" and info["link2"][0] == "beam" and len(info["link2"][1].elements) == 2
    assert info["tool"] == ("node", info["link2"][1].last)  # the fixed tool is a payload on the tip node
    ref, _ = two_link(model="RF", elements=2, payload=0.1)
    np.testing.assert_allclose(np.array(b.node_mass), np.array(ref.node_mass), rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(run_builder(b, sol.dt, 30, device), run_builder(ref, sol.dt, 30, device), atol=1e-13)



def test_urdf_scene_errors(tmp_path):
    (tmp_path / "arm.urdf").write_text(URDF.read_text())
    base = '[scene]\nurdf = "arm.urdf"\n'
    p = tmp_path / "s.toml"
    p.write_text(base + '[flexible.link7]\nsection = {type="circle", d=0.02}\nmaterial="steel"\nelements=2\n')
    with pytest.raises(InputError, match=r"flexible\.link7.*'link7'"):
        load_scene(p)
    p.write_text(base + '[urdf_joints.joint2]\ndrive = {type = "sine", amplitude = 1.0, rate = nan}\n')
    with pytest.raises(InputError, match=r"s\.toml:4: urdf_joints\.joint2\.drive\.rate: expected a finite number"):
        load_scene(p)
    p.write_text('[scene]\nurdf = "missing.urdf"\n')
    with pytest.raises(InputError, match="missing.urdf.*does not exist"):
        load_scene(p)


# ---------------------------------------------------------------------------------------------------------------
# bad input: one InputError naming file:line, field, value and what was expected
# ---------------------------------------------------------------------------------------------------------------
BAD = [
    # (old, new, substrings of the message, line marker (text on the reported line) or None)
    ('name = "link1"\nstart', 'name = "link1"\nlenght = 2.0\nstart',
     ["beam[0].lenght", "unknown key 'lenght'", "expected one of"], "lenght = 2.0"),
    ('elements = 2\nsection = "tube30"\nmaterial = "aluminium_6061"\n\n[[beam]]\nname = "link2"',
     'elements = 0\nsection = "tube30"\nmaterial = "aluminium_6061"\n\n[[beam]]\nname = "link2"',
     ["beam[0].elements", "got 0", "integer in 1..10000"], "elements = 0"),
    ("elements = 2\nsection = \"tube30\"\nmaterial = \"aluminium_6061\"\n\n[[joint]]",
     "elements = \"two\"\nsection = \"tube30\"\nmaterial = \"aluminium_6061\"\n\n[[joint]]",
     ["beam[1].elements", "'two'", "an integer"], 'elements = "two"'),
    ("d_inner = 0.027", "d_inner = 0.030", ["sections.tube30.d_inner", "0.03", "d_inner < d_outer"], "d_inner = 0.030"),
    ("d_outer = 0.030", "d_outer = -0.030", ["sections.tube30.d_outer", "-0.03", "positive number [m]"],
     "d_outer = -0.030"),
    ('end = [1.5, 0.0, 0.0]                # m', 'end = [0.0, 0.0, 0.0]',
     ["beam[0].end", "[0.0, 0.0, 0.0]", "length must be > 0"], "end = [0.0, 0.0, 0.0]"),
    ('material = "aluminium_6061"\n\n[[beam]]', 'material = "unobtainium"\n\n[[beam]]',
     ["beam[0].material", "'unobtainium'", "a material name from"], 'material = "unobtainium"'),
    ('position = [1.5, 0.0, 0.0]\naxis = [0.0, 0.0, 1.0]', 'position = [1.5, 0.0, 0.0]\naxis = [0.0, 0.0, 0.0]',
     ["joint[1].axis", "[0.0, 0.0, 0.0]", "non-zero 3-vector"], "axis = [0.0, 0.0, 0.0]"),
    ('parent = "link1.end"', 'parent = "link3.end"', ["joint[1].parent", "'link3.end'", "did you mean 'link2'"],
     'parent = "link3.end"'),
    ('child = "link2.start"', 'child = "link2"', ["joint[1].child", "'link2'", "'link2.start'"], 'child = "link2"'),
    ('child = "link2.start"', 'child = "link2.node7"', ["joint[1].child", "'link2.node7'", "k = 0..2"], None),
    ('type = "revolute"\nparent = "ground"', 'type = "hinge"\nparent = "ground"',
     ["joint[0].type", "'hinge'", "one of ['rigid', 'revolute'"], 'type = "hinge"'),
    ('amplitude = 6.283185307179586, duration', 'amplitude = inf, duration',
     ["joint[0].drive.amplitude", "inf", "finite number"], "amplitude = inf"),
    ('drive = { type = "rest_to_rest"', 'drive = { type = "ramp"', ["joint[0].drive.type", "'ramp'", "rest_to_rest"],
     'type = "ramp"'),
    ('duration = 6.283185307179586 }', 'duration = 0.0 }', ["joint[0].drive.duration", "0.0", "positive"], None),
    ('duration = 6.283185307179586 }', 'duraton = 6.283185307179586 }',
     ["joint[0].drive", "unknown key 'duraton'", "did you mean 'duration'"], "duraton"),
    ('dt = 0.01 ', 'dt = -0.01 ', ["solver.dt", "-0.01", "positive number [s]"], "dt = -0.01"),
    ('rho_inf = 0.5', 'rho_inf = 2.0', ["solver.rho_inf", "2.0", "[0, 1]"], "rho_inf = 2.0"),
    ('frames = ["link1.end", "link2.end"]', 'frames = ["link1.end", "tip"]', ["record.frames[1]", "'tip'"],
     "frames = "),
    ('gravity = [0.0, 0.0, -9.81]', 'gravity = [0.0, -9.81]', ["scene.gravity", "[0.0, -9.81]", "3 numbers"],
     "gravity = [0.0, -9.81]"),
    ('inertia = "lumped"', 'inertia = "exact"', ["scene.inertia", "'exact'", "lumped"], 'inertia = "exact"'),
    ('[record]', '[recording]', ["unknown key 'recording'", "did you mean 'record'"], None),
    ('name = "link2"', 'name = "link1"', ["beam[1].name", "duplicate name 'link1'"], None),
    ('[[joint]]\nname = "joint1"', '[[joint]]\nname = "joint1"\ndamping = -0.5',
     ["joint[0].damping", "-0.5", ">= 0"], "damping = -0.5"),
    ('position = [1.5, 0.0, 0.0]\naxis', 'position = [1.5, 0.0, "x"]\naxis',
     ["joint[1].position", "[1.5, 0.0, 'x']", "3 numbers"], 'position = [1.5, 0.0, "x"]'),
    ('[scene]\n', '[scene]\ncolour = "red"\n', ["scene.colour", "unknown key 'colour'"], 'colour = "red"'),
    ('[solver]\n', '[solver]\nmax_iter = 2.5\n', ["solver.max_iter", "2.5", "integer"], "max_iter = 2.5"),
    ('[[beam]]\nname = "link1"',
     '[[body]]\nname = "lonely"\nmass = 1.0\ninertia = [1, 1, 1]\n\n[[beam]]\nname = "link1"',
     ["body[0]", "'lonely'", "attached to nothing"], "[[body]]"),
    ('[[beam]]\nname = "link1"',
     '[[body]]\nname = "heavy"\nmass = 0.0\ninertia = [1, 1, 1]\n\n[[beam]]\nname = "link1"',
     ["body[0].mass", "0.0", "positive number [kg]"], "mass = 0.0"),
    ('[[beam]]\nname = "link1"', '[[body]]\nname = "b"\nmass = 1.0\ninertia = [1, -1, 1]\n\n[[beam]]\nname = "link1"',
     ["body[0].inertia", "[1, -1, 1]", "positive principal moments"], "inertia = [1, -1, 1]"),
    ('[[beam]]\nname = "link1"',
     '[[body]]\nname = "b"\nmass = 1.0\ninertia = [1, 1, 1]\nrotation = [[1, 0, 0], [0, 2, 0], [0, 0, 1]]\n\n'
     '[[beam]]\nname = "link1"', ["body[0].rotation", "[[1, 0, 0], [0, 2, 0], [0, 0, 1]]", "orthonormal"],
     "rotation ="),
    ('[[joint]]\nname = "joint1"\ntype = "revolute"', '[[joint]]\nname = "joint1"\ntype = "rigid"',
     ["joint[0].drive", "rigid joint has no coordinate"], None),
    ('dt = 0.01 ', 'dt = 0.01.0 ', ["invalid TOML"], "dt = 0.01.0"),
    ('[[joint]]\nname = "joint2"', '[[joint] # broken\nname = "joint2"', ["invalid TOML", "Expected ']]'"], "# broken"),
]


@pytest.mark.parametrize("old,new,expect,marker", BAD, ids=[b[2][0] for b in BAD])
def test_bad_scene_message(tmp_path, old, new, expect, marker):
    assert old in TWO_LINK, old
    text = TWO_LINK.replace(old, new, 1)
    p = tmp_path / "arm.toml"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        load_scene(p)
    msg = str(e.value)
    assert "\n" not in msg and "Traceback" not in msg
    for s in expect:
        assert s in msg, (s, msg)
    m = re.match(r"^(\S+):(\d+): ", msg)
    assert m and m.group(1) == str(p), msg
    if marker is not None:
        assert int(m.group(2)) == line_of(text, marker.split("\n")[0]), (msg, marker)


def test_over_constrained_rigid_four_bar_names_the_joints():
    text = (SCENES / "four_bar.toml").read_text()
    beam = text[text.index("[[beam]]"): text.index("[[joint]]")]
    rigid = ('[[body]]\nname = "coupler_body"\nmass = 0.6\ninertia = [1e-5, 4.5e-3, 4.5e-3]\n'
             'position = [0.130753113740991, 0.17350934122297297, 0.0]\nrotation = [0.0, 0.0, 0.5098]\n\n')
    text = text.replace('frames = ["crank", "coupler.node2", "coupler.end", "rocker"]', 'frames = ["crank", "rocker"]')
    text = text.replace(beam, rigid).replace('"coupler.start"', '"coupler_body"')
    text = text.replace('"coupler.end"', '"coupler_body"')
    with pytest.raises(InputError) as e:
        load_scene(text)
    msg = str(e.value)
    assert "over-constrained" in msg and "rank" in msg and "redundant" in msg
    for j in ("crank_pivot", "crank_pin", "rocker_pin", "rocker_pivot"):
        assert j in msg, msg


def test_duplicated_joint_is_over_constrained():
    text = TWO_LINK + ('\n[[joint]]\nname = "joint2b"\ntype = "revolute"\nparent = "link1.end"\nchild = "link2.start"\n'
                       'position = [1.5, 0.0, 0.0]\n')
    with pytest.raises(InputError) as e:
        load_scene(text)
    assert "over-constrained" in str(e.value) and "'joint2'" in str(e.value) and "'joint2b'" in str(e.value)
    assert "'joint1'" not in str(e.value)


def test_floating_group_and_free_body(device):
    text = TWO_LINK.replace('parent = "link1.end"\nchild = "link2.start"',
                            'parent = "link2.end"\nchild = "link2.start"')
    assert text != TWO_LINK
    with pytest.raises(InputError, match=r"beam\[1\].*'link2'.*reaches ground"):
        load_scene(text)
    free = TWO_LINK + ('\n[[body]]\nname = "ball"\nmass = 1.0\ninertia = [0.1, 0.1, 0.1]\nposition = [0, 0, 1]\n'
                       'free = true\n')
    b, rec, sol = load_scene(free)
    res = run_scene((b, rec, sol), t_end=0.05, device=device)
    assert res.status[0] == 0


def test_missing_file_and_wrong_top_level_types(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_scene(tmp_path / "nope.toml")
    with pytest.raises(InputError, match=r"^<scene>:1: body: expected an array of tables \[\[body\]\]"):
        load_scene("[body]\nname = 'x'\n")
    with pytest.raises(InputError, match="no bodies, beams or URDF links"):
        load_scene("[scene]\ngravity = [0, 0, 0]\n")
    with pytest.raises(InputError, match=r"body\[0\]: expected a table, got 3"):
        load_scene({"body": [3]})


# ---------------------------------------------------------------------------------------------------------------
# property: random mutations load or raise InputError, never anything else
# ---------------------------------------------------------------------------------------------------------------
DATA = {p.stem: tomllib.loads(p.read_text()) for p in EXAMPLES}
REPLACEMENTS = ["text", "", 0, 1, -1, 2.5, -0.3, 0.0, True, float("nan"), float("inf"), [], [0, 0, 0], [1, "a", 2],
                [[1, 0], [0, 1]], {}, {"type": "tube"}, {"x": 1}, "ground", "link1.end", "link2.node9", "crank"]


def _paths(node, prefix=()):
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for k, v in items:
        out.append(prefix + (k,))
        out.extend(_paths(v, prefix + (k,)))
    return out


def _names(d):
    names = ["ground", "nowhere", "x.end"]
    for key in ("body", "beam"):
        for it in d.get(key, []) if isinstance(d.get(key), list) else []:
            if isinstance(it, dict) and isinstance(it.get("name"), str):
                n = it["name"]
                names += [n] if key == "body" else [n, f"{n}.start", f"{n}.end", f"{n}.node1"]
    return names


def _negate(v):
    if isinstance(v, bool):
        return not v
    if isinstance(v, (int, float)):
        return -v
    if isinstance(v, list):
        return [_negate(x) for x in v]
    if isinstance(v, dict):
        return {k: _negate(x) for k, x in v.items()}
    return v


@settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_scenes_load_or_raise_input_error(data, device):
    name = data.draw(st.sampled_from(sorted(DATA)))
    d = copy.deepcopy(DATA[name])
    for _ in range(data.draw(st.integers(1, 3))):
        paths = _paths(d)
        if not paths:
            break
        path = data.draw(st.sampled_from(paths))
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        op = data.draw(st.sampled_from(["drop", "type", "negate", "rename", "duplicate"]))
        if op == "drop":
            del parent[key]
        elif op == "type":
            parent[key] = copy.deepcopy(data.draw(st.sampled_from(REPLACEMENTS)))
        elif op == "negate":
            parent[key] = _negate(parent[key])
        elif op == "rename":
            parent[key] = data.draw(st.sampled_from(_names(d)))
        elif isinstance(parent, list):
            parent.append(copy.deepcopy(parent[key]))
        elif isinstance(parent[key], list) and parent[key]:
            parent[key] = parent[key] + [copy.deepcopy(parent[key][0])]
    try:
        scene = load_scene(d, base_dir=SCENES)
    except InputError as e:
        assert str(e) and "\n" not in str(e)
        return
    res = run_scene(scene, t_end=2 * scene[2].dt, device=device)  # a scene that loads also builds and steps
    assert res.positions.shape[:2] == (1, len(res.t)) and res.step[-1] == 2


@settings(max_examples=40, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_text_loads_or_raises_input_error(data):
    text = data.draw(st.sampled_from([TWO_LINK, (SCENES / "spatial_arm.toml").read_text()]))
    lines = text.splitlines(keepends=True)
    op = data.draw(st.sampled_from(["drop_line", "cut", "swap"]))
    i = data.draw(st.integers(0, len(lines) - 1))
    if op == "drop_line":
        del lines[i]
    elif op == "cut":
        ln = lines[i]
        a = data.draw(st.integers(0, len(ln)))
        lines[i] = ln[:a] + ln[a + data.draw(st.integers(1, 4)):]
    else:
        j = data.draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
    try:
        load_scene("".join(lines) + "\n", base_dir=SCENES)
    except InputError as e:
        assert str(e).startswith("<scene>") and "\n" not in str(e)


# ---------------------------------------------------------------------------------------------------------------
# attachments, initial velocities, loads, limits
# ---------------------------------------------------------------------------------------------------------------
def test_constant_drive_with_consistent_initial_rotation_matches_builder(device):
    text = TWO_LINK.replace('drive = { type = "rest_to_rest", amplitude = 6.283185307179586, '
                            'duration = 6.283185307179586 }',
                            'drive = { type = "constant_velocity", rate = 1.0 }')
    text += "\n[initial]\nomega = [0.0, 0.0, 1.0]\npoint = [0.0, 0.0, 0.0]\n"
    b, _, sol = load_scene(text)
    ref, _ = two_link(model="FF", elements=2, drive="constant")
    np.testing.assert_array_equal(np.array(b.node_vel), np.array(ref.node_vel))
    np.testing.assert_array_equal(run_builder(b, sol.dt, 20, device), run_builder(ref, sol.dt, 20, device))


def test_start_at_shares_a_collinear_node_and_welds_otherwise(device):
    text = TWO_LINK.replace('start = [1.5, 0.0, 0.0]\nend = [3.0, 0.0, 0.0]',
                            'start_at = "link1.end"\nend = [3.0, 0.0, 0.0]')
    text = text[: text.index('[[joint]]\nname = "joint2"')] + text[text.index("[record]"):]
    b, _, _ = load_scene(text)
    beams = b.scene_info.refs
    assert beams["link2"][1].first == beams["link1"][1].last and len(b.joints) == 1  # one straight beam of 4 elements
    bent = text.replace('start_at = "link1.end"\nend = [3.0, 0.0, 0.0]',
                        'start_at = "link1.end"\nend = [1.5, 1.5, 0.0]')
    b2, rec, sol = load_scene(bent)
    assert sorted(j.kind for j in b2.joints) == ["revolute", "rigid"]  # an L-shaped arm: welded corner
    weld = next(i for i, j in enumerate(b2.joints) if j.kind == "rigid")
    assert b2.scene_info.joint_where[weld].startswith("beam[1].start_at")
    res = run_scene((b2, rec, sol), t_end=0.05, device=device)
    assert res.status[0] == 0


def test_masses_loads_and_initial_velocities_reach_the_builder():
    text = TWO_LINK + ('\n[[mass]]\nat = "link2.end"\nmass = 0.5\noffset = [0.1, 0.0, 0.0]\n'
                       '\n[[load]]\nat = "link2.node1"\nforce = [0.0, 0.0, -2.0]\nmoment = [0.0, 1.0, 0.0]\n'
                       '\n[[initial.velocity]]\nat = "link2"\nlinear = [0.0, 0.0, 0.5]\n')
    b, _, _ = load_scene(text)
    link2 = b.scene_info.refs["link2"][1]
    ref, _ = two_link(model="FF", elements=2)
    dm = np.array(b.node_mass[link2.last]) - np.array(ref.node_mass[link2.last])
    assert abs(dm[0, 0] - 0.5) < 1e-15 and abs(dm[4, 2] + 0.05) < 1e-15  # m and m skew(offset)
    np.testing.assert_array_equal(b.node_load[link2.nodes[1]], [0, 0, -2.0, 0, 1.0, 0])
    for n in link2.nodes:
        np.testing.assert_allclose(b.node_vel[n][:3], [0, 0, 0.5])


