"""Scene files (issue 8): examples load and run, bad input gives one precise InputError, random mutations never
raise anything else, checkpoints resume bit for bit, URDF import, and `flexwarp run` / `flexwarp plot`."""
import copy
import re
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexwarp import cli
from flexwarp.errors import InputError
from flexwarp.io.mechanism_checks import constraint_jacobian
from flexwarp.io.scene_loader import load_scene
from flexwarp.studies.scene_run import run_scene
from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions, Workspace, assemble, dense_matrix
from flexwarp.io.urdf import load_urdf
from flexwarp.sections import Section

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "examples" / "scenes"
EXAMPLES = sorted(SCENES.glob("*.toml"))
URDF = ROOT / "examples" / "urdf" / "two_link.urdf"
TWO_LINK = (SCENES / "two_link.toml").read_text()


def run_builder(b, dt, steps):
    model, state = b.finalize()
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.5))
    sim.initialize(state)
    for _ in range(steps):
        sim.step(state)
    return state.pose.numpy()[0]


# ---------------------------------------------------------------------------------------------------------------
# examples
# ---------------------------------------------------------------------------------------------------------------
def test_examples_exist():
    names = {p.stem for p in EXAMPLES}
    assert {"two_link", "spatial_arm", "four_bar", "urdf_two_link"} <= names


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_loads_and_runs(path):
    scene = load_scene(path)
    b, rec, sol = scene
    res = run_scene(scene, batch=2, t_end=5 * sol.dt)
    nt, nf = 6, len(rec.frames)
    assert res.positions.shape == (2, nt, nf, 3) and res.rotations.shape == (2, nt, nf, 3, 3)
    assert res.t.shape == (nt,) and np.allclose(res.t, np.arange(nt) * sol.dt)
    assert np.all(res.status == 0) and np.all(np.isfinite(res.positions))
    r = res.rotations[0, -1]
    assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(3), atol=1e-12)


@pytest.mark.parametrize("inertia", ["lumped", "consistent"])
def test_two_link_scene_is_the_seed_arm(inertia):
    b, rec, sol = load_scene(TWO_LINK.replace('inertia = "lumped"', f'inertia = "{inertia}"'))
    ref, _ = two_link(model="FF", elements=2, inertia=inertia)
    np.testing.assert_array_equal(np.array(b.node_pose), np.array(ref.node_pose))
    np.testing.assert_array_equal(run_builder(b, sol.dt, 30), run_builder(ref, sol.dt, 30))


def test_four_bar_scene_matches_four_bar_builder():
    sys.path.insert(0, str(Path(__file__).parent))
    from test_dynamics import four_bar_builder

    b, _, sol = load_scene(SCENES / "four_bar.toml")
    ref = four_bar_builder()
    mine, theirs = np.array(b.node_pose), np.array(ref.node_pose)
    perm = [int(np.argmin(np.abs(theirs - h).reshape(len(theirs), -1).max(1))) for h in mine]  # bodies come first
    assert sorted(perm) == list(range(len(theirs)))
    np.testing.assert_allclose(mine, theirs[perm], atol=1e-15)
    np.testing.assert_allclose(run_builder(b, sol.dt, 60), run_builder(ref, sol.dt, 60)[perm], atol=1e-12)


def test_constraint_jacobian_equals_dense_matrix_rows():
    b, _, _ = load_scene(SCENES / "four_bar.toml")
    jac = constraint_jacobian(b)
    model, state = b.finalize()
    ws = Workspace(model)
    ws.active.fill_(1)
    assemble(model, ws, state, state.pose, ws.identity_tan, state.q, state.v, state.vdot, state.lam, 1.0, 1.0, 0.0, 0.0)
    dense = dense_matrix(model, ws).numpy()[0]
    np.testing.assert_array_equal(jac, dense[model.nq :, : model.nq])
    assert np.linalg.matrix_rank(jac) == jac.shape[0]  # flexible coupler: independent constraints


