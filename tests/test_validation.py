"""Published cases (flexwarp/verify/validation_cases.py). docs/validation.md is generated from the same functions
(`python bench/validation_report.py --write-docs`) and test_validation_doc_matches_the_code checks it is current."""
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexwarp.verify import validation_cases as vr
from flexwarp.verify import validation_report as report

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "validation.md"
BENCH = ROOT / "bench" / "validation_report.py"


def test_rollup_into_a_circle_is_exact(device):
    for n, r in vr.rollup(elements=(3, 10), device=device).items():
        assert r["tip_position_error"] < 1e-10 * 10.0, n
        assert r["tip_rotation_error"] < 1e-10, n
        assert r["radius_error"] < 1e-10 * 10.0, n


def test_45_degree_bend_beside_published_values(device):
    ours8 = vr.bend45(8, device=device)
    exudyn = vr.BEND45_PUBLISHED["EXUDYN ObjectBeamGeometricallyExact, 8 el, J = 0.141"]
    for p in vr.BEND45_LOADS:
        np.testing.assert_allclose(ours8[p], exudyn[p], atol=0.011)
    # Simo & Vu-Quoc's 8-element values with the torsion constant they evidently used (GJ = G (I2 + I3))
    polar = vr.bend45(8, torsion="polar", device=device)
    svq = vr.BEND45_PUBLISHED["Simo & Vu-Quoc (1986), 8 elements"]
    for p in vr.BEND45_LOADS:
        np.testing.assert_allclose(polar[p], svq[p], atol=0.1)
    # converged (32 elements) against Bathe & Bolourchi and EXUDYN's 32-element value at P = 600
    fine = vr.bend45(32, loads=(600,), device=device)[600]
    np.testing.assert_allclose(fine, vr.BEND45_PUBLISHED["EXUDYN, 32 el, J = 0.141"][600], atol=0.011)
    np.testing.assert_allclose(fine, vr.BEND45_PUBLISHED["Bathe & Bolourchi (1979)"][600], atol=0.4)


def test_spin_up_deflection_is_bounded_and_returns_to_small_oscillations(device):
    ex = vr.spinup_summary(vr.spinup_exact(10, 1e-2, 30.0, device=device))
    assert ex["status"] == 0
    # lags during the spin-up (negative transverse deflection), peak near the largest angular acceleration
    assert -0.60 < ex["peak_w"] < -0.55 and 5.0 < ex["t_peak"] < 9.0
    # after T_s = 15 s: small oscillations about zero (< 1 % of the peak), slight centrifugal stretch
    assert ex["max_abs_w_after"] < 0.01 * abs(ex["peak_w"])
    assert 4e-4 < ex["u_end"] < 6e-4
    # mesh and step convergence of the peak
    fine = vr.spinup_summary(vr.spinup_exact(20, 5e-3, 16.0, device=device))
    assert abs(fine["peak_w"] - ex["peak_w"]) < 3e-3


def test_right_angle_cantilever_bounded_energy_conserved_or_dissipated(device):
    near1 = vr.right_angle(0.1, 1.0, device=device)
    assert near1["status"] == 0
    # large 3D motion (out-of-plane tip motion comparable to the arm length), bounded; regression values
    assert abs(near1["max_tip_z"] - 9.662) < 0.05 and abs(near1["max_elbow_z"] - 5.984) < 0.05
    assert near1["max_tip_displacement"] < 15.0
    # free vibration after t = 2 s: energy conserved to 0.1 % with rho_inf = 1 ...
    assert abs(near1["energy_ratio"] - 1) < 1e-3 and near1["energy_spread"] < 2e-3
    # ... and dissipated with rho_inf < 1, more so the smaller rho_inf
    half = vr.right_angle(0.1, 0.5, device=device)
    zero = vr.right_angle(0.1, 0.0, device=device)
    assert zero["energy_ratio"] < half["energy_ratio"] < 0.998
    for r in (half, zero):  # decays from one 5 s window to the next (step to step it fluctuates slightly)
        assert np.all(np.diff(r["energy"][19::50]) < 0)


def test_rigid_two_link_arm_against_minimal_coordinate_ode(device):
    rr = vr.rigid_arm(steps=(0.02, 0.01, 0.005), device=device)
    assert all(abs(o - 2.0) < 0.05 for o in rr["orders"]), rr["orders"]
    assert rr["errors"][0.005] < 2e-6
    for t, ode in rr["ode"].items():
        assert abs(rr["ode"][t] - vr.RR_FORMULATION[t]) < 2e-8  # our ODE reproduces the formulation's values
        assert abs(rr["ours"][t] - ode) < 2e-4, t  # h = pi / 2000 over the whole 2 pi s motion
    np.testing.assert_allclose(rr["tip_2pi"][:2], rr["tip_2pi_ode"], atol=2e-4)
    np.testing.assert_allclose(rr["tip_2pi"][:2], (0.9692, 1.4030), atol=1e-3)  # formulation's rounded value
    assert abs(rr["tip_2pi"][2]) < 1e-12  # vertical joint axes: gravity does no work on the rigid arm



