"""Monte-Carlo design sweeps (flexwarp.studies.sweep): metrics, chunked heterogeneous batches, atomic chunk files
and resume, retries and failure reporting, the local multi-worker and Ray backends, units, the command and its
exit codes, Ctrl-C, the report rebuilt from a folder (`flexwarp plot DIR`). Config reading and sampling:
test_sweep_config.py."""
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.cli import main as cli_main
from flexwarp.errors import InputError
from flexwarp.io import atomic
from flexwarp.solver import solve_static
from flexwarp.studies.sweep import (
    METRIC_NAMES,
    METRICS,
    SweepConfig,
    load_results,
    read_columns,
    read_rows,
    run_sweep,
    sample_values,
    settling_time,
    simulate_chunk,
    write_report,
)
from flexwarp.studies.sweep.files import manifest_config
from flexwarp.studies.sweep.report import REPORT_FILES, influence

TINY = """
samples = 6
seed = 11
sampler = "lhs"
dt = 0.02
t_end = 0.2
chunk = 4

[base]
model = "FF"
elements = 1
drive_amplitude = 1.0
drive_duration = 0.4

[params]
d_outer = { dist = "uniform", low = 0.026, high = 0.036 }
wall = { dist = "uniform", low = 0.001, high = 0.002 }
payload = { dist = "choice", values = [0.0, 0.5, 1.0] }
E = { dist = "normal", mean = 68.9e9, std = 3e9, low = 60e9 }
joint_damping = { dist = "lognormal", median = 0.05, sigma = 0.5 }
"""


@pytest.fixture(scope="module")
def tiny_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def reference(tiny_path, tmp_path_factory, device):
    """The uninterrupted tiny sweep through the command line (report included)."""
    out = tmp_path_factory.mktemp("ref") / "out"
    assert cli_main(["sweep", str(tiny_path), "--out", str(out), "--quiet", "--device", device]) == 0
    return out


class Killed(Exception):
    pass


def _bytes(out, name="results.csv"):
    return (out / name).read_bytes()


# ---- metrics ----

def test_settling_time_interpolates_last_crossing():
    t = np.arange(6) * 0.1
    assert settling_time(t, np.array([0, 1.0, 0.5, 0.2, 0.05, 0.0]), 0.1) == pytest.approx(0.3 + 0.1 * 0.1 / 0.15)
    assert math.isnan(settling_time(t, np.array([0, 1.0, 0.5, 0.2, 0.05, 0.2]), 0.1))
    assert settling_time(t, np.zeros(6), 0.0) == 0.0


def test_rigid_arm_has_no_deflection(device):
    """RR: the tip equals the rigid tip built from the drive law and State.q[:, 0] (sign and frame check)."""
    cfg = SweepConfig.from_dict(dict(samples=2, seed=0, sampler="random", dt=0.02, t_end=0.4,
                                     base=dict(model="RR", drive_amplitude=1.0, drive_duration=0.4),
                                     params=dict(payload=dict(dist="uniform", low=0.0, high=1.0))))
    rows = simulate_chunk(cfg, [0, 1], sample_values(cfg), device=device)
    for r in rows:
        assert r["status"] == 0
        assert r["peak_deflection"] < 1e-8 and r["peak_tip_sag"] < 1e-12
        assert r["peak_torque"] > 1.0


def test_failed_instance_is_reported_not_fatal(tmp_path, device, capsys):
    cfg = tmp_path / "fail.toml"
    cfg.write_text('samples = 2\nseed = 0\nsampler = "random"\ndt = 0.02\nt_end = 0.1\nmax_iter = 2\n'
                   '[base]\nmodel = "FF"\nelements = 1\ndrive_amplitude = 1.0\ndrive_duration = 0.4\n'
                   '[params]\npayload = { dist = "uniform", low = 0.0, high = 1.0 }\n')
    out = tmp_path / "f"
    assert cli_main(["sweep", str(cfg), "--out", str(out), "--quiet", "--no-report", "--device", device]) == 3
    assert "2 instance(s) failed" in capsys.readouterr().err
    for r in read_rows(out / "results.csv"):
        assert r["status"] == 1 and r["status_name"] == "newton did not converge"
        assert r["fail_time"] == pytest.approx(0.02)
    res = run_sweep(cfg, tmp_path / "f2", quiet=True, report=False, devices=device)
    assert res.ok and res.failed_instances == [0, 1]  # the chunk ran; its instances failed


