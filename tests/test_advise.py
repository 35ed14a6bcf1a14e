"""`flexwarp advise`: the cheapest two-link model meeting a tolerance, checked against independent runs."""
import math

import numpy as np
import pytest

from flexwarp import cli
from flexwarp.errors import InputError
from flexwarp.studies import advise as adv
from flexwarp.studies import advise_runs, two_link

T_END = 0.5
REF = adv.Candidate("FF", 5, 1e-3, 0.5, "lumped")  # small reference to keep the test short
CANDS = [adv.Candidate("FF", 2, 1e-1), adv.Candidate("RR", 1, 1e-2), adv.Candidate("FF", 1, 1e-2),
         adv.Candidate("FF", 2, 1e-2), adv.Candidate("FF", 5, 1e-2)]


def independent_error(c: adv.Candidate, ref_run, device, sample_dt=1e-2):
    """Tip error by a separate path: two_link.run for both runs, compared at the candidate's sample times."""
    run = two_link.run(c.model, c.elements, dt=c.dt, t_end=T_END, rho_inf=c.rho_inf, inertia=c.inertia,
                       device=device)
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
def ref_run(device):
    return two_link.run(REF.model, REF.elements, dt=REF.dt, t_end=T_END, rho_inf=REF.rho_inf, inertia=REF.inertia,
                        device=device)


def test_pick_meets_tolerance_and_next_cheaper_does_not(cache_path, ref_run, device):
    tol = 1e-2
    a = adv.advise("tip", tol, T_END, CANDS, REF, cache=cache_path, device=device)
    assert a.pick is not None and a.pick["status"] == 0
    assert a.pick["errors"]["tip"] <= tol
    # every cheaper candidate misses the tolerance (or failed): the pick is the cheapest that meets it
    for e in a.rows:
        if e["cost_s"] < a.pick["cost_s"]:
            assert e["status"] != 0 or e["errors"]["tip"] > tol
    assert a.next_cheaper is not None
    assert max(e["cost_s"] for e in a.rows if e["cost_s"] < a.pick["cost_s"]) == a.next_cheaper["cost_s"]
    # independent check of both errors against a separately computed reference
    pick_err = independent_error(a.candidate, ref_run, device)
    next_err = independent_error(adv.Candidate(**a.next_cheaper["candidate"]), ref_run, device)
    assert pick_err <= tol, (a.explanation, pick_err)
    assert next_err > tol, (a.explanation, next_err)
    assert abs(pick_err - a.pick["errors"]["tip"]) < 1e-9
    # the explanation gives the measured error and cost of the pick and of the next cheaper option
    assert "Pick " in a.explanation and "Next cheaper option" in a.explanation
    assert f"{a.pick['cost_s']:.3g}" in a.explanation and f"{a.next_cheaper['cost_s']:.3g}" in a.explanation
    # the rigid arm cannot meet 1 cm: with the vertical joint axes the flexible arm sags ~8 cm, the rigid one not
    rr = next(e for e in a.rows if e["label"] == "RR")
    assert rr["errors"]["tip"] > 0.05 and rr["errors"]["elbow"] < 0.01


def test_cached_runs_are_reused(cache_path, monkeypatch, device):
    adv.advise("tip", 1e-2, T_END, CANDS, REF, cache=cache_path, device=device)

    def boom(*a, **k):
        raise AssertionError("simulated although every run is cached")

    monkeypatch.setattr(advise_runs, "simulate", boom)
    # other quantity and tolerance: no new runs
    a = adv.advise("tip_z", 3e-3, T_END, CANDS, REF, cache=cache_path, device=device)
    assert a.pick is None or a.pick["errors"]["tip_z"] <= 3e-3
    # a tolerance nothing meets: no pick, the most accurate candidate is named
    none = adv.advise("tip", 1e-6, T_END, CANDS, REF, cache=cache_path, device=device)
    assert none.pick is None and "No candidate meets" in none.explanation


def test_interrupted_advice_keeps_what_it_measured(tmp_path, monkeypatch, device):
    path = str(tmp_path / "advise.json")
    real, calls = advise_runs.simulate, []

    def second_is_interrupted(*a, **k):
        calls.append(a[0])
        if len(calls) == 3:  # the reference, the first candidate, then Ctrl-C
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(advise_runs, "simulate", second_is_interrupted)
    with pytest.raises(KeyboardInterrupt):
        adv.advise("tip", 1e-2, T_END, CANDS[:2], REF, cache=path, device=device)
    kept = advise_runs.Cache(path).data["runs"]
    assert [e["label"] for e in kept.values()] == [CANDS[0].label]


