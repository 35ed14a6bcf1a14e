"""The command line as a whole: --version, python -m flexwarp, help with defaults, the exit-code table
(flexwarp/cli/__init__.py), output paths refused before a run, Ctrl-C, the --plot title, no CUDA warning on CPU."""
import argparse
import importlib
import os
import subprocess
import sys
from importlib.metadata import entry_points, version

import numpy as np
import pytest
import warp as wp

from flexwarp import cli
from flexwarp.cli import EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_OK, main
from flexwarp.studies import two_link

QUICK_RUN = ["two-link", "--model", "RR", "--dt", "0.1", "--t-end", "0.2", "--quiet"]


def flexwarp_process(*args, env=None):
    """`python -m flexwarp ARGS` in a fresh process."""
    env = {k: v for k, v in os.environ.items() if k != "FLEXWARP_WARP_WARNINGS"} if env is None else env
    return subprocess.run([sys.executable, "-m", "flexwarp", *args], capture_output=True, text=True, env=env,
                          timeout=300)


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err, err
    return err


def test_version_in_process_and_as_module(capsys):
    assert main(["--version"]) == EXIT_OK
    assert capsys.readouterr().out.strip() == f"flexwarp {version('flexwarp')}"
    p = flexwarp_process("--version")
    assert p.returncode == 0 and p.stdout.strip() == f"flexwarp {version('flexwarp')}"


def test_console_script_is_the_dispatcher():
    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "flexwarp"]
    assert ep.load() is main


def test_python_m_flexwarp_runs_without_the_cuda_warning_on_cpu(device):
    if device != "cpu":
        pytest.skip("the CUDA-driver warning exists only without a GPU")
    p = flexwarp_process("two-link", "--model", "RR", "--dt", "0.1", "--t-end", "0.2", "--device", device)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("RR: 2 steps x 1 instances")
    assert "CUDA" not in p.stderr, p.stderr
    if not wp.is_cuda_available():  # here Warp does warn when asked to: the silencing is what removed it
        loud = flexwarp_process(*QUICK_RUN, env=dict(os.environ, FLEXWARP_WARP_WARNINGS="1"))
        assert loud.returncode == 0 and "CUDA" in loud.stderr


def _command_parsers():
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("module", cli.COMMAND_MODULES)
def test_every_option_has_help_and_shows_its_default(module):
    mod = importlib.import_module(f"flexwarp.cli.{module}")
    parser = _command_parsers()[mod.NAME]
    shown = " ".join(parser.format_help().split())
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        name = "/".join(action.option_strings) or action.dest
        assert action.help, f"{mod.NAME} {name} has no help text"
        if action.required or action.default is None:
            assert "default" in action.help or action.required or not action.option_strings, (
                f"{mod.NAME} {name}: says nothing of what happens without it")
        else:
            assert f"(default: {action.default})" in shown, f"{mod.NAME} {name}: default not shown"


def test_top_level_help_names_every_command(capsys):
    assert main(["--help"]) == EXIT_OK
    out = capsys.readouterr().out
    for name in ("two-link", "run", "plot", "sweep", "advise"):
        assert name in out
    assert "3 an instance failed" in out and "130 interrupted" in out


