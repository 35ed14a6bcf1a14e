"""Sweep configs (flexwarp.studies.sweep): the declared fields, located one-line errors, samplers and
distributions, sample checks, the fingerprint, and docs/sweep_format.md generated from the declarations."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from flexwarp.cli import main as cli_main
from flexwarp.errors import InputError
from flexwarp.io.common_fields import SEED, T_END
from flexwarp.io.schema import REQUIRED
from flexwarp.solver import SOLVER_FIELDS
from flexwarp.studies.sweep import Distribution, SweepConfig, run_sweep, sample_values, unit_samples
from flexwarp.studies.sweep.docs import DOC_PATH, sweep_format_markdown
from flexwarp.studies.sweep.fields import TOP


def _cfg(**kw):
    d = dict(samples=16, seed=3, sampler="lhs", base=dict(model="FF", elements=1),
             params=dict(d_outer=dict(dist="uniform", low=0.02, high=0.04),
                         payload=dict(dist="choice", values=[0.0, 0.5, 2.0], weights=[1, 1, 2]),
                         E=dict(dist="normal", mean=70e9, std=5e9, low=65e9, high=72e9),
                         joint_damping=dict(dist="lognormal", median=0.1, sigma=0.4)))
    d.update(kw)
    return SweepConfig.from_dict(d)


def _error(tmp_path, text) -> str:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        SweepConfig.load(p)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


# ---- the declarations ----

def test_solver_and_shared_fields_are_reused_not_redeclared():
    solver = {f.name: f for f in SOLVER_FIELDS}
    assert dataclasses.replace(TOP["dt"], default=REQUIRED) == solver["dt"]  # only the sweep's default differs
    assert TOP["rho_inf"] == solver["rho_inf"] and TOP["max_iter"] == solver["max_iter"]
    assert dataclasses.replace(TOP["t_end"], default=REQUIRED) == T_END and TOP["seed"] == SEED


def test_docs_are_generated_from_the_declarations():
    """docs/sweep_format.md is the generator's output (rerun `python -m flexwarp.studies.sweep.docs`)."""
    assert DOC_PATH == Path(__file__).resolve().parents[1] / "docs" / "sweep_format.md"
    text = sweep_format_markdown()
    assert DOC_PATH.read_text() == text, "docs/sweep_format.md is stale: run python -m flexwarp.studies.sweep.docs"
    for key in [f.name for f in TOP.fields] + ["d_outer", "joint_damping", "peak_tip_sag", "median", "weights"]:
        assert f"| `{key}` |" in text, key
    assert "| `peak_torque` | N m |" in text and "| `joint_damping` | number | N m s/rad |" in text


# ---- located errors ----

def test_config_errors_name_file_line_field_and_value(tmp_path):
    head = "samples = 4\n"
    msg = _error(tmp_path, head + "tend = 1.0\n")
    assert msg.startswith(f"{tmp_path / 'bad.toml'}:2: ") and "unknown key 'tend'" in msg and "'t_end'" in msg
    msg = _error(tmp_path, head + "dt = -0.01\n")
    assert ":2: dt: expected a positive number [s], got -0.01" in msg
    msg = _error(tmp_path, head + "[base]\nmodel = 'XF'\n")
    assert ":3: base.model: expected one of ['RR', 'RF', 'FR', 'FF'], got 'XF'" in msg
    msg = _error(tmp_path, head + "[base]\nE = -5.0\n")
    assert ":3: base.E: expected a positive number [Pa], got -5.0" in msg
    msg = _error(tmp_path, head + "[params]\nd_outer = { dist = 'beta' }\n")
    assert ":3: params.d_outer.dist: expected one of" in msg and "'beta'" in msg
    msg = _error(tmp_path, head + "[params]\nd_outer = { dist = 'uniform', low = 0.02 }\n")
    assert ":3: params.d_outer: missing required key 'high'" in msg
    msg = _error(tmp_path, head + "[params]\nE = { dist = 'normal', mean = 7e10, std = 0.0 }\n")
    assert ":3: params.E.std: expected a positive number, got 0.0" in msg
    msg = _error(tmp_path, head + "[params]\nd_outr = { dist = 'uniform', low = 0.02, high = 0.04 }\n")
    assert "params.d_outr: unknown key 'd_outr' (did you mean 'd_outer'?)" in msg
    msg = _error(tmp_path, head + "[params]\nmodel = { dist = 'choice', values = [1] }\n")
    assert "params.model: not a sampleable field" in msg
    msg = _error(tmp_path, "sampler = 'grid'\n[params]\nE = { dist = 'normal', mean = 7e10, std = 1e9 }\n")
    assert ":3: params.E: sampler 'grid' needs dist 'choice' or 'uniform' with 'num'" in msg
    assert "missing required key 'samples'" in _error(tmp_path, "seed = 1\n")
    assert "not valid TOML" in _error(tmp_path, "samples = \n")


