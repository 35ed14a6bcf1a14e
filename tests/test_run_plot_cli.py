"""`flexwarp run` and `flexwarp plot`: end to end, checkpoints and resume from the command line, one-line errors,
output paths checked before the run, every output plotted, USD export."""
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from scene_cases import SCENES, TWO_LINK, line_of

from flexwarp import cli


# ---------------------------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------------------------
def test_cli_run_and_plot_end_to_end(tmp_path, capsys, device):
    out, png, gif = tmp_path / "run.npz", tmp_path / "tip.png", tmp_path / "anim.gif"
    rc = cli.main(["run", str(SCENES / "four_bar.toml"), "--out", str(out), "--batch", "2", "--t-end", "0.2",
                   "--device", device])
    assert rc == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert re.match(r"four_bar: 20 steps x 2 instances in [\d.]+ s \(\d+ instance-steps/s\), failed to converge: 0$",
                    line)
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


def test_cli_checkpoint_resume_matches_full_run(tmp_path, capsys, device):
    scene = str(SCENES / "two_link.toml")
    dev = ["--device", device]
    full, part, ck = tmp_path / "full.npz", tmp_path / "res.npz", tmp_path / "ck.npz"
    assert cli.main(["run", scene, "--t-end", "0.3", "--out", str(full), "--quiet", "--batch", "2", *dev]) == 0
    assert cli.main(["run", scene, "--t-end", "0.1", "--checkpoint", str(ck), "--quiet", "--batch", "2", *dev]) == 0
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
    assert err.startswith(f"flexwarp {argv[0]}: error: ") and expect in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_cli_bad_scene_file_names_line(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(TWO_LINK.replace('position = [1.5, 0.0, 0.0]\naxis = [0.0, 0.0, 1.0]',
                                  'position = [1.5, 0.0, 0.0]\naxis = [0, 0, 0]'))
    assert cli.main(["run", str(p), "--quiet"]) == 2
    err = capsys.readouterr().err
    n = line_of(p.read_text(), "axis = [0, 0, 0]")
    assert f"{p}:{n}: joint[1].axis: expected a non-zero 3-vector, got [0, 0, 0]" in err


def test_usd_export_round_trips_the_node_motion(tmp_path, device):
    from flexwarp.cli import main as cli_main
    from flexwarp.io.usd import read_usda_transforms

    run, png, usd = tmp_path / "r.npz", tmp_path / "r.png", tmp_path / "r.usda"
    scene = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "four_bar.toml"
    assert cli_main(["run", str(scene), "--out", str(run), "--t-end", "0.1", "--quiet", "--device", device]) == 0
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


def _subparser(name):
    import argparse

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


@pytest.mark.parametrize("name", ["run", "plot"])
def test_every_option_has_help(name):
    for action in _subparser(name)._actions:
        assert action.help, action.option_strings or action.dest


def test_cli_interrupt_names_the_resume_command_that_finishes_the_run(tmp_path, capsys, monkeypatch, device):
    from test_scene_run import interrupt_after

    scene = str(SCENES / "two_link.toml")
    full, out, ck = tmp_path / "full.npz", tmp_path / "out.npz", tmp_path / "ck.npz"
    common = ["--dt", "0.02", "--t-end", "0.3", "--batch", "2", "--quiet"]
    assert cli.main(["run", scene, "--out", str(full), *common, "--device", device]) == 0
    interrupt_after(monkeypatch, 4)
    assert cli.main(["run", scene, "--out", str(out), "--checkpoint", str(ck), *common, "--device", device]) == 130
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert not out.exists() and "interrupted" in err and "up to t = 0.08 s" in err, err
    command = err.split("resume with: ")[1].strip()
    argv = shlex.split(command)
    assert argv[:2] == ["flexwarp", "run"] and "--t-end" not in argv and "--batch" not in argv
    assert cli.main(argv[1:]) == 0
    a, b = np.load(full), np.load(out)
    for k in ("positions", "rotations", "t", "status", "newton_iters"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_cli_interrupt_without_checkpoint_says_nothing_was_saved(tmp_path, capsys, monkeypatch, device):
    from test_scene_run import interrupt_after

    interrupt_after(monkeypatch, 2)
    assert cli.main(["run", str(SCENES / "two_link.toml"), "--t-end", "0.3", "--quiet", "--device", device]) == 130
    assert "nothing was saved (run with --checkpoint FILE" in capsys.readouterr().err


@pytest.mark.parametrize("option", ["--out", "--checkpoint"])
def test_cli_refuses_an_unwritable_output_before_the_run(tmp_path, capsys, option, monkeypatch):
    from flexwarp.io import scene_loader

    (tmp_path / "file").write_text("x")
    monkeypatch.setattr(scene_loader, "load_scene", None)  # nothing may be loaded, let alone run
    assert cli.main(["run", str(SCENES / "two_link.toml"), option, str(tmp_path / "file" / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"flexwarp run: error: {option} ") and "cannot create folder" in err and err.count("\n") == 1


def test_cli_refuses_the_checkpoint_as_out(tmp_path, capsys):
    ck = str(tmp_path / "ck.npz")
    assert cli.main(["run", str(SCENES / "two_link.toml"), "--out", ck, "--checkpoint", ck]) == 2
    assert "is also the checkpoint" in capsys.readouterr().err


def test_cli_removes_stale_temporary_files(tmp_path, device):
    stale = tmp_path / ".run.npz.tmp-99999999"
    stale.write_bytes(b"left by an interrupted writer")
    assert cli.main(["run", str(SCENES / "two_link.toml"), "--t-end", "0.02", "--out", str(tmp_path / "run.npz"),
                     "--quiet", "--device", device]) == 0
    assert not stale.exists() and (tmp_path / "run.npz").exists()


def test_plot_reads_a_checkpoint(tmp_path, capsys, device):
    ck, gif = tmp_path / "ck.npz", tmp_path / "ck.gif"
    assert cli.main(["run", str(SCENES / "four_bar.toml"), "--t-end", "0.05", "--checkpoint", str(ck), "--quiet",
                     "--device", device]) == 0
    assert cli.main(["plot", str(ck), "--animate", str(gif), "--max-frames", "3"]) == 0
    assert (tmp_path / "ck.png").stat().st_size > 1000  # default --out: the input name with .png
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 3
    assert "wrote" in capsys.readouterr().out


def test_plot_reads_a_two_link_file(tmp_path, capsys, device):
    npz, png = tmp_path / "rr.npz", tmp_path / "rr.png"
    assert cli.main(["two-link", "--model", "RR", "--t-end", "0.05", "--out", str(npz), "--quiet",
                     "--device", device]) == 0
    assert cli.main(["plot", str(npz), "--out", str(png)]) == 0 and png.stat().st_size > 1000
    capsys.readouterr()
    assert cli.main(["plot", str(npz), "--animate", str(tmp_path / "rr.gif")]) == 2
    err = capsys.readouterr().err
    assert "--animate" in err and "two-link file" in err and err.count("\n") == 1


def test_plot_refuses_other_files(tmp_path, capsys):
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    (tmp_path / "sweep").mkdir()
    (tmp_path / "sweep" / "results.csv").write_text("sample\n")
    (tmp_path / "empty").mkdir()
    no_sweep = "manifest.json' does not exist: {!r} is not an output folder of `flexwarp sweep`"
    for target, expect in ((tmp_path / "other.npz", "holds none of the outputs"),
                           (tmp_path / "sweep", no_sweep.format(str(tmp_path / "sweep"))),
                           (tmp_path / "empty", no_sweep.format(str(tmp_path / "empty")))):
        assert cli.main(["plot", str(target)]) == 2
        err = capsys.readouterr().err
        assert expect in err and err.count("\n") == 1


def test_plot_redraws_a_study_folder(tmp_path, capsys, device):
    """The study folder is an output too: its Fig. 3-style figure is redrawn from the run files it holds."""
    study = tmp_path / "study"
    assert cli.main(["two-link", "--study", "--steps", "0.1", "--out-dir", str(study), "--quiet",
                     "--device", device]) == 0
    capsys.readouterr()
    fig = tmp_path / "fig.png"
    assert cli.main(["plot", str(study), "--out", str(fig)]) == 0
    assert fig.stat().st_size > 1000 and "(FF, FR, RF, RR)" in capsys.readouterr().out  # the paper's four models
    for name in study.glob("two_link_*.npz"):
        name.unlink()
    assert cli.main(["plot", str(study)]) == 2  # the table alone holds no runs to draw
    err = capsys.readouterr().err
    assert "holds no two_link_<model>_h<h>.npz files" in err and err.count("\n") == 1