def test_joint_torque_sign_static(device):
    """The motor torque on the child about the joint z axis is -lam[5]: an arm along +x held against gravity -y."""
    m, r = 2.0, 1.0
    b = SceneBuilder(gravity=(0, -9.81, 0))
    n = b.add_body(m, [0.1, 0.1, 0.1], position=(r, 0, 0))
    b.add_joint("revolute", None, n, position=(0, 0, 0), axis=(0, 0, 1), drive=Drive.rest_to_rest(0.0, 1.0))
    model, state = b.finalize(device=device)
    solve_static(model, state)
    assert -state.lam.numpy()[0, 5] == pytest.approx(m * 9.81 * r, rel=1e-10)


def test_heterogeneous_chunk_gives_each_sample_its_result_alone(tiny_path, device):
    cfg = SweepConfig.load(tiny_path)
    v = sample_values(cfg)
    batch = simulate_chunk(cfg, [0, 1, 2, 3], v[:4], device=device)
    assert len({r["peak_deflection"] for r in batch}) == 4  # the instances really differ
    for i in (1, 3):
        alone = simulate_chunk(cfg, [i], v[i : i + 1], device=device)[0]
        for m in METRIC_NAMES:
            assert alone[m] == pytest.approx(batch[i][m], rel=1e-11, abs=1e-14, nan_ok=True), m


# ---- end to end, units, resume, failures ----

def test_tiny_sweep_end_to_end(reference, tiny_path, tmp_path, device, capsys):
    cols = load_results(reference)
    assert list(cols["sample"]) == list(range(6)) and list(cols["chunk"]) == [0, 0, 0, 0, 1, 1]
    assert np.all(cols["status"] == 0) and np.all(np.isnan(cols["fail_time"]))
    for m in ("peak_deflection", "rms_deviation", "peak_torque", "peak_tip_sag"):
        assert np.all(np.isfinite(cols[m])) and np.all(cols[m] > 0)
    np.testing.assert_allclose(cols["d_inner"], cols["d_outer"] - 2 * cols["wall"])
    assert np.all(cols["rms_deviation"] <= cols["peak_deflection"])
    for png in ("histograms.png", "scatter.png", "influence.png"):
        assert (reference / "report" / png).stat().st_size > 1000
    assert len(read_rows(reference / "report" / "influence.csv")) == 5
    assert not [p for p in reference.rglob("*") if atomic.TEMP_MARK in p.name]
    # same seed -> the same table, byte for byte
    again = tmp_path / "again"
    assert cli_main(["sweep", str(tiny_path), "--out", str(again), "--quiet", "--no-report", "--device", device]) == 0
    assert _bytes(again) == _bytes(reference) and _bytes(again, "samples.csv") == _bytes(reference, "samples.csv")
    # an existing sweep is never overwritten without --resume: bad input
    capsys.readouterr()
    assert cli_main(["sweep", str(tiny_path), "--out", str(again), "--quiet"]) == 2
    assert "pass --resume" in capsys.readouterr().err


def test_units_of_every_column(reference):
    """columns.json names every column of results.csv in order, with the declared units."""
    units = read_columns(reference)
    assert list(units) == list(load_results(reference))
    assert {m.name: m.unit for m in METRICS} == {"peak_deflection": "m", "rms_deviation": "m", "settling_time": "s",
                                                 "peak_torque": "N m", "peak_tip_sag": "m"}
    expected = dict(d_outer="m", wall="m", payload="kg", E="Pa", joint_damping="N m s/rad", d_inner="m",
                    link_mass="kg", fail_time="s", sample="-", status="-")
    expected.update({m.name: m.unit for m in METRICS})
    assert {k: units[k]["unit"] for k in expected} == expected
    assert all(u["meaning"] for u in units.values())
    man = json.loads((reference / "manifest.json").read_text())
    assert man["commit"] and man["chunk"] == 4