@pytest.mark.parametrize("argv,message", [
    (["two-link", "--dt", "-1"], "--dt: expected a positive number [s], got -1"),
    (["two-link", "--dt", "abc"], "argument --dt: invalid float value: 'abc'"),
    (["two-link", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["two-link", "--model", "QF"], "--model: expected RR, RF, FR or FF"),
    (["two-link", "--study", "--steps", "0.1,x"], "--steps must be comma-separated numbers"),
    (["two-link", "--study", "--out", "x.npz"], "--out belong to one run"),
    (["two-link", "--resume"], "--resume belongs to --study"),
    (["two-link", "--batch", "0"], "--batch: expected an integer in 1..16777216, got 0"),
    (["no-such-command"], "invalid choice: 'no-such-command'"),
    ([], "the following arguments are required: COMMAND"),
])
def test_bad_input_is_exit_2_in_one_line(argv, message, capsys):
    assert main(argv) == EXIT_INPUT
    assert message in one_line_error(capsys)


def test_a_failed_instance_is_exit_3(capsys, device):
    # FF at h = 0.5 s: Newton does not converge at t = 1 s; the run still reports
    assert main(["two-link", "--model", "FF", "--dt", "0.5", "--t-end", "3", "--quiet", "--device", device]) \
        == EXIT_FAILED
    out = capsys.readouterr().out
    assert "failed: 1" in out and "instance 0: newton did not converge at t = 1 s" in out


def _no_run(*a, **k):
    raise AssertionError("the run started although its output cannot be written")


@pytest.mark.parametrize("option", ["--out", "--plot"])
def test_unwritable_output_is_refused_before_the_run(option, tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setattr(two_link, "run", _no_run)
    assert main(QUICK_RUN + [option, str(blocker / "x.out")]) == EXIT_INPUT
    err = one_line_error(capsys)
    assert option in err and "cannot create folder" in err
    monkeypatch.setattr(two_link, "study", _no_run)
    assert main(["two-link", "--study", "--out-dir", str(blocker / "study")]) == EXIT_INPUT
    assert "--out-dir" in one_line_error(capsys)


def test_output_in_a_missing_folder_is_written(tmp_path, device):
    out = tmp_path / "missing" / "deeper" / "x.npz"
    assert main(QUICK_RUN + ["--device", device, "--out", str(out)]) == EXIT_OK
    assert np.load(out)["tip"].shape == (1, 3, 3)


@pytest.mark.parametrize("argv,hint", [
    (["two-link", "--model", "RR"], "nothing was written"),
    (["two-link", "--study", "--out-dir", "somewhere"], "somewhere/; the same command with --resume skips them"),
    (["advise", "--tolerance", "0.01", "--cache", "c.json"], "cached in c.json; the same command goes on"),
])
def test_ctrl_c_is_exit_130_with_a_hint(argv, hint, monkeypatch, capsys):
    mod = importlib.import_module(f"flexwarp.cli.{argv[0].replace('-', '_')}")

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(mod, "run", interrupted)
    assert main(argv) == EXIT_INTERRUPTED
    err = one_line_error(capsys)
    assert err.startswith(f"flexwarp {argv[0]}: interrupted; ") and hint in err


def test_interrupted_study_resumes_without_rerunning(tmp_path, monkeypatch, capsys, device):
    real, calls = two_link.run, []

    def third_is_interrupted(*a, **k):
        calls.append(a[0])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    argv = ["two-link", "--study", "--steps", "0.1", "--out-dir", str(tmp_path), "--quiet", "--device", device]
    monkeypatch.setattr(two_link, "run", third_is_interrupted)
    assert main(argv) == EXIT_INTERRUPTED
    assert "--resume" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two_link_RF_h0.1.npz", "two_link_RR_h0.1.npz"]
    before = np.load(tmp_path / "two_link_RR_h0.1.npz")["tip"]
    calls.clear()
    monkeypatch.setattr(two_link, "run", lambda *a, **k: calls.append(a[0]) or real(*a, **k))
    assert main(argv + ["--resume"]) == EXIT_OK
    assert calls == ["FR", "FF", "FF2", "FF5", "FF10"]  # RR and RF were read back
    table = (tmp_path / "two_link_table.md").read_text()
    assert all(f"| 0.1 | {lab} |" in table for lab in two_link.STUDY_MODELS)
    np.testing.assert_array_equal(np.load(tmp_path / "two_link_RR_h0.1.npz")["tip"], before)
    calls.clear()
    assert main(argv + ["--resume", "--rho-inf", "0.6"]) == EXIT_OK  # other settings: every run again
    assert len(calls) == len(two_link.STUDY_MODELS)


def test_plot_title_states_the_runs_own_settings(tmp_path, monkeypatch, device):
    from flexwarp.plots import two_link_plots

    titles = []
    monkeypatch.setattr(two_link_plots, "savefig", lambda fig, path, **k: titles.append(fig._suptitle.get_text()))
    argv = ["two-link", "--model", "FF2", "--dt", "0.05", "--t-end", "0.3", "--rho-inf", "0.8", "--drive",
            "constant", "--inertia", "consistent", "--batch", "2", "--quiet", "--device", device]
    assert main(argv + ["--plot", str(tmp_path / "tip.png")]) == EXIT_OK
    title = " ".join(titles[0].split())
    for part in ("FF2", "h = 0.05 s", "t_end = 0.3 s", "rho_inf = 0.8", "constant drive", "consistent inertia",
                 "batch 2"):
        assert part in title, title
    assert "1e-2" not in title and "0.01" not in title
