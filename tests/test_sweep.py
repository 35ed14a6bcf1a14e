"""Monte-Carlo design sweeps (flexwarp.sweep, issue 6): samplers, metrics, chunked heterogeneous batches,
atomic chunk files and resume, retries and failure reporting, the local multi-worker and Ray backends, CLI."""
import math
import sys

import numpy as np
import pytest

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.errors import InputError
from flexwarp.solver import solve_static
from flexwarp.sweep import (METRICS, Distribution, SweepConfig, load_results, main, read_rows, run_sweep,
                            settling_time, simulate_chunk, unit_samples)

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
def reference(tiny_path, tmp_path_factory):
    """The uninterrupted tiny sweep through the command line (report included)."""
    out = tmp_path_factory.mktemp("ref") / "out"
    assert main(["sweep", str(tiny_path), "--out", str(out), "--quiet"]) == 0
    return out


class Killed(Exception):
    pass


def _bytes(out, name="results.csv"):
    return (out / name).read_bytes()


# ---- sampling ----

def _cfg(**kw):
    d = dict(samples=16, seed=3, sampler="lhs", base=dict(model="FF", elements=1),
             params=dict(d_outer=dict(dist="uniform", low=0.02, high=0.04),
                         payload=dict(dist="choice", values=[0.0, 0.5, 2.0], weights=[1, 1, 2]),
                         E=dict(dist="normal", mean=70e9, std=5e9, low=65e9, high=72e9),
                         joint_damping=dict(dist="lognormal", median=0.1, sigma=0.4)))
    d.update(kw)
    return SweepConfig.from_dict(d)


@pytest.mark.parametrize("sampler", ["random", "lhs", "sobol"])
def test_sampling_is_reproducible_and_within_bounds(sampler):
    a = _cfg(sampler=sampler).sample_values()
    b = _cfg(sampler=sampler).sample_values()
    c = _cfg(sampler=sampler, seed=4).sample_values()
    assert a.shape == (16, 4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all((a[:, 0] >= 0.02) & (a[:, 0] < 0.04))
    assert set(a[:, 1]) <= {0.0, 0.5, 2.0}
    assert np.all((a[:, 2] >= 65e9) & (a[:, 2] <= 72e9))
    assert np.all(a[:, 3] > 0)


def test_lhs_and_sobol_shapes_and_stratification():
    n, d = 32, 3
    u = unit_samples("lhs", n, d, seed=5)
    assert u.shape == (n, d) and np.all((u >= 0) & (u < 1))
    for j in range(d):  # one point per stratum in every dimension
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))
    s = unit_samples("sobol", n, d, seed=5)
    assert s.shape == (n, d) and np.all((s >= 0) & (s < 1))
    for j in range(d):  # a scrambled Sobol' net of 2^5 points is stratified too
        assert sorted(np.floor(s[:, j] * n).astype(int)) == list(range(n))
    np.testing.assert_array_equal(s, unit_samples("sobol", n, d, seed=5))


def test_distribution_transforms():
    u = (np.arange(2000) + 0.5) / 2000
    x = Distribution.parse("E", dict(dist="normal", mean=2.0, std=0.5)).ppf(u)
    assert abs(x.mean() - 2.0) < 1e-3 and abs(x.std() - 0.5) < 0.01
    y = Distribution.parse("payload", dict(dist="lognormal", median=0.3, sigma=0.2)).ppf(u)
    assert abs(np.median(y) - 0.3) < 1e-3 and y.min() > 0
    z = Distribution.parse("payload", dict(dist="choice", values=[1, 2], weights=[3, 1])).ppf(u)
    assert abs((z == 1).mean() - 0.75) < 1e-3
    g = SweepConfig.from_dict(dict(sampler="grid", base={}, params=dict(
        d_outer=dict(dist="uniform", low=0.02, high=0.03, num=3), payload=dict(dist="choice", values=[0.0, 1.0]))))
    assert g.samples == 6 and g.sample_values().shape == (6, 2)