def test_report_axes_carry_units(reference, tiny_path, tmp_path, monkeypatch):
    figs = {}
    monkeypatch.setattr(atomic, "savefig", lambda fig, path, **kw: figs.setdefault(os.path.basename(path), fig))
    write_report(tmp_path, SweepConfig.load(tiny_path), read_rows(reference / "results.csv"))
    hist = [ax.get_xlabel() for ax in figs["histograms.png"].axes]
    assert hist == ["peak_deflection [m]", "rms_deviation [m]", "settling_time [s]", "peak_torque [N m]",
                    "peak_tip_sag [m]"]
    labels = {ax.get_xlabel() for ax in figs["scatter.png"].axes} | {ax.get_ylabel() for ax in figs["scatter.png"].axes}
    assert {"d_outer [m]", "wall [m]", "payload [kg]", "E [Pa]", "joint_damping [N m s/rad]",
            "peak_torque [N m]", "settling_time [s]"} <= labels


def test_resume_after_kill_recomputes_only_unfinished_chunks(reference, tiny_path, tmp_path, device):
    out = tmp_path / "killed"

    def kill_after_first(chunk, rows):
        raise Killed("simulated kill after the first chunk")

    with pytest.raises(Killed):
        run_sweep(tiny_path, out, quiet=True, report=False, on_chunk_done=kill_after_first, devices=device)
    assert (out / "chunks" / "chunk_00000.csv").exists()
    assert not (out / "chunks" / "chunk_00001.csv").exists() and not (out / "results.csv").exists()
    res = run_sweep(tiny_path, out, resume=True, quiet=True, report=False, devices=device)
    assert res.skipped_chunks == [0] and res.computed_chunks == [1]
    assert _bytes(out) == _bytes(reference)
    # a lost chunk file is recomputed; everything else is kept
    (out / "chunks" / "chunk_00001.csv").unlink()
    assert cli_main(["sweep", str(tiny_path), "--out", str(out), "--resume", "--quiet", "--no-report",
                     "--device", device]) == 0
    assert _bytes(out) == _bytes(reference)
    assert [r["sample"] for r in read_rows(out / "results.csv")] == list(range(6))
    with pytest.raises(InputError, match="config differs"):
        run_sweep(_other_seed_config(tiny_path, tmp_path), out, resume=True, quiet=True, devices=device)


def _other_seed_config(tiny_path, tmp_path):
    p = tmp_path / "other.toml"
    p.write_text(tiny_path.read_text().replace("seed = 11", "seed = 12"))
    return p


def test_ctrl_c_stops_cleanly_and_says_how_to_resume(tmp_path, device):
    """A real SIGINT after the first chunk: exit 130, no traceback, finished chunks and no temporary files kept,
    and the printed command resumes the sweep."""
    cfg = tmp_path / "long.toml"
    cfg.write_text('samples = 20\nseed = 3\nsampler = "random"\ndt = 0.02\nt_end = 1.0\nchunk = 1\n'
                   '[base]\nmodel = "FF"\nelements = 1\ndrive_amplitude = 1.0\ndrive_duration = 0.4\n'
                   '[params]\npayload = { dist = "uniform", low = 0.0, high = 1.0 }\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "flexwarp", "sweep", str(cfg), "--out", str(out), "--no-report", "--quiet",
           "--device", device]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not (out / "chunks" / "chunk_00000.csv").exists() and proc.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    done = sorted(p.name for p in (out / "chunks").iterdir())
    assert "chunk_00000.csv" in done and len(done) < 20 and not (out / "results.csv").exists()
    assert not [p for p in out.rglob("*") if atomic.TEMP_MARK in p.name]
    hint = err.strip().splitlines()[-1]
    resume = f"flexwarp sweep {cfg} --out {out} --resume --device {device} --no-report --quiet"
    assert hint.endswith("continue with: " + resume), hint
    assert cli_main(resume.split()[1:]) == 0
    rows = read_rows(out / "results.csv")
    assert [r["sample"] for r in rows] == list(range(20)) and all(r["status"] == 0 for r in rows)