# ---------------------------------------------------------------------------------------------------------------
# URDF
# ---------------------------------------------------------------------------------------------------------------
def test_urdf_link_made_flexible_matches_rf_arm():
    b, rec, sol = load_scene(SCENES / "urdf_two_link.toml")
    info = b.scene_info.refs
    assert info["link1"][0] == "body" and info["link2"][0] == "beam" and len(info["link2"][1].elements) == 2
    assert info["tool"] == ("node", info["link2"][1].last)  # the fixed tool is a payload on the tip node
    ref, _ = two_link(model="RF", elements=2, payload=0.1)
    np.testing.assert_allclose(np.array(b.node_mass), np.array(ref.node_mass), rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(run_builder(b, sol.dt, 30), run_builder(ref, sol.dt, 30), atol=1e-13)


def test_load_urdf_api_rigid_and_flexible():
    b, info = load_urdf(URDF)
    assert [info["refs"][k][0] for k in ("base_link", "link1", "link2")] == ["ground", "body", "body"]
    assert info["joint_names"] == ["joint1", "joint2"] and len(b.node_pose) == 2
    b2, info2 = load_urdf(URDF, flexible={"link1": {"section": Section.tube(0.03, 0.027), "material": "aluminium_6061",
                                                    "elements": 3}})
    beam = info2["refs"]["link1"][1]
    assert len(beam.elements) == 3
    np.testing.assert_allclose(b2.node_pose[beam.last][:3, 3], [1.5, 0, 0], atol=1e-15)  # joint1 -> joint2 segment
    model, state = b2.finalize(batch=2)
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
def line_of(text, needle):
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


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
    ("d_outer = 0.030", "d_outer = -0.030", ["sections.tube30.d_outer", "-0.03", "positive number [m]"], "d_outer = -0.030"),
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
    ('[[beam]]\nname = "link1"', '[[body]]\nname = "lonely"\nmass = 1.0\ninertia = [1, 1, 1]\n\n[[beam]]\nname = "link1"',
     ["body[0]", "'lonely'", "attached to nothing"], "[[body]]"),
    ('[[beam]]\nname = "link1"', '[[body]]\nname = "heavy"\nmass = 0.0\ninertia = [1, 1, 1]\n\n[[beam]]\nname = "link1"',
     ["body[0].mass", "0.0", "positive number [kg]"], "mass = 0.0"),
    ('[[beam]]\nname = "link1"', '[[body]]\nname = "b"\nmass = 1.0\ninertia = [1, -1, 1]\n\n[[beam]]\nname = "link1"',
     ["body[0].inertia", "[1, -1, 1]", "positive principal moments"], "inertia = [1, -1, 1]"),
    ('[[beam]]\nname = "link1"',
     '[[body]]\nname = "b"\nmass = 1.0\ninertia = [1, 1, 1]\nrotation = [[1, 0, 0], [0, 2, 0], [0, 0, 1]]\n\n'
     '[[beam]]\nname = "link1"', ["body[0].rotation", "[[1, 0, 0], [0, 2, 0], [0, 0, 1]]", "orthonormal"], "rotation ="),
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
    text = text.replace(beam, rigid).replace('"coupler.start"', '"coupler_body"').replace('"coupler.end"', '"coupler_body"')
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


def test_floating_group_and_free_body():
    text = TWO_LINK.replace('parent = "link1.end"\nchild = "link2.start"', 'parent = "link2.end"\nchild = "link2.start"')
    assert text != TWO_LINK
    with pytest.raises(InputError, match=r"beam\[1\].*'link2'.*reaches ground"):
        load_scene(text)
    free = TWO_LINK + '\n[[body]]\nname = "ball"\nmass = 1.0\ninertia = [0.1, 0.1, 0.1]\nposition = [0, 0, 1]\nfree = true\n'
    b, rec, sol = load_scene(free)
    res = run_scene((b, rec, sol), t_end=0.05)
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
@given(st.data())
def test_mutated_scenes_load_or_raise_input_error(data):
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
    res = run_scene(scene, t_end=2 * scene[2].dt)  # a scene that loads also builds and steps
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
# checkpoints
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["spatial_arm", "four_bar"])
def test_checkpoint_resume_is_bit_for_bit(tmp_path, name):
    path = SCENES / f"{name}.toml"
    scene = load_scene(path)
    dt = scene[2].dt
    n = 40
    full = run_scene(scene, batch=3, t_end=n * dt)
    ck = tmp_path / "ck.npz"
    part = run_scene(load_scene(path), batch=3, t_end=n * dt, checkpoint=ck, checkpoint_every=17)
    np.testing.assert_array_equal(part.positions, full.positions)
    # ck now holds the end state; an interrupted run: checkpoint at step 17, then resume in a fresh solver
    run_scene(load_scene(path), batch=3, t_end=17 * dt, checkpoint=ck)
    rest = run_scene(load_scene(path), batch=None, t_end=n * dt, resume=ck)
    assert rest.steps_run == n - 17 and rest.batch == 3
    for k in ("positions", "rotations", "newton_iters", "pose0", "t", "status", "fail_time"):
        np.testing.assert_array_equal(getattr(rest, k), getattr(full, k), err_msg=k)
    for k, v in full.final_state.items():
        np.testing.assert_array_equal(rest.final_state[k], v, err_msg=f"State.{k}")