def test_invalid_samples_and_config_are_rejected_with_clear_errors(tmp_path):
    cfg = SweepConfig.from_dict(dict(samples=8, seed=0, sampler="random", base=dict(d_inner=0.03),
                                     params=dict(d_outer=dict(dist="uniform", low=0.025, high=0.035))))
    with pytest.raises(InputError, match=r"d_inner >= d_outer: ids \["):
        run_sweep(cfg, tmp_path / "bad", quiet=True)
    assert not (tmp_path / "bad" / "manifest.json").exists()  # nothing was started
    with pytest.raises(InputError, match="not a sampleable field"):
        SweepConfig.from_dict(dict(samples=2, params=dict(model=dict(dist="choice", values=[1]))))
    with pytest.raises(InputError, match="exclusive"):
        SweepConfig.from_dict(dict(samples=2, base=dict(wall=0.001), params=dict(d_inner=dict(dist="uniform", low=0, high=0.01))))
    with pytest.raises(InputError, match="unknown key"):
        SweepConfig.from_dict(dict(samples=2, tend=1.0))
    bad = tmp_path / "bad.toml"
    bad.write_text("samples = 2\n[params]\nd_outer = { dist = 'beta' }\n")
    assert main([str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 1


# ---- metrics ----

def test_settling_time_interpolates_last_crossing():
    t = np.arange(6) * 0.1
    assert settling_time(t, np.array([0, 1.0, 0.5, 0.2, 0.05, 0.0]), 0.1) == pytest.approx(0.3 + 0.1 * 0.1 / 0.15)
    assert math.isnan(settling_time(t, np.array([0, 1.0, 0.5, 0.2, 0.05, 0.2]), 0.1))
    assert settling_time(t, np.zeros(6), 0.0) == 0.0


def test_rigid_arm_has_no_deflection():
    """RR: the tip equals the rigid tip built from the drive angle and State.q[:, 0] (sign and frame check)."""
    cfg = SweepConfig.from_dict(dict(samples=2, seed=0, sampler="random", dt=0.02, t_end=0.4,
                                     base=dict(model="RR", drive_amplitude=1.0, drive_duration=0.4),
                                     params=dict(payload=dict(dist="uniform", low=0.0, high=1.0))))
    rows = simulate_chunk(cfg, [0, 1], cfg.sample_values())
    for r in rows:
        assert r["status"] == 0
        assert r["peak_deflection"] < 1e-8 and r["peak_tip_sag"] < 1e-12
        assert r["peak_torque"] > 1.0


def test_failed_instance_is_reported_not_fatal(tmp_path):
    cfg = dict(samples=2, seed=0, sampler="random", dt=0.02, t_end=0.1, max_iter=2,
               base=dict(model="FF", elements=1, drive_amplitude=1.0, drive_duration=0.4),
               params=dict(payload=dict(dist="uniform", low=0.0, high=1.0)))
    res = run_sweep(cfg, tmp_path / "f", quiet=True, report=False)
    assert res.ok  # the chunk ran; its instances failed
    for r in read_rows(tmp_path / "f" / "results.csv"):
        assert r["status"] == 1 and r["status_name"] == "newton did not converge"
        assert r["fail_time"] == pytest.approx(0.02)


def test_joint_torque_sign_static():
    """The motor torque on the child about the joint z axis is -lam[5]: an arm along +x held against gravity -y."""
    m, r = 2.0, 1.0
    b = SceneBuilder(gravity=(0, -9.81, 0))
    n = b.add_body(m, [0.1, 0.1, 0.1], position=(r, 0, 0))
    b.add_joint("revolute", None, n, position=(0, 0, 0), axis=(0, 0, 1), drive=Drive.rest_to_rest(0.0, 1.0))
    model, state = b.finalize()
    solve_static(model, state)
    assert -state.lam.numpy()[0, 5] == pytest.approx(m * 9.81 * r, rel=1e-10)


def test_heterogeneous_chunk_gives_each_sample_its_result_alone(tiny_path):
    cfg = SweepConfig.load(tiny_path)
    v = cfg.sample_values()
    batch = simulate_chunk(cfg, [0, 1, 2, 3], v[:4])
    assert len({r["peak_deflection"] for r in batch}) == 4  # the instances really differ
    for i in (1, 3):
        alone = simulate_chunk(cfg, [i], v[i : i + 1])[0]
        for m in METRICS:
            assert alone[m] == pytest.approx(batch[i][m], rel=1e-11, abs=1e-14, nan_ok=True), m


# ---- end to end, resume, failures ----

def test_tiny_sweep_end_to_end(reference, tiny_path, tmp_path):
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
    # same seed -> the same table, byte for byte
    again = tmp_path / "again"
    assert main([str(tiny_path), "--out", str(again), "--quiet", "--no-report"]) == 0
    assert _bytes(again) == _bytes(reference) and _bytes(again, "samples.csv") == _bytes(reference, "samples.csv")
    # an existing sweep is never overwritten without --resume
    assert main([str(tiny_path), "--out", str(again), "--quiet"]) == 1


def test_resume_after_kill_recomputes_only_unfinished_chunks(reference, tiny_path, tmp_path):
    out = tmp_path / "killed"

    def kill_after_first(chunk, rows):
        raise Killed("simulated kill after the first chunk")

    with pytest.raises(Killed):
        run_sweep(tiny_path, out, quiet=True, report=False, on_chunk_done=kill_after_first)
    assert (out / "chunks" / "chunk_00000.csv").exists()
    assert not (out / "chunks" / "chunk_00001.csv").exists() and not (out / "results.csv").exists()
    res = run_sweep(tiny_path, out, resume=True, quiet=True, report=False)
    assert res.skipped_chunks == [0] and res.computed_chunks == [1]
    assert _bytes(out) == _bytes(reference)
    # a lost chunk file is recomputed; everything else is kept
    (out / "chunks" / "chunk_00001.csv").unlink()
    assert main([str(tiny_path), "--out", str(out), "--resume", "--quiet", "--no-report"]) == 0
    assert _bytes(out) == _bytes(reference)
    assert [r["sample"] for r in read_rows(out / "results.csv")] == list(range(6))
    with pytest.raises(InputError, match="config differs"):
        run_sweep(_other_seed_config(tiny_path, tmp_path), out, resume=True, quiet=True)


def _other_seed_config(tiny_path, tmp_path):
    p = tmp_path / "other.toml"
    p.write_text(tiny_path.read_text().replace("seed = 11", "seed = 12"))
    return p


def test_local_workers_retry_and_report_failed_chunks(reference, tiny_path, tmp_path):
    attempts = []

    def flaky(chunk, attempt):
        attempts.append((chunk, attempt))
        if chunk == 1 and attempt == 0:
            raise RuntimeError("injected failure")

    # two workers over a list of (CPU) devices, chunk 1 fails once and is retried
    res = run_sweep(tiny_path, tmp_path / "two", devices=["cpu", "cpu"], quiet=True, report=False, fault_hook=flaky)
    assert res.ok and list(res.retried) == [1] and "injected failure" in res.retried[1][0]
    assert sorted(attempts) == [(0, 0), (1, 0), (1, 1)]
    assert _bytes(tmp_path / "two") == _bytes(reference)

    def broken(chunk, attempt):
        if chunk == 0:
            raise RuntimeError("chunk 0 is broken")

    out = tmp_path / "broken"
    res = run_sweep(tiny_path, out, quiet=True, report=False, retries=1, fault_hook=broken)
    assert list(res.failed) == [0] and len(res.failed[0]) == 2  # first try + one retry, both reported
    rows = read_rows(out / "results.csv")
    assert [r["sample"] for r in rows] == list(range(6))  # never dropped: status -1 rows
    assert [r["status"] for r in rows] == [-1] * 4 + [0, 0] and "chunk 0 is broken" in rows[0]["status_name"]
    assert (out / "failures.json").exists()
    res = run_sweep(tiny_path, out, resume=True, quiet=True, report=False)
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