def test_local_workers_retry_and_report_failed_chunks(reference, tiny_path, tmp_path, device):
    attempts = []

    def flaky(chunk, attempt):
        attempts.append((chunk, attempt))
        if chunk == 1 and attempt == 0:
            raise RuntimeError("injected failure")

    # two workers over a list of devices, chunk 1 fails once and is retried
    res = run_sweep(tiny_path, tmp_path / "two", devices=[device, device], quiet=True, report=False,
                    fault_hook=flaky)
    assert res.ok and list(res.retried) == [1] and "injected failure" in res.retried[1][0]
    assert sorted(attempts) == [(0, 0), (1, 0), (1, 1)]
    assert _bytes(tmp_path / "two") == _bytes(reference)

    def broken(chunk, attempt):
        if chunk == 0:
            raise RuntimeError("chunk 0 is broken")

    out = tmp_path / "broken"
    res = run_sweep(tiny_path, out, quiet=True, report=False, retries=1, fault_hook=broken, devices=device)
    assert list(res.failed) == [0] and len(res.failed[0]) == 2  # first try + one retry, both reported
    rows = read_rows(out / "results.csv")
    assert [r["sample"] for r in rows] == list(range(6))  # never dropped: status -1 rows
    assert [r["status"] for r in rows] == [-1] * 4 + [0, 0] and "chunk 0 is broken" in rows[0]["status_name"]
    assert (out / "failures.json").exists()
    res = run_sweep(tiny_path, out, resume=True, quiet=True, report=False, devices=device)
    assert res.ok and res.computed_chunks == [0]
    assert _bytes(out) == _bytes(reference) and not (out / "failures.json").exists()


def test_ray_backend(reference, tiny_path, tmp_path):
    ray = pytest.importorskip("ray")
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the hook runs in Ray worker processes
    marker = tmp_path / "failed_once"

    def fail_once(chunk, attempt):
        if chunk == 1 and not marker.exists():
            marker.touch()
            raise RuntimeError("injected ray failure")

    res = run_sweep(tiny_path, tmp_path / "ray", backend="ray", quiet=True, report=False, ray_num_cpus=2,
                    fault_hook=fail_once)
    assert res.ok and list(res.retried) == [1] and "injected ray failure" in res.retried[1][0]
    assert _bytes(tmp_path / "ray") == _bytes(reference)
    assert not ray.is_initialized()


