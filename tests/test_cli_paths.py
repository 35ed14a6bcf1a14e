"""`flexwarp plot` and `flexwarp advise` at the edge (issue 17): special files (a fifo, a device) as inputs are
refused in one line before anything reads them (a fifo would block np.load or the JSON read), stale temporary files
of interrupted writers beside their outputs are removed, and every InputError message is one line, centrally."""
import json
import os
import signal
from pathlib import Path

import pytest

from flexwarp import cli
from flexwarp.errors import InputError, one_line

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "examples" / "scenes"
STALE = ".{}.tmp-99999999"  # flexwarp.io.atomic's temporary name, of a process that no longer runs


@pytest.fixture(autouse=True)
def no_hang():
    """A command that opened a fifo would block: fail instead of hanging the suite."""
    def alarm(*_):
        raise TimeoutError("the command blocked on a special file")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


def fifo(path):
    os.mkfifo(path)
    return path


def one_error_line(capsys, *expect):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for e in expect:
        assert e in err, err
    return err


def test_plot_refuses_a_fifo_or_a_device_as_input(tmp_path, capsys):
    for path in (fifo(tmp_path / "run.npz"), Path("/dev/null")):
        assert cli.main(["plot", str(path), "--out", str(tmp_path / "x.png")]) == cli.EXIT_INPUT
        one_error_line(capsys, f"input {str(path)!r} is not a regular file")


def test_plot_refuses_special_files_in_study_and_sweep_folders(tmp_path, capsys):
    study = tmp_path / "study"
    study.mkdir()
    fifo(study / "two_link_FF_h0.01.npz")
    assert cli.main(["plot", str(study)]) == cli.EXIT_INPUT
    one_error_line(capsys, "study run file", "two_link_FF_h0.01.npz", "not a regular file")
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    fifo(sweep / "manifest.json")
    assert cli.main(["plot", str(sweep)]) == cli.EXIT_INPUT
    one_error_line(capsys, "sweep file", "manifest.json", "not a regular file")
    (sweep / "manifest.json").unlink()
    (sweep / "manifest.json").write_text("{}")
    (sweep / "chunks").mkdir()
    fifo(sweep / "chunks" / "chunk_00000.csv")
    assert cli.main(["plot", str(sweep)]) == cli.EXIT_INPUT
    one_error_line(capsys, "sweep chunk file", "chunk_00000.csv")


def test_plot_removes_stale_temporaries_of_its_outputs(tmp_path, capsys, device):
    run = tmp_path / "run.npz"
    assert cli.main(["run", str(SCENES / "four_bar.toml"), "--t-end", "0.03", "--out", str(run), "--quiet",
                     "--device", device]) == 0
    figs = tmp_path / "figs"
    figs.mkdir()
    stale = [figs / STALE.format("tip.png"), figs / STALE.format("anim.gif")]
    for s in stale:
        s.write_bytes(b"left by an interrupted writer")
    assert cli.main(["plot", str(run), "--out", str(figs / "tip.png"), "--animate", str(figs / "anim.gif"),
                     "--max-frames", "2"]) == 0
    assert not any(s.exists() for s in stale) and (figs / "tip.png").exists()
    # a study folder's figure: stale temporaries in its folder go too (here the run holds no study files)
    study = tmp_path / "study"
    study.mkdir()
    stale_fig = study / STALE.format("two_link_tip.png")
    stale_fig.write_bytes(b"x")
    (study / "two_link_table.md").write_text("| model |\n")
    assert cli.main(["plot", str(study)]) == cli.EXIT_INPUT
    one_error_line(capsys, "holds no two_link_<model>_h<h>.npz files")
    assert not stale_fig.exists()


def test_plot_sweep_report_removes_stale_temporaries(tmp_path, capsys):
    """The report folder of a sweep: stale temporaries there are removed before the report is rebuilt (here the
    manifest is unreadable, so the rebuild itself is refused in one line afterwards)."""
    sweep = tmp_path / "sweep"
    (sweep / "report").mkdir(parents=True)
    (sweep / "manifest.json").write_text(json.dumps({"not": "a manifest"}))
    stale = sweep / "report" / STALE.format("histograms.png")
    stale.write_bytes(b"x")
    assert cli.main(["plot", str(sweep)]) == cli.EXIT_INPUT
    one_error_line(capsys, "manifest.json")
    assert not stale.exists()


def test_advise_refuses_a_special_cache_and_removes_stale_temporaries(tmp_path, capsys):
    args = ["advise", "--tolerance", "0.01", "--models", "RR", "--steps", "0.1", "--quiet"]
    cache = fifo(tmp_path / "cache.json")
    assert cli.main(args + ["--cache", str(cache)]) == cli.EXIT_INPUT
    one_error_line(capsys, f"--cache {str(cache)!r} is not a regular file")
    folder = tmp_path / "c"
    folder.mkdir()
    stale = folder / STALE.format("cache.json")
    stale.write_bytes(b"{")
    # a negative tolerance is refused after the cache is prepared, before any run
    assert cli.main(["advise", "--tolerance", "-1", "--models", "RR", "--steps", "0.1", "--quiet", "--cache",
                     str(folder / "cache.json")]) == cli.EXIT_INPUT
    one_error_line(capsys, "tolerance")
    assert not stale.exists()


def test_input_error_messages_are_one_line():
    arr = "[[1. 0.]\n [0. 1.]]"
    e = InputError(f"scene.toml:3: joint[0].frame: expected a rotation, got\n  {arr}\r\n")
    assert str(e) == "scene.toml:3: joint[0].frame: expected a rotation, got [[1. 0.] [0. 1.]]"
    assert one_line("a\n\n   b  \n c") == "a b c" and one_line("no break") == "no break"
    assert str(InputError("kept as it is")) == "kept as it is"
    assert e.args == (str(e),) and isinstance(e, ValueError)


def test_cli_prints_every_error_on_one_line(tmp_path, capsys, monkeypatch):
    """Whatever builds a message (an exception subclass, a message assembled elsewhere), the dispatcher prints one
    line, for input errors and internal errors alike."""
    import flexwarp.cli.plot as plot

    class Multi(InputError):
        def __str__(self):
            return "first line\nsecond line"

    def raise_input(args):
        raise Multi("x")

    monkeypatch.setattr(plot, "run", raise_input)
    assert cli.main(["plot", str(tmp_path / "a.npz")]) == cli.EXIT_INPUT
    assert one_error_line(capsys).strip() == "flexwarp plot: error: first line second line"

    def raise_bug(args):
        raise RuntimeError("boom\n  at line 2")

    monkeypatch.setattr(plot, "run", raise_bug)
    monkeypatch.delenv("FLEXWARP_DEBUG", raising=False)
    assert cli.main(["plot", str(tmp_path / "a.npz")]) == cli.EXIT_INTERNAL
    one_error_line(capsys, "internal error (RuntimeError): boom at line 2;")