def test_checkpoint_refuses_other_scene_and_settings(tmp_path):
    ck = tmp_path / "ck.npz"
    run_scene(load_scene(SCENES / "two_link.toml"), t_end=0.05, checkpoint=ck)
    with pytest.raises(InputError, match="different scene"):
        run_scene(load_scene(TWO_LINK.replace("d_inner = 0.027", "d_inner = 0.026")), t_end=0.1, resume=ck)
    with pytest.raises(InputError, match=r"--dt: expected the checkpoint's dt = 0.01"):
        run_scene(load_scene(SCENES / "two_link.toml"), dt=0.005, t_end=0.1, resume=ck)
    with pytest.raises(InputError, match=r"--batch: expected the checkpoint's batch 1, got 2"):
        run_scene(load_scene(SCENES / "two_link.toml"), batch=2, t_end=0.1, resume=ck)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a readable .npz"):
        run_scene(load_scene(SCENES / "two_link.toml"), t_end=0.1, resume=tmp_path / "junk.npz")


# ---------------------------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------------------------
def test_cli_run_and_plot_end_to_end(tmp_path, capsys):
    out, png, gif = tmp_path / "run.npz", tmp_path / "tip.png", tmp_path / "anim.gif"
    rc = cli.main(["run", str(SCENES / "four_bar.toml"), "--out", str(out), "--batch", "2", "--t-end", "0.2"])
    assert rc == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert re.match(r"four_bar: 20 steps x 2 instances in [\d.]+ s \(\d+ instance-steps/s\), failed to converge: 0$", line)
    z = np.load(out)
    assert z["positions"].shape == (2, 21, 4, 3) and z["rotations"].shape == (2, 21, 4, 3, 3)
    assert z["t"].shape == (21,) and z["status"].shape == (2,) and list(z["frames"])[0] == "crank"
    rc = cli.main(["plot", str(out), "--out", str(png), "--animate", str(gif), "--max-frames", "8"])
    assert rc == 0 and png.stat().st_size > 1000
    import matplotlib.image
    from PIL import Image

    assert matplotlib.image.imread(png).ndim == 3
    with Image.open(gif) as im:
        assert im.n_frames == 8


def test_cli_checkpoint_resume_matches_full_run(tmp_path, capsys):
    scene = str(SCENES / "two_link.toml")
    full, part, ck = tmp_path / "full.npz", tmp_path / "res.npz", tmp_path / "ck.npz"
    assert cli.main(["run", scene, "--t-end", "0.3", "--out", str(full), "--quiet", "--batch", "2"]) == 0
    assert cli.main(["run", scene, "--t-end", "0.1", "--checkpoint", str(ck), "--quiet", "--batch", "2"]) == 0
    assert cli.main(["run", scene, "--t-end", "0.3", "--resume", str(ck), "--out", str(part), "--quiet"]) == 0
    a, b = np.load(full), np.load(part)
    for k in ("positions", "rotations", "t", "status"):
        np.testing.assert_array_equal(a[k], b[k])
    assert "20 steps x 2 instances" in capsys.readouterr().out


