"""`flexwarp run` and `flexwarp plot`: end to end, checkpoints and resume from the command line, one-line errors,
output paths checked before the run, every output plotted, USD export."""
import re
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