def _fake_results():
    """Results of the shape `report.compute` returns, with made-up numbers (no case is run)."""
    summ = dict(peak_w=-0.5, t_peak=7.0, max_abs_w_after=0.001, u_end=5e-4, t_end=30.0, status=0)
    ra = dict(status=0, max_tip_z=1.0, max_elbow_z=1.0, max_tip_displacement=1.0, energy_t2=1.0, energy_end=1.0,
              energy_ratio=1.0, energy_spread=0.0)
    bend = {p: (0.0, 0.0, 0.0) for p in vr.BEND45_LOADS}
    return dict(
        rollup={3: dict(tip_position_error=0.0, tip_rotation_error=0.0, radius_error=0.0, newton_iterations=1)},
        bend45={n: bend for n in report.BEND45_ELEMENTS}, bend45_polar8=bend,
        spinup=dict(exact10=summ, exact20=summ, linear_stiffened=summ,
                    linear_conventional=dict(diverged=True, t_diverged=10.0, max_abs_w=100.0)),
        right_angle={key: ra for key in report.RIGHT_ANGLE_GRID},
        rigid_arm=dict(errors={0.02: 1e-5, 0.01: 2.5e-6}, orders=[2.0], ode=dict(vr.RR_FORMULATION),
                       ours=dict(vr.RR_FORMULATION), long_h=math.pi / 2000, tip_2pi=(0.9692, 1.4030, 0.0),
                       tip_2pi_ode=(0.9692, 1.4030)),
        run_time=1.0)


def test_report_writes_markdown(tmp_path):
    """The report renders every section from the cases' results and writes the file whole."""
    out = tmp_path / "validation.md"
    report.write(out, report.render(_fake_results(), report.header("abc1234", "cpu (x86_64)", "1.19.0")))
    text = out.read_text()
    for head in ("## 1. Cantilever rolled", "## 2. 45-degree bend", "## 3. Spin-up", "## 4. Right-angle",
                 "## 5. Rigid two-link"):
        assert head in text
    assert "commit abc1234" in text and "device cpu (x86_64)" in text
    assert [p.name for p in tmp_path.iterdir()] == ["validation.md"]  # no temporary file left


# ---- docs/validation.md is current: every printed number is the code's, at its printed precision ----

NUMBER = re.compile(r"([-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?)")
ROUND_OFF = 1e-12  # values below this on both sides are round-off, which differs between machines and devices


def last_digit_unit(token: str) -> float:
    """One unit of the last printed digit of a number as printed: "3.977e-06" -> 1e-9, "0.0038" -> 1e-4, "183" -> 1."""
    mantissa, _, exponent = token.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def same_at_printed_precision(doc: str, new: str) -> bool:
    if doc == new:
        return True
    a, b = float(doc), float(new)
    if abs(a) < ROUND_OFF and abs(b) < ROUND_OFF:
        return True
    return abs(a - b) <= last_digit_unit(doc) * (1 + 1e-9)


def mismatches(doc_text: str, new_text: str) -> list[str]:
    """Lines that differ other than by a number within one unit of its last printed digit (the provenance and run
    time lines excepted)."""
    skip = (report.HEADER_MARK, report.RUN_TIME_MARK)
    doc_lines = [x for x in doc_text.splitlines() if not x.startswith(skip)]
    new_lines = [x for x in new_text.splitlines() if not x.startswith(skip)]
    if len(doc_lines) != len(new_lines):
        return [f"{len(doc_lines)} lines in the document, {len(new_lines)} generated"]
    bad = []
    for k, (d, n) in enumerate(zip(doc_lines, new_lines)):
        dt, nt = NUMBER.split(d), NUMBER.split(n)
        same_text = len(dt) == len(nt) and dt[0::2] == nt[0::2]
        if not (same_text and all(same_at_printed_precision(x, y) for x, y in zip(dt[1::2], nt[1::2]))):
            bad.append(f"line {k + 1}:\n  doc:  {d}\n  code: {n}")
    return bad


def test_number_comparison_is_at_the_printed_precision():
    assert last_digit_unit("3.977e-06") == pytest.approx(1e-9) and last_digit_unit("183") == 1
    assert same_at_printed_precision("0.0038", "0.0037") and not same_at_printed_precision("0.0038", "0.0036")
    assert same_at_printed_precision("2.6e-15", "4.4e-16")  # round-off
    assert not same_at_printed_precision("1.577e-05", "1.579e-05")
    assert mismatches("| a | 1.00 |", "| a | 1.01 |") == []
    assert mismatches("| a | 1.00 |", "| a | 1.02 |") and mismatches("| a | 1.00 |", "| b | 1.00 |")


def test_validation_doc_matches_the_code(device, tmp_path):
    """Reruns every case of docs/validation.md through the bench script (about 10 s on a 2-core CPU) and compares
    each printed number."""
    assert DOC.exists(), "docs/validation.md is missing: python bench/validation_report.py --write-docs"
    doc = DOC.read_text()
    assert report.HEADER_MARK in doc
    out = tmp_path / "validation.md"
    res = subprocess.run([sys.executable, str(BENCH), "--out", str(out), "--device", device], capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    fresh = out.read_text()
    assert report.HEADER_MARK in fresh and f"device {device}" in fresh
    bad = mismatches(doc, fresh)
    assert not bad, ("docs/validation.md no longer matches the code; regenerate it with "
                     "`python bench/validation_report.py --write-docs`:\n" + "\n".join(bad[:10]))


def test_bench_script_refuses_an_unwritable_output_before_running(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    res = subprocess.run([sys.executable, str(BENCH), "--out", str(blocker / "x.md")], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2 and "--out" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