@pytest.mark.parametrize("argv,expect", [
    (["run", "nope.toml"], "does not exist"),
    (["run", str(SCENES / "two_link.toml"), "--batch", "0"], "--batch: expected an integer >= 1, got '0'"),
    (["run", str(SCENES / "two_link.toml"), "--dt", "-1"], "--dt: expected a positive number, got '-1'"),
    (["run", str(SCENES / "two_link.toml"), "--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["plot", "nope.npz", "--out", "x.png"], "does not exist"),
    (["run", str(SCENES / "two_link.toml"), "--resume", "nope.npz"], "--resume: checkpoint 'nope.npz' does not exist"),
])
def test_cli_errors_are_one_line(tmp_path, capsys, argv, expect):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"flexwarp {argv[0]}: error: ") and expect in err and err.count("\n") == 1 and "Traceback" not in err


def test_cli_bad_scene_file_names_line(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(TWO_LINK.replace('position = [1.5, 0.0, 0.0]\naxis = [0.0, 0.0, 1.0]',
                                  'position = [1.5, 0.0, 0.0]\naxis = [0, 0, 0]'))
    assert cli.main(["run", str(p), "--quiet"]) == 2
    err = capsys.readouterr().err
    n = line_of(p.read_text(), "axis = [0, 0, 0]")
    assert f"{p}:{n}: joint[1].axis: expected a non-zero 3-vector, got [0, 0, 0]" in err


# ---------------------------------------------------------------------------------------------------------------
# attachments, initial velocities, loads, limits
# ---------------------------------------------------------------------------------------------------------------
def test_constant_drive_with_consistent_initial_rotation_matches_builder():
    text = TWO_LINK.replace('drive = { type = "rest_to_rest", amplitude = 6.283185307179586, duration = 6.283185307179586 }',
                            'drive = { type = "constant_velocity", rate = 1.0 }')
    text += "\n[initial]\nomega = [0.0, 0.0, 1.0]\npoint = [0.0, 0.0, 0.0]\n"
    b, _, sol = load_scene(text)
    ref, _ = two_link(model="FF", elements=2, drive="constant")
    np.testing.assert_array_equal(np.array(b.node_vel), np.array(ref.node_vel))
    np.testing.assert_array_equal(run_builder(b, sol.dt, 20), run_builder(ref, sol.dt, 20))


def test_start_at_shares_a_collinear_node_and_welds_otherwise():
    text = TWO_LINK.replace('start = [1.5, 0.0, 0.0]\nend = [3.0, 0.0, 0.0]', 'start_at = "link1.end"\nend = [3.0, 0.0, 0.0]')
    text = text[: text.index('[[joint]]\nname = "joint2"')] + text[text.index("[record]"):]
    b, _, _ = load_scene(text)
    beams = b.scene_info.refs
    assert beams["link2"][1].first == beams["link1"][1].last and len(b.joints) == 1  # one straight beam of 4 elements
    bent = text.replace('start_at = "link1.end"\nend = [3.0, 0.0, 0.0]', 'start_at = "link1.end"\nend = [1.5, 1.5, 0.0]')
    b2, rec, sol = load_scene(bent)
    assert sorted(j.kind for j in b2.joints) == ["revolute", "rigid"]  # an L-shaped arm: welded corner
    weld = next(i for i, j in enumerate(b2.joints) if j.kind == "rigid")
    assert b2.scene_info.joint_where[weld].startswith("beam[1].start_at")
    res = run_scene((b2, rec, sol), t_end=0.05)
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


def test_recording_too_large_is_refused():
    with pytest.raises(InputError, match=r"record: .* GiB; expected at most 4 GiB"):
        run_scene(load_scene(SCENES / "two_link.toml"), t_end=1e9)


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


def test_usd_export_round_trips_the_node_motion(tmp_path):
    from flexwarp.cli import main as cli_main
    from flexwarp.io.usd import read_usda_transforms

    run, png, usd = tmp_path / "r.npz", tmp_path / "r.png", tmp_path / "r.usda"
    scene = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "four_bar.toml"
    assert cli_main(["run", str(scene), "--out", str(run), "--t-end", "0.1", "--quiet"]) == 0
    assert cli_main(["plot", str(run), "--out", str(png), "--usd", str(usd)]) == 0
    d = np.load(run)
    text = usd.read_text()
    assert text.startswith("#usda 1.0") and text.count("def Xform") == d["pose0"].shape[1] + 1
    first = str(d["draw_node_names"][0])
    import re

    ident = re.sub(r"[^A-Za-z0-9_]", "_", first)
    samples = read_usda_transforms(usd, ident)
    assert len(samples) == d["t"].shape[0]
    np.testing.assert_allclose(samples[len(samples) - 1], d["pose0"][-1, 0], atol=1e-8)
