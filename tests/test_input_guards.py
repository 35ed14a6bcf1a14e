"""Regression cases of every escape class of issue 17 item 2 (and those bench/fuzz_inputs.py found): each input
that raised a RecursionError, ValueError, OverflowError or MemoryError, read a device without bound, was accepted
and failed later, or gave a multi-line message, now gives one InputError line naming the file and the field."""
import os
import re
from pathlib import Path

import numpy as np
import pytest

from flexwarp import cli
from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.io import budget
from flexwarp.io.input_files import one_line, parse_toml
from flexwarp.io.scene_loader import load_scene
from flexwarp.io.urdf import load_urdf
from flexwarp.studies.sweep.config import SweepConfig
from flexwarp.studies.sweep.sampling import sample_values
from flexwarp.studies.sweep.specs import check_samples

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = (EXAMPLES / "scenes" / "two_link.toml").read_text()
SWEEP = (EXAMPLES / "sweep_ff.toml").read_text()


def _refused(fn, *words) -> str:
    with pytest.raises(InputError) as e:
        fn()
    msg = str(e.value)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


def _scene(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ---- parser: nesting depth, integer size ----
@pytest.mark.parametrize("deep", ["x = " + "[" * 5000 + "]" * 5000, "x = " + "{a=" * 3000 + "1" + "}" * 3000,
                                  "x = " + "[" * 40 + "]" * 40])
def test_deep_nesting_is_refused_before_the_parser_recurses(tmp_path, deep):
    p = _scene(tmp_path, deep + "\n" + SCENE)
    _refused(lambda: load_scene(p), f"{p}:1: x: nesting", "deeper than 32")
    _refused(lambda: SweepConfig.load(_scene(tmp_path, deep + "\n" + SWEEP, "w.toml")), "w.toml:1: x: nesting")


def test_deep_data_given_as_a_dict_is_refused():
    v = 1
    for _ in range(5000):
        v = [v]
    _refused(lambda: load_scene({"scene": {"x": v}}), "<scene>", "scene.x", "nesting")


@pytest.mark.parametrize("digits", ["9" * 5000, "9" * 4000, "9" * 31])
def test_integers_of_many_digits_are_refused(tmp_path, digits):
    p = _scene(tmp_path, SCENE.replace("elements = 2\n", f"elements = {digits}\n", 1))
    _refused(lambda: load_scene(p), f"{p}:19: elements: an integer of {len(digits)} digits")


def test_huge_hex_integer_is_refused_with_its_field(tmp_path):
    p = _scene(tmp_path, SCENE.replace("elements = 2\n", f"elements = 0x{'f' * 3000}\n", 1))
    _refused(lambda: load_scene(p), "beam[0].elements", "more than 30 digits")


# ---- numbers: overflow of finite values, subnormal and tiny steps ----
@pytest.mark.parametrize("old, new, field", [
    ("d_outer = 0.030", "d_outer = 1e308", "sections.tube30.d_outer"),
    ("end = [1.5, 0.0, 0.0]", "end = [1e308, 0.0, 0.0]", "beam[0].end[0]"),
    ("dt = 0.01 ", "dt = 5e-324 ", "solver.dt"),
    ("dt = 0.01 ", "dt = 1e-300 ", "solver.dt"),
])
def test_numbers_beyond_physical_magnitude_are_refused(tmp_path, old, new, field):
    p = _scene(tmp_path, SCENE.replace(old, new, 1))
    _refused(lambda: load_scene(p), str(p), field, "magnitude in [1e-30, 1e+30]")


def test_step_count_is_bounded(tmp_path, monkeypatch):
    p = _scene(tmp_path, SCENE.replace("dt = 0.01 ", "dt = 1e-20 "))
    _refused(lambda: load_scene(p), f"{p}:", "solver.dt", "steps, more than", "FLEXWARP_MAX_STEPS")
    monkeypatch.setenv("FLEXWARP_MAX_STEPS", "100")
    _refused(lambda: load_scene(_scene(tmp_path, SCENE, "t.toml")), "628 steps, more than 100")
    _refused(lambda: budget.check_steps(1.0, 5e-324, "--dt"), "--dt", "more than 1e308 steps")
    monkeypatch.delenv("FLEXWARP_MAX_STEPS")
    cfg = _scene(tmp_path, SWEEP.replace("dt = 0.01", "dt = 1e-12"), "w.toml")
    _refused(lambda: SweepConfig.load(cfg), "w.toml", "dt: t_end / dt")


def test_run_options_are_checked_before_the_run(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(SCENE)
    for opts, words in ((["--dt", "5e-324"], "--dt: t_end / dt"), (["--t-end", "1e7", "--dt", "1e-6"], "1e+13 steps"),
                        (["--batch", "100000000"], "at batch 100000000 needs about")):
        assert cli.main(["run", str(p), "--check", *opts]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    assert cli.main(["run", str(p), "--check"]) == 0
    assert "ok: 6 nodes, 4 elements, 2 joints, 628 steps" in capsys.readouterr().out


# ---- model size: refused before anything is built ----
def _chain(n):
    bodies = "".join(f'[[body]]\nname="b{i}"\nmass=1.0\ninertia=[0.1,0.1,0.1]\nposition=[{i * 0.1},0,0]\n'
                     for i in range(n))
    joints = "".join(f'[[joint]]\ntype="revolute"\nparent="{"ground" if i == 0 else f"b{i - 1}"}"\nchild="b{i}"\n'
                     f'axis=[0,0,1]\n' for i in range(n))
    return "[scene]\n" + bodies + joints


def test_a_chain_of_ten_thousand_bodies_is_refused_at_the_joint_that_crosses_the_limit(tmp_path):
    p = _scene(tmp_path, _chain(10_000))
    _refused(lambda: load_scene(p), str(p), "joint[200]:", "more than 1200", "FLEXWARP_MAX_CONSTRAINTS=")


def test_a_million_elements_over_many_beams_are_refused_before_building(tmp_path):
    beams = "".join(f'[[beam]]\nname="l{i}"\nstart=[0,{i},0]\nend=[1,{i},0]\nelements=10000\nsection="s"\n'
                    f'material="aluminium_6061"\n' for i in range(100))
    p = _scene(tmp_path, '[sections.s]\ntype="tube"\nd_outer=0.03\nd_inner=0.027\n' + beams)
    _refused(lambda: load_scene(p), str(p), "beam[1]:", "20002 nodes, more than 20000", "FLEXWARP_MAX_NODES=")


def test_memory_estimate_refuses_before_finalize_allocates(monkeypatch):
    b = SceneBuilder()
    b.add_body(1.0, np.eye(3) * 0.1, [0, 0, 0])
    c = budget.Counts.of_builder(b)
    parts = budget.model_bytes(c, batch=10**9)
    assert parts["workspace"] > 10**12  # about 1.7 kB per instance
    _refused(lambda: b.finalize(batch=10**9), "the model (1 nodes", "at batch 1000000000 needs about",
             "FLEXWARP_MAX_MEMORY_GB=")
    monkeypatch.setenv("FLEXWARP_MAX_MEMORY_GB", "1e-6")
    _refused(lambda: b.finalize(batch=1), "(FLEXWARP_MAX_MEMORY_GB=1e-06); expected a smaller model")
    monkeypatch.setenv("FLEXWARP_MAX_MEMORY_GB", "lots")
    _refused(lambda: b.finalize(batch=1), "FLEXWARP_MAX_MEMORY_GB: expected a positive number, got 'lots'")


# ---- files: regular files only, bounded size, text ----
def _specials(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "folder").mkdir()
    return [("/dev/zero", "not a regular file"), ("/proc/self/mem", "cannot be read"), (str(fifo), "not a regular"),
            (str(tmp_path / "folder"), "is a directory"), (str(tmp_path / "missing.urdf"), "does not exist")]


def test_urdf_and_scene_paths_are_regular_files_only(tmp_path):
    for path, words in _specials(tmp_path):
        p = _scene(tmp_path, f'[scene]\nurdf = "{path}"\n')
        _refused(lambda p=p: load_scene(p), f"{p}:2: scene.urdf: URDF file {path!r}", words)
        _refused(lambda path=path: load_urdf(path), words)
        if "urdf" not in path:
            _refused(lambda path=path: load_scene(path), f"scene file {path!r}", words)
            _refused(lambda path=path: SweepConfig.load(path), f"config file {path!r}", words)


def test_a_checkpoint_to_resume_is_a_regular_file(tmp_path, capsys):
    fifo = tmp_path / "ck.npz"
    os.mkfifo(fifo)  # np.load would block on it
    scene = EXAMPLES / "scenes" / "two_link.toml"
    assert cli.main(["run", str(scene), "--resume", str(fifo)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--resume: checkpoint {str(fifo)!r} is not a regular file" in err[0], err


def test_input_files_are_bounded_in_size_and_line_length(tmp_path, monkeypatch):
    sparse = tmp_path / "big.urdf"
    with open(sparse, "wb") as f:
        f.truncate(10 * 2**30)  # 10 GB, sparse
    _refused(lambda: load_urdf(sparse), "larger than 4 MiB", "FLEXWARP_MAX_INPUT_MB")
    monkeypatch.setenv("FLEXWARP_MAX_INPUT_MB", "0.001")
    _refused(lambda: load_scene(_scene(tmp_path, SCENE)), "larger than 0.001 MiB")
    monkeypatch.delenv("FLEXWARP_MAX_INPUT_MB")
    p = _scene(tmp_path, SCENE.replace("elements = 2\n", "elements = 2\n" + "a" * 200_000 + " = 1\n", 1))
    _refused(lambda: load_scene(p), f"{p}:20:", "a line of 200004 characters")
    p.write_bytes(SCENE.encode()[:300] + b"\xff\xfe" + SCENE.encode()[300:])
    _refused(lambda: load_scene(p), f"{p}:", "not UTF-8 text")


def test_urdf_numbers_and_nesting_are_bounded(tmp_path):
    urdf = (EXAMPLES / "urdf" / "two_link.urdf").read_text()
    p = tmp_path / "a.urdf"
    p.write_text(re.sub(r'<mass value="[^"]*"', '<mass value="1e300"', urdf, count=1))
    _refused(lambda: load_urdf(p), f"{p}:", "<mass value>", "magnitude")
    i = urdf.index(">", urdf.index("<robot")) + 1
    p.write_text(urdf[:i] + "<a>" * 100_000 + "</a>" * 100_000 + urdf[i:])
    load_urdf(p)  # deep unknown elements are skipped without recursion


# ---- messages: one line ----
def test_long_unknown_keys_are_shown_cut(tmp_path):
    p = _scene(tmp_path, SCENE.replace("[scene]\n", "[scene]\n" + "k" * 5000 + " = 1\n", 1))
    msg = _refused(lambda: load_scene(p), "unknown key 'kkkk")
    assert len(msg) < 600


def test_sample_errors_of_a_sweep_are_one_line(tmp_path):
    text = SWEEP.replace("wall = 0.0015", "d_inner = 0.039").replace("samples = 64", "samples = 4")
    cfg = SweepConfig.load(_scene(tmp_path, text, "w.toml"))
    _refused(lambda: check_samples(cfg, sample_values(cfg)), "w.toml: params: invalid samples",
             "sample(s) with d_inner >= d_outer")


def test_multi_line_reprs_become_one_line():
    assert one_line("got array([[0., 0.],\n       [0., 1.]])") == "got array([[0., 0.], [0., 1.]])"
    _refused(lambda: parse_toml("a = [\n1,\n", "x.toml"), "x.toml:", "invalid TOML")


def test_run_scene_refuses_a_subnormal_dt_from_the_python_api():
    """run_scene(dt=5e-324) names the step count instead of overflowing (issue 17 item 2)."""
    from flexwarp.studies.scene_run import run_scene

    with pytest.raises(InputError, match="steps"):
        run_scene(str(Path(__file__).parent.parent / "examples" / "scenes" / "four_bar.toml"), dt=5e-324)


@pytest.mark.parametrize("kw", [dict(damping="1"), dict(damping=True), dict(stiffness=True), dict(initial_rate=True),
                                dict(initial_rate="1.0"), dict(initial_rate=[[1.0]]), dict(axis=("0", 0, 1))])
def test_builder_refuses_bools_strings_and_nested_lists_as_numbers(kw):
    """The Python API no longer coerces True, "1" or [[1.0]] into numbers (scene files already refused them)."""
    b = SceneBuilder()
    body = b.add_body(1.0, [1.0, 1.0, 1.0])
    with pytest.raises(InputError, match="numbers"):
        b.add_joint("revolute", None, body, **kw)