def test_exclusive_and_duplicate_fields_are_rejected():
    with pytest.raises(InputError, match="exclusive"):
        SweepConfig.from_dict(dict(samples=2, base=dict(wall=0.001),
                                   params=dict(d_inner=dict(dist="uniform", low=0, high=0.01))))
    with pytest.raises(InputError, match="exclusive"):
        SweepConfig.from_dict(dict(samples=2, base=dict(length=1.0, length2=2.0)))
    with pytest.raises(InputError, match="both fixed in \\[base\\] and sampled"):
        SweepConfig.from_dict(dict(samples=2, base=dict(payload=1.0),
                                   params=dict(payload=dict(dist="uniform", low=0, high=1))))
    with pytest.raises(InputError, match="shorter than one step"):
        SweepConfig.from_dict(dict(samples=2, dt=0.1, t_end=0.01))
    with pytest.raises(InputError, match="lognormal needs one of 'mu'"):
        Distribution.parse("payload", dict(dist="lognormal", mu=0.0, median=1.0, sigma=0.1))
    with pytest.raises(InputError, match="weights"):
        Distribution.parse("payload", dict(dist="choice", values=[1.0, 2.0], weights=[1.0]))


def test_bad_input_exits_2_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("samples = 2\n[params]\nd_outer = { dist = 'beta' }\n")
    assert cli_main(["sweep", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flexwarp sweep: error: ") and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    good = tmp_path / "good.toml"
    good.write_text("samples = 2\n")
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli_main(["sweep", str(good), "--out", str(blocker / "o"), "--quiet"]) == 2  # checked before the run
    assert "--out" in capsys.readouterr().err
    assert cli_main(["sweep", str(good), "--out", str(tmp_path / "o"), "--chunk", "0"]) == 2
    assert "--chunk: expected an integer in 1..16777216, got 0" in capsys.readouterr().err
    assert cli_main(["sweep", str(good), "--out", str(tmp_path / "o"), "--device", "nodevice"]) == 2
    assert not (tmp_path / "o").exists()


def test_fingerprint_of_an_unchanged_config_is_unchanged():
    """The canonical config (what --resume compares) is the one sweeps were started with before the split."""
    cfg = SweepConfig.from_dict(dict(
        samples=64, seed=1, sampler="lhs", dt=0.01, t_end=1.0, rho_inf=0.5, chunk=32,
        base=dict(model="FF", elements=2, wall=0.0015),
        params=dict(d_outer=dict(dist="uniform", low=0.02, high=0.04),
                    E=dict(dist="normal", mean=68.9e9, std=2e9, low=60e9),
                    payload=dict(dist="lognormal", median=0.5, sigma=0.3),
                    joint_damping=dict(dist="choice", values=[0.0, 0.05], weights=[3, 1]))))
    assert cfg.fingerprint() == "ae9505856831a92d7cf3bdbcf49c964b1e71c2ff4faadf582ccae55126bf83b1"


# ---- sampling ----

@pytest.mark.parametrize("sampler", ["random", "lhs", "sobol"])
def test_sampling_is_reproducible_and_within_bounds(sampler):
    a = sample_values(_cfg(sampler=sampler))
    b = sample_values(_cfg(sampler=sampler))
    c = sample_values(_cfg(sampler=sampler, seed=4))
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
    assert g.samples == 6 and sample_values(g).shape == (6, 2)
    with pytest.raises(InputError, match="does not match the grid size 6"):
        SweepConfig.from_dict(dict(sampler="grid", samples=5, params=dict(
            d_outer=dict(dist="uniform", low=0.02, high=0.03, num=3), payload=dict(dist="choice", values=[0, 1]))))
    with pytest.raises(InputError, match="more than"):
        SweepConfig.from_dict(dict(sampler="grid", params=dict(
            d_outer=dict(dist="uniform", low=0.02, high=0.03, num=2**13),
            payload=dict(dist="uniform", low=0.0, high=1.0, num=2**13))))


def test_invalid_samples_are_rejected_before_anything_runs(tmp_path):
    cfg = SweepConfig.from_dict(dict(samples=8, seed=0, sampler="random", base=dict(d_inner=0.03),
                                     params=dict(d_outer=dict(dist="uniform", low=0.025, high=0.035))))
    with pytest.raises(InputError, match=r"d_inner >= d_outer: ids \["):
        run_sweep(cfg, tmp_path / "bad", quiet=True, devices="cpu")
    assert not (tmp_path / "bad" / "manifest.json").exists()  # nothing was started
    # the declared bounds of every field are the sample checks: nu in (-1, 0.5), payload >= 0
    cfg = SweepConfig.from_dict(dict(samples=16, seed=0, sampler="random", params=dict(
        nu=dict(dist="uniform", low=0.3, high=0.7), payload=dict(dist="normal", mean=0.0, std=1.0))))
    with pytest.raises(InputError) as e:
        run_sweep(cfg, tmp_path / "bad2", quiet=True, devices="cpu")
    values = sample_values(cfg)
    n_nu, n_pay = int((values[:, 0] >= 0.5).sum()), int((values[:, 1] < 0).sum())
    assert n_nu > 0 and n_pay > 0
    assert f"{n_pay} sample(s) with payload < 0" in str(e.value)
    assert f"{n_nu} sample(s) with nu outside (-1, 0.5)" in str(e.value)


@pytest.mark.parametrize("spec", [
    dict(dist="uniform", low=1.0, high=2.0), dict(dist="uniform", low=0.0, high=1.0, num=3),
    dict(dist="normal", mean=1.0, std=0.1, low=0.5), dict(dist="lognormal", median=0.5, sigma=0.3, high=3.0),
    dict(dist="choice", values=[0.0, 0.05], weights=[3, 1]),
])
def test_distribution_spec_reads_back_to_the_same_distribution(spec):
    d = Distribution.parse("x", spec)
    assert Distribution.parse("x", d.spec()) == d
