"""Published cases (docs/validation.md is generated from the same functions: bench/validation_report.py)."""
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "bench"))
import validation_report as vr  # noqa: E402


def test_rollup_into_a_circle_is_exact():
    for n, r in vr.rollup(elements=(3, 10)).items():
        assert r["tip_position_error"] < 1e-10 * 10.0, n
        assert r["tip_rotation_error"] < 1e-10, n
        assert r["radius_error"] < 1e-10 * 10.0, n


def test_45_degree_bend_beside_published_values():
    ours8 = vr.bend45(8)
    exudyn = vr.BEND45_PUBLISHED["EXUDYN ObjectBeamGeometricallyExact, 8 el, J = 0.141"]
    for p in vr.BEND45_LOADS:
        np.testing.assert_allclose(ours8[p], exudyn[p], atol=0.011)
    # Simo & Vu-Quoc's 8-element values with the torsion constant they evidently used (GJ = G (I2 + I3))
    polar = vr.bend45(8, torsion="polar")
    svq = vr.BEND45_PUBLISHED["Simo & Vu-Quoc (1986), 8 elements"]
    for p in vr.BEND45_LOADS:
        np.testing.assert_allclose(polar[p], svq[p], atol=0.1)
    # converged (32 elements) against Bathe & Bolourchi and EXUDYN's 32-element value at P = 600
    fine = vr.bend45(32, loads=(600,))[600]
    np.testing.assert_allclose(fine, vr.BEND45_PUBLISHED["EXUDYN, 32 el, J = 0.141"][600], atol=0.011)
    np.testing.assert_allclose(fine, vr.BEND45_PUBLISHED["Bathe & Bolourchi (1979)"][600], atol=0.4)


def test_spin_up_deflection_is_bounded_and_returns_to_small_oscillations():
    ex = vr.spinup_summary(vr.spinup_exact(10, 1e-2, 30.0))
    assert ex["status"] == 0
    # lags during the spin-up (negative transverse deflection), peak near the largest angular acceleration
    assert -0.60 < ex["peak_w"] < -0.55 and 5.0 < ex["t_peak"] < 9.0
    # after T_s = 15 s: small oscillations about zero (< 1 % of the peak), slight centrifugal stretch
    assert ex["max_abs_w_after"] < 0.01 * abs(ex["peak_w"])
    assert 4e-4 < ex["u_end"] < 6e-4
    # mesh and step convergence of the peak
    fine = vr.spinup_summary(vr.spinup_exact(20, 5e-3, 16.0))
    assert abs(fine["peak_w"] - ex["peak_w"]) < 3e-3


def test_right_angle_cantilever_bounded_energy_conserved_or_dissipated():
    near1 = vr.right_angle(0.1, 1.0)
    assert near1["status"] == 0
    # large 3D motion (out-of-plane tip motion comparable to the arm length), bounded; regression values
    assert abs(near1["max_tip_z"] - 9.662) < 0.05 and abs(near1["max_elbow_z"] - 5.984) < 0.05
    assert near1["max_tip_displacement"] < 15.0
    # free vibration after t = 2 s: energy conserved to 0.1 % with rho_inf = 1 ...
    assert abs(near1["energy_ratio"] - 1) < 1e-3 and near1["energy_spread"] < 2e-3
    # ... and dissipated with rho_inf < 1, more so the smaller rho_inf
    half = vr.right_angle(0.1, 0.5)
    zero = vr.right_angle(0.1, 0.0)
    assert zero["energy_ratio"] < half["energy_ratio"] < 0.998
    for r in (half, zero):  # decays from one 5 s window to the next (step to step it fluctuates slightly)
        assert np.all(np.diff(r["energy"][19::50]) < 0)


def test_rigid_two_link_arm_against_minimal_coordinate_ode():
    rr = vr.rigid_arm(steps=(0.02, 0.01, 0.005))
    assert all(abs(o - 2.0) < 0.05 for o in rr["orders"]), rr["orders"]
    assert rr["errors"][0.005] < 2e-6
    for t, ode in rr["ode"].items():
        assert abs(rr["ode"][t] - vr.RR_FORMULATION[t]) < 2e-8  # our ODE reproduces the formulation's values
        assert abs(rr["ours"][t] - ode) < 2e-4, t  # h = pi / 2000 over the whole 2 pi s motion
    np.testing.assert_allclose(rr["tip_2pi"][:2], rr["tip_2pi_ode"], atol=2e-4)
    np.testing.assert_allclose(rr["tip_2pi"][:2], (0.9692, 1.4030), atol=1e-3)  # formulation's rounded value
    assert abs(rr["tip_2pi"][2]) < 1e-12  # vertical joint axes: gravity does no work on the rigid arm


def test_report_writes_markdown(tmp_path, monkeypatch):
    """The report script runs end to end (cases stubbed to keep this test fast) and writes every section."""
    monkeypatch.setattr(vr, "rollup", lambda: {3: dict(tip_position_error=0.0, tip_rotation_error=0.0,
                                                       radius_error=0.0, newton_iterations=1)})
    fake_bend = {p: (0.0, 0.0, 0.0) for p in vr.BEND45_LOADS}
    monkeypatch.setattr(vr, "bend45", lambda *a, **k: fake_bend)
    summ = dict(peak_w=-0.5, t_peak=7.0, max_abs_w_after=0.001, u_end=5e-4, t_end=30.0, status=0)
    monkeypatch.setattr(vr, "spinup_cases", lambda: dict(exact10=summ, exact20=summ, linear_stiffened=summ,
                                                         linear_conventional=dict(diverged=True, t_diverged=10.0,
                                                                                  max_abs_w=100.0)))
    ra = dict(status=0, max_tip_z=1.0, max_elbow_z=1.0, max_tip_displacement=1.0, energy_t2=1.0, energy_end=1.0,
              energy_ratio=1.0, energy_spread=0.0)
    monkeypatch.setattr(vr, "right_angle", lambda *a, **k: ra)
    monkeypatch.setattr(vr, "rigid_arm", lambda: dict(errors={0.02: 1e-5, 0.01: 2.5e-6}, orders=[2.0],
                                                       ode={t: v for t, v in vr.RR_FORMULATION.items()},
                                                       ours={t: v for t, v in vr.RR_FORMULATION.items()},
                                                       long_h=math.pi / 2000, tip_2pi=(0.9692, 1.4030, 0.0),
                                                       tip_2pi_ode=(0.9692, 1.4030)))
    out = tmp_path / "validation.md"
    assert vr.main(["--out", str(out)]) == 0
    text = out.read_text()
    for head in ("## 1. Cantilever rolled", "## 2. 45-degree bend", "## 3. Spin-up", "## 4. Right-angle",
                 "## 5. Rigid two-link"):
        assert head in text


def test_validation_doc_is_present_and_generated():
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "validation.md")
    if not os.path.exists(path):
        pytest.skip("docs/validation.md not generated yet (python bench/validation_report.py)")
    with open(path) as f:
        text = f.read()
    assert "Generated by `python bench/validation_report.py`" in text