def test_command_line(cache_path, capsys, device):
    args = ["--tolerance", "0.01", "--t-end", str(T_END), "--models", "FF,FF2,FF5,RR", "--steps", "1e-2",
            "--rho-inf", "0.5", "--reference", "FF5:1e-3:lumped", "--cache", cache_path, "--table", "--quiet",
            "--device", device]
    assert cli.main(["advise"] + args) == 0
    out = capsys.readouterr().out
    assert "Pick " in out and "| model |" in out
    assert cli.main(["advise"] + args[:1] + ["1e-7"] + args[2:]) == cli.EXIT_FAILED  # nothing meets 0.1 um
    assert "No candidate meets" in capsys.readouterr().out


def test_command_line_batch_keeps_errors_and_keys_costs_by_batch(cache_path, capsys, device):
    """--batch B runs B identical instances: the errors equal the batch-1 run's, the cost is cached apart."""
    args = ["--tolerance", "0.01", "--t-end", str(T_END), "--models", "FF2", "--steps", "1e-2", "--rho-inf", "0.5",
            "--reference", "FF5:1e-3:lumped", "--cache", cache_path, "--quiet", "--device", device]
    assert cli.main(["advise"] + args) == 0
    assert cli.main(["advise"] + args + ["--batch", "3"]) == 0
    runs = advise_runs.Cache(cache_path).data["runs"]
    one = [e for k, e in runs.items() if k.startswith("FF2|lumped|dt=0.01|") and "|batch=1|" in k]
    three = [e for k, e in runs.items() if k.startswith("FF2|lumped|dt=0.01|") and "|batch=3|" in k]
    assert len(one) == 1 and len(three) == 1, list(runs)
    assert three[0]["errors"] == pytest.approx(one[0]["errors"], rel=1e-12, abs=1e-15)
    assert "batch 3" in capsys.readouterr().out


def test_labels_are_read_by_the_one_parser():
    assert adv.Candidate("FF", 5).label == "FF5" and adv.Candidate("RR", 3).label == "RR"
    assert adv.Candidate.of_label("fr2", 1e-2) == adv.Candidate("FR", 2, 1e-2)
    assert adv.parse_reference("FF40:1e-4") == adv.DEFAULT_REFERENCE
    assert adv.parse_reference(adv.DEFAULT_REFERENCE.reference_text()) == adv.DEFAULT_REFERENCE


@pytest.mark.parametrize("argv,message", [
    (["--tolerance", "abc"], "argument --tolerance: invalid float value: 'abc'"),
    (["--tolerance", "0.01", "--models", "FF2,QQ"], "--models: expected RR, RF, FR or FF"),
    (["--tolerance", "0.01", "--reference", "FF5"], "--reference must be LABEL:DT"),
    (["--tolerance", "0.01", "--steps", "1e-2,x"], "--steps must be a number, got 'x'"),
    (["--tolerance", "0.01", "--quantity", "speed"], "argument --quantity: invalid choice: 'speed'"),
    ([], "the following arguments are required: --tolerance"),
    (["--tolerance", "0.01", "--batch", "0"], "argument --batch: expected an integer >= 1, got '0'"),
    (["--tolerance", "0.01", "--workers", "x"], "argument --workers: expected an integer, got 'x'"),
])
def test_bad_command_line_is_one_line_and_exit_2(argv, message, cache_path, capsys):
    assert cli.main(["advise", "--cache", cache_path] + argv) == cli.EXIT_INPUT
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_bad_input_raises_input_error(cache_path):
    with pytest.raises(InputError):
        adv.advise("tip", -1.0, T_END, CANDS, REF, cache=cache_path)
    with pytest.raises(InputError):
        adv.advise("speed", 1e-2, T_END, CANDS, REF, cache=cache_path)
    with pytest.raises(InputError):
        adv.advise("tip", 1e-2, T_END, [adv.Candidate("FF", 2, 1e-4)], REF, cache=cache_path)  # finer than reference
    with pytest.raises(InputError):
        adv.Candidate("XF", 1, 1e-2)
