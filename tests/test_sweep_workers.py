"""The process backend of sweeps (`flexwarp sweep --workers N`): results byte-identical to the one-worker run,
retries of a chunk that raised and of one whose worker process died, resume after a kill, Ctrl-C, option errors.
Throughput: bench/bench_sweep_workers.py (never asserted here)."""
import functools
import os
import signal
import subprocess
import sys
import time

import pytest

from flexwarp.cli import main as cli_main
from flexwarp.errors import InputError
from flexwarp.io import atomic
from flexwarp.studies.sweep import run_sweep

TINY = """
samples = 6
seed = 11
sampler = "lhs"
dt = 0.02
t_end = 0.2
chunk = 2

[base]
model = "FF"
elements = 1
drive_amplitude = 1.0
drive_duration = 0.4

[params]
wall = { dist = "uniform", low = 0.001, high = 0.002 }
payload = { dist = "choice", values = [0.0, 0.5, 1.0] }
"""


def flaky(marker, chunk, attempt):
    """Fault hook (module-level, so that it pickles into the worker processes): chunk 1 raises on its first
    attempt; the first chunk a worker process gets kills that process (exit code 7); the in-process worker (worker
    0) holds chunks >= 2 until that happened, so that a process takes a chunk."""
    import multiprocessing

    child = multiprocessing.parent_process() is not None
    if chunk == 1 and attempt == 0:
        raise RuntimeError("injected failure")
    if child and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(7)
    t0 = time.monotonic()
    while not child and chunk >= 2 and not os.path.exists(marker) and time.monotonic() - t0 < 120:
        time.sleep(0.01)


class Killed(Exception):
    pass


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def reference(tiny, tmp_path_factory):
    """The one-worker (in-process) run."""
    out = tmp_path_factory.mktemp("ref") / "out"
    assert run_sweep(tiny, out, quiet=True, report=False, devices="cpu").ok
    return (out / "results.csv").read_bytes()


def test_workers_equal_one_worker_and_retry_raised_and_crashed_chunks(tiny, reference, tmp_path):
    marker = tmp_path / "crashed"
    res = run_sweep(tiny, tmp_path / "w2", quiet=True, report=False, devices="cpu", workers=2,
                    fault_hook=functools.partial(flaky, str(marker)))
    assert res.ok and sorted(res.computed_chunks) == [0, 1, 2] and marker.exists()
    assert "injected failure" in res.retried[1][0]
    crashed = [c for c, errs in res.retried.items() if any("worker process exited with code 7" in e for e in errs)]
    assert len(crashed) == 1
    assert (tmp_path / "w2" / "results.csv").read_bytes() == reference


def test_kill_then_resume_with_workers(tiny, reference, tmp_path):
    out = tmp_path / "killed"

    def kill_after_first(chunk, rows):
        raise Killed()

    with pytest.raises(Killed):
        run_sweep(tiny, out, quiet=True, report=False, devices="cpu", workers=2, on_chunk_done=kill_after_first)
    done = sorted(p.name for p in (out / "chunks").iterdir())
    assert len(done) == 1 and not (out / "results.csv").exists()
    assert not [p for p in out.rglob("*") if atomic.TEMP_MARK in p.name]
    assert cli_main(["sweep", str(tiny), "--out", str(out), "--resume", "--quiet", "--no-report", "--device", "cpu",
                     "--workers", "2"]) == 0
    assert (out / "results.csv").read_bytes() == reference


def test_ctrl_c_stops_the_workers_and_keeps_finished_chunks(tmp_path):
    cfg = tmp_path / "long.toml"
    cfg.write_text('samples = 40\nseed = 3\nsampler = "random"\ndt = 0.02\nt_end = 1.0\nchunk = 1\n'
                   '[base]\nmodel = "FF"\nelements = 1\ndrive_amplitude = 1.0\ndrive_duration = 0.4\n'
                   '[params]\npayload = { dist = "uniform", low = 0.0, high = 1.0 }\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "flexwarp", "sweep", str(cfg), "--out", str(out), "--no-report", "--quiet",
           "--device", "cpu", "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not (out / "chunks" / "chunk_00000.csv").exists() and proc.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].endswith("--resume --device cpu --workers 2 --no-report --quiet")
    done = sorted(p.name for p in (out / "chunks").iterdir())
    assert done and len(done) < 40 and not (out / "results.csv").exists()
    assert not [p for p in out.rglob("*") if atomic.TEMP_MARK in p.name]


def test_workers_option_errors(tiny, tmp_path, capsys):
    with pytest.raises(InputError, match="--workers: expected an integer >= 0"):
        run_sweep(tiny, tmp_path / "a", workers=-1)
    with pytest.raises(InputError, match="local backend"):
        run_sweep(tiny, tmp_path / "b", workers=2, backend="ray")
    assert cli_main(["sweep", str(tiny), "--out", str(tmp_path / "c"), "--workers", "-2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers" in err[0]


def test_advise_reference_checks_in_worker_processes_equal_serial(tmp_path):
    """check_reference(workers=2) runs the reference and its two convergence runs at once in processes: the same
    errors as the serial runs, and the reference trajectory it caches equals the serial one."""
    from flexwarp.studies.advise import Cache, Candidate, check_reference
    from flexwarp.studies.advise_runs import reference_trajectory

    ref = Candidate("FF", 2, 0.01, 0.5, "lumped")
    serial, par = Cache(str(tmp_path / "s" / "advise.json")), Cache(str(tmp_path / "p" / "advise.json"))
    a = check_reference(ref, 0.2, serial, device="cpu")
    b = check_reference(ref, 0.2, par, device="cpu", workers=2)
    assert a == b and set(a) == {"time", "space"} and a["time"]["errors"]["tip"] > 0
    ta, tb = reference_trajectory(ref, 0.2, serial), reference_trajectory(ref, 0.2, par)
    assert (ta.tip == tb.tip).all() and (ta.t == tb.t).all()
    assert all(e.get("concurrent_runs") == 3 for e in par.data["runs"].values())