def test_ray_missing_gives_clear_error(monkeypatch, tiny_path, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(InputError, match="needs the ray package"):
        run_sweep(tiny_path, tmp_path / "noray", backend="ray", quiet=True, report=False)
    assert not (tmp_path / "noray").exists()  # checked before anything is written


# ---- the report rebuilt from a folder (flexwarp plot DIR) ----

def _copy_without_report(reference, tmp_path, name="copy"):
    out = tmp_path / name
    shutil.copytree(reference, out)
    shutil.rmtree(out / "report")
    return out


def test_plot_rebuilds_the_report_of_a_sweep_folder(reference, tmp_path, capsys):
    out = _copy_without_report(reference, tmp_path)
    results = _bytes(out)
    capsys.readouterr()
    assert cli_main(["plot", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("sweep: 6 samples, 6 ok, 0 solver failures, 0 in failed chunks\n")
    assert printed.rstrip().endswith(f"wrote {out / 'report'}/ ({', '.join(REPORT_FILES)}) from results.csv")
    for name in REPORT_FILES:  # the same files the sweep wrote itself (same process: the same PNG bytes too)
        assert (out / "report" / name).read_bytes() == (reference / "report" / name).read_bytes(), name
    assert _bytes(out) == results and not [p for p in out.rglob("*") if atomic.TEMP_MARK in p.name]
    # --out: another folder for the report
    elsewhere = tmp_path / "elsewhere" / "rep"
    assert cli_main(["plot", str(out), "--out", str(elsewhere)]) == 0
    assert sorted(p.name for p in elsewhere.iterdir()) == sorted(REPORT_FILES)
    assert _bytes(elsewhere, "influence.csv") == _bytes(reference / "report", "influence.csv")


def test_plot_reports_an_interrupted_sweep_from_its_chunks(reference, tiny_path, tmp_path, capsys):
    """No results.csv: the finished chunk files are the rows; the unfinished chunk's samples count as not run."""
    out = _copy_without_report(reference, tmp_path)
    (out / "results.csv").unlink()
    (out / "chunks" / "chunk_00001.csv").unlink()
    capsys.readouterr()
    assert cli_main(["plot", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("sweep: 6 samples, 4 ok, 0 solver failures, 2 in failed chunks\n")
    assert "from chunks/ (1 of 2 chunks finished, no results.csv)" in printed
    assert not (out / "results.csv").exists()  # plot writes the report only
    expected = influence(read_rows(reference / "results.csv")[:4], SweepConfig.load(tiny_path).param_names)
    got = {r["param"]: r for r in read_rows(out / "report" / "influence.csv")}
    assert list(got) == list(expected)
    for p, rho in expected.items():
        for m in METRIC_NAMES:
            assert got[p][m] == pytest.approx(rho[m], nan_ok=True), (p, m)


@pytest.mark.parametrize("config", [
    TINY,
    dict(samples=5, seed=2, sampler="sobol", t_end=0.5, static_init=True, settle_about="final", max_iter=9,
         base=dict(material=dict(E=7e10, nu=0.3, rho=2700.0), gravity=[0.0, -9.81, 1.0], elements=3),
         params=dict(joint_damping=dict(dist="lognormal", mu=-3.0, sigma=0.4, low=0.013, high=0.2),
                     payload=dict(dist="normal", mean=0.5, std=0.2, high=1.1),
                     length=dict(dist="choice", values=[0.5, 1], weights=[1, 3]))),
    dict(sampler="grid", base=dict(model="RF"),
         params=dict(d_outer=dict(dist="uniform", low=0.02, high=0.03, num=3),
                     payload=dict(dist="choice", values=[0.0, 0.5]))),
])
def test_manifest_config_is_the_config_the_sweep_ran(config, tmp_path):
    """The canonical form of manifest.json read back gives the same config (the same fingerprint)."""
    if isinstance(config, str):
        (tmp_path / "c.toml").write_text(config)
        cfg = SweepConfig.load(tmp_path / "c.toml")
    else:
        cfg = SweepConfig.from_dict(config)
    again = manifest_config(tmp_path, json.loads(json.dumps(dict(version=1, chunk=4, config=cfg.canonical()))))
    assert again.fingerprint() == cfg.fingerprint() and again.canonical() == cfg.canonical()


def _damaged(out, reference):
    yield "manifest.json' does not exist: ", lambda: None
    yield "is a manifest of another format (version 2, expected 1)", lambda: (out / "manifest.json").write_text(
        json.dumps(dict(version=2)))
    yield "is not a readable sweep manifest", lambda: (out / "manifest.json").write_text("{not json")
    man = json.loads((reference / "manifest.json").read_text())
    man["config"]["params"]["E"] = ["normal", 3]
    yield "is damaged: 'config.params'", lambda: (out / "manifest.json").write_text(json.dumps(man))
    man = json.loads((reference / "manifest.json").read_text())
    man["config"]["sampler"] = "lsh"
    yield "manifest.json", lambda: (out / "manifest.json").write_text(json.dumps(man))


def test_plot_of_a_folder_that_is_no_sweep_is_one_line(reference, tmp_path, capsys):
    out = tmp_path / "folder"
    out.mkdir()
    for expect, damage in _damaged(out, reference):
        damage()
        capsys.readouterr()
        assert cli_main(["plot", str(out)]) == 2, expect
        err = capsys.readouterr().err
        assert expect in err and str(out / "manifest.json") in err and err.count("\n") == 1, err
    assert not (out / "report").exists()  # nothing written before the folder was read


@pytest.mark.parametrize("extra,expect", [
    (["--out", "{out}/../rep.png"], "is a file name; for a sweep folder expected a folder"),
    (["--out", "{out}"], "is the sweep folder or its chunks/"),
    (["--out", "{out}/results.csv"], "is a file; for a sweep folder expected a folder"),
    (["--animate", "{out}/a.gif"], "--animate: "),
    (["--usd", "{out}/a.usda"], "--usd: "),
])
def test_plot_refuses_unsensible_options_for_a_sweep_folder(reference, tmp_path, capsys, extra, expect):
    out = _copy_without_report(reference, tmp_path)
    capsys.readouterr()
    assert cli_main(["plot", str(out)] + [a.format(out=out) for a in extra]) == 2
    err = capsys.readouterr().err
    assert expect in err and err.count("\n") == 1, err
    assert not (out / "report").exists() and not (tmp_path / "rep.png").exists()


def test_results_of_another_config_are_refused(reference, tmp_path, capsys):
    out = _copy_without_report(reference, tmp_path)
    rows = (out / "results.csv").read_text().splitlines()
    (out / "results.csv").write_text("\n".join([rows[0].replace("payload", "mass")] + rows[1:]) + "\n")
    assert cli_main(["plot", str(out)]) == 2
    err = capsys.readouterr().err
    assert "results.csv' does not match its manifest.json" in err and err.count("\n") == 1
