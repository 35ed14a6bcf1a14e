"""`flexwarp advise`: the cheapest two-link model meeting a tolerance, checked against independent runs."""
import math

import numpy as np
import pytest

from flexwarp import advise as adv
from flexwarp import cli, twolink
from flexwarp.errors import InputError

T_END = 0.5
REF = adv.Candidate("FF", 5, 1e-3, 0.5, "lumped")  # small reference to keep the test short
CANDS = [adv.Candidate("FF", 2, 1e-1), adv.Candidate("RR", 1, 1e-2), adv.Candidate("FF", 1, 1e-2),
         adv.Candidate("FF", 2, 1e-2), adv.Candidate("FF", 5, 1e-2)]


def independent_error(c: adv.Candidate, ref_run, sample_dt=1e-2):
    """Tip error by a separate path: twolink.run for both runs, compared at the candidate's sample times."""
    run = twolink.run(c.model, c.elements, dt=c.dt, t_end=T_END, rho_inf=c.rho_inf, inertia=c.inertia)
    if run.status[0] != 0:
        return math.inf
    stride = max(1, int(math.floor(sample_dt / c.dt + 1e-9)))
    idx = np.arange(0, len(run.t), stride)
    idx = np.union1d(idx, [len(run.t) - 1])
    ref_idx = np.rint(run.t[idx] / REF.dt).astype(int)
    return float(np.max(np.linalg.norm(run.tip[0, idx] - ref_run.tip[0, ref_idx], axis=1)))


@pytest.fixture(scope="module")
def cache_path(tmp_path_factory):
    return str(tmp_path_factory.mktemp("advise") / "advise.json")


@pytest.fixture(scope="module")
def ref_run():
    return twolink.run(REF.model, REF.elements, dt=REF.dt, t_end=T_END, rho_inf=REF.rho_inf, inertia=REF.inertia)


def test_pick_meets_tolerance_and_next_cheaper_does_not(cache_path, ref_run):
    tol = 1e-2
    a = adv.advise("tip", tol, T_END, CANDS, REF, cache=cache_path)
    assert a.pick is not None and a.pick["status"] == 0
    assert a.pick["errors"]["tip"] <= tol
    # every cheaper candidate misses the tolerance (or failed): the pick is the cheapest that meets it
    for e in a.rows:
        if e["cost_s"] < a.pick["cost_s"]:
            assert e["status"] != 0 or e["errors"]["tip"] > tol
    assert a.next_cheaper is not None
    assert max(e["cost_s"] for e in a.rows if e["cost_s"] < a.pick["cost_s"]) == a.next_cheaper["cost_s"]
    # independent check of both errors against a separately computed reference
    pick_err = independent_error(a.candidate, ref_run)
    next_err = independent_error(adv.Candidate(**a.next_cheaper["candidate"]), ref_run)
    assert pick_err <= tol, (a.explanation, pick_err)
    assert next_err > tol, (a.explanation, next_err)
    assert abs(pick_err - a.pick["errors"]["tip"]) < 1e-9
    # the explanation gives the measured error and cost of the pick and of the next cheaper option
    assert "Pick " in a.explanation and "Next cheaper option" in a.explanation
    assert f"{a.pick['cost_s']:.3g}" in a.explanation and f"{a.next_cheaper['cost_s']:.3g}" in a.explanation
    # the rigid arm cannot meet 1 cm: with the vertical joint axes the flexible arm sags ~8 cm, the rigid one not
    rr = next(e for e in a.rows if e["label"] == "RR")
    assert rr["errors"]["tip"] > 0.05 and rr["errors"]["elbow"] < 0.01


def test_cached_runs_are_reused(cache_path, monkeypatch):
    adv.advise("tip", 1e-2, T_END, CANDS, REF, cache=cache_path)

    def boom(*a, **k):
        raise AssertionError("simulated although every run is cached")

    monkeypatch.setattr(adv, "simulate", boom)
    a = adv.advise("tip_z", 3e-3, T_END, CANDS, REF, cache=cache_path)  # other quantity and tolerance: no new runs
    assert a.pick is None or a.pick["errors"]["tip_z"] <= 3e-3
    # a tolerance nothing meets: no pick, the most accurate candidate is named
    none = adv.advise("tip", 1e-6, T_END, CANDS, REF, cache=cache_path)
    assert none.pick is None and "No candidate meets" in none.explanation


def test_command_line(cache_path, capsys):
    args = ["--tolerance", "0.01", "--t-end", str(T_END), "--models", "FF,FF2,FF5,RR", "--steps", "1e-2",
            "--rho-inf", "0.5", "--reference", "FF5:1e-3:lumped", "--cache", cache_path, "--table", "--quiet"]
    assert cli.main(["advise"] + args) == 0
    out = capsys.readouterr().out
    assert "Pick " in out and "| model |" in out
    assert cli.main(["advise"] + args[:1] + ["1e-7"] + args[2:]) == 1  # nothing meets 0.1 um


def test_bad_input_raises_input_error(cache_path):
    with pytest.raises(InputError):
        adv.advise("tip", -1.0, T_END, CANDS, REF, cache=cache_path)
    with pytest.raises(InputError):
        adv.advise("speed", 1e-2, T_END, CANDS, REF, cache=cache_path)
    with pytest.raises(InputError):
        adv.advise("tip", 1e-2, T_END, [adv.Candidate("FF", 2, 1e-4)], REF, cache=cache_path)  # finer than reference
    with pytest.raises(InputError):
        adv.Candidate("XF", 1, 1e-2)
    with pytest.raises(InputError):
        adv.main(["--tolerance", "abc"])
    with pytest.raises(InputError):
        adv.main(["--tolerance", "0.01", "--models", "FF2,QQ"])
    with pytest.raises(InputError):
        adv.main([])  # --tolerance is required
    assert cli.main(["advise", "--tolerance", "0.01", "--quantity", "speed", "--cache", cache_path]) == 2
