"""Stability where methods fail: each test asserts that a weak method fails on a problem and that flexwarp's method
survives it (experiments in flexwarp/verify/stability_cases.py; bench/stability.py charts and tabulates them)."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from flexwarp.verify import stability_cases as st


def test_explicit_integrator_diverges_where_generalized_alpha_is_stable(device):
    # symplectic Euler on the same FF arm (assembled forces and mass matrix) blows up within a few steps at h = 1e-4
    ex = st.explicit_euler("FF", 1, 1e-4, 0.01, device=device)
    assert ex["diverged"] and ex["t_fail"] < 5e-3
    # its limit is 2 / omega_max of the linearised arm (the tube's shear / rotary-inertia mode, ~2.2e5 rad/s)
    w = st.highest_frequency("FF", 1, device=device)
    assert 2.0e5 < w < 2.5e5
    assert 2 / w < 1e-4 / 10
    # generalized-alpha runs the same step and a step 100x larger, with the physical sag
    ga = st.implicit_run("FF", 1, 1e-4, 0.01, device=device)
    assert ga["ok"]
    big = st.implicit_run("FF", 1, 1e-2, 1.0, device=device)
    assert big["ok"] and 0.02 < -big["tip"][:, 2].min() < 0.1
    # the explicit integrator itself is right: below its limit it follows generalized-alpha
    small = st.explicit_euler("FF", 1, 5e-6, 2e-3, device=device)
    assert not small["diverged"]
    ref = st.implicit_run("FF", 1, 1e-4, 2e-3, device=device)
    np.testing.assert_allclose(small["tip"][::20], ref["tip"], atol=2e-7)


def test_linear_floating_frame_loses_centrifugal_stiffening_exact_beam_does_not(device):
    # conventional linear floating-frame model: spin rate 6 rad/s > first bending frequency 3.80 rad/s -> unbounded
    lin = st.floating_frame_spinup(10, 1e-2, 30.0, stiffening=False)
    assert lin["diverged"] and lin["t"][-1] < 12.0
    assert st.first_bending_frequency_clamped() < 6.0
    # geometrically exact SE(3) beam: bounded, back to small oscillations after the spin-up
    ex = st.spinup_summary(st.spinup_exact(10, 1e-2, 30.0, device=device))
    assert ex["status"] == 0
    assert -0.60 < ex["peak_w"] < -0.55
    assert ex["max_abs_w_after"] < 0.01
    # and it matches the linear model once the geometric stiffening is put back (independent reference)
    lin_g = st.spinup_summary(st.floating_frame_spinup(10, 1e-2, 30.0, stiffening=True))
    assert abs(lin_g["peak_w"] - ex["peak_w"]) < 5e-3
    assert abs(lin_g["max_abs_w_after"] - ex["max_abs_w_after"]) < 1e-3


def test_rotation_vector_needs_a_reset_past_pi_lie_group_update_does_not(device):
    w0 = np.array([0.0, 150.0, -4.61538])  # heavy-top disk spun about its axis with a transverse component
    raw = st.rotation_vector_rk4(1e-3, 0.3, w0)
    assert np.nanmax(raw["psi_norm"]) > 2 * math.pi  # it went through the 2 pi shell ...
    assert np.nanmax(raw["error"]) > 0.5  # ... and lost the rotation there
    reset = st.rotation_vector_rk4(1e-3, 0.3, w0, reset=True)
    assert reset["resets"] >= 5 and np.nanmax(reset["error"]) < 1e-4
    lie = st.lie_group_free_body(1e-3, 0.3, w0, device=device)
    assert lie["status"] == 0 and np.max(lie["error"]) < 5e-3  # second order, no reset, 7 turns


def heavy_top_reference(t_end, w0, mass, inertia, com=(0.0, 1.0, 0.0), g=9.81):
    """Independent minimal ODE of the heavy top about its fixed pivot: J_O wdot + w x J_O w = m c x R^T g,
    Rdot = R w~ (DOP853, tight tolerances); returns the COM position R c at t_end."""
    from scipy.integrate import solve_ivp

    c = np.asarray(com, float)
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    jo = np.diag(inertia) - mass * cx @ cx
    jinv = np.linalg.inv(jo)
    gw = np.array([0, 0, -g])

    def rhs(_, y):
        r, w = y[:9].reshape(3, 3), y[9:]
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        wd = jinv @ (mass * np.cross(c, r.T @ gw) - np.cross(w, jo @ w))
        return np.concatenate([(r @ wx).ravel(), wd])

    sol = solve_ivp(rhs, (0, t_end), np.concatenate([np.eye(3).ravel(), w0]), method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[:9, -1].reshape(3, 3) @ c


def test_heavy_top_on_spherical_joint_passes_two_pi(device):
    """A heavy top spinning at 150 rad/s on a spherical joint makes 12 turns in 0.5 s: its exponential coordinates
    are re-charted past pi (|q| stays <= pi) and the COM path converges at order 2 to an independent ODE."""
    w0 = np.array([0.0, 150.0, -4.61538])
    ref = heavy_top_reference(0.5, w0, st.TOP_MASS, st.TOP_INERTIA)
    errs = []
    for h in (5e-4, 2.5e-4):  # 0.075 and 0.0375 rad per step
        top = st.heavy_top_spherical(h, 0.5, w0=w0, rho_inf=0.9, return_state=True, device=device)
        assert top["status"] == 0 and top["max_q_norm"] <= np.pi + 1e-9
        errs.append(np.linalg.norm(top["com"] - ref))
    assert errs[0] < 0.03 and 3.5 < errs[0] / errs[1] < 4.5, errs  # measured 0.0166 m, ratio 4.0


def test_unscaled_condition_number_grows_like_h_minus_4_scaled_stays_flat(device):
    hs = [1e-1, 1e-2, 1e-3, 1e-4]
    rows = st.conditioning("RR", 1, hs, device=device)
    unscaled = [r["cond_unscaled"] for r in rows]
    scaled = [r["cond_scaled"] for r in rows]
    assert abs(st.slope(hs, unscaled) + 4.0) < 0.05
    assert max(scaled) / min(scaled) < 1.1 and max(scaled) < 100
    # the weak method's failure: in reduced precision (float32 LU, partial pivoting) the unscaled system's solve
    # is useless at small h, the scaled one keeps float32 accuracy
    small = rows[-1]
    assert small["f32_err_unscaled"] > 1.0
    assert small["f32_err_scaled"] < 1e-5
    # flexible arm: unscaled still h^-4 at small h; scaled bounded
    ff = st.conditioning("FF", 2, [1e-5, 1e-6], device=device)
    assert abs(math.log10(ff[1]["cond_unscaled"] / ff[0]["cond_unscaled"]) - 4.0) < 0.1
    assert max(r["cond_scaled"] for r in ff) < 1e6
    # float64 Newton with LU + partial pivoting does not degrade either way (measured, see bench/stability.py)
    a = st.newton_counts("FF", 2, 1e-5, 10, scaled=False, device=device)
    b = st.newton_counts("FF", 2, 1e-5, 10, scaled=True, device=device)
    assert a["status"] == b["status"] == 0 and a["mean_iters"] == b["mean_iters"]


def test_rho_inf_one_keeps_a_growing_spurious_oscillation_with_constraints(device):
    from flexwarp.scenes import two_link

    undamped = st.oscillation_run(two_link(model="RR")[0], 1e-2, 20.0, 1.0, device=device)
    damped = st.oscillation_run(two_link(model="RR")[0], 1e-2, 20.0, 0.5, device=device)
    assert undamped["status"] == 0 and damped["status"] == 0
    # period-2h content of the accelerations: order one with rho_inf = 1, and growing; gone with rho_inf = 0.5
    assert undamped["acc_osc_last"] > 1.0 and undamped["acc_osc_last"] > 2 * undamped["acc_osc_first"]
    assert undamped["lam_osc_last"] > 0.5
    assert damped["acc_osc_last"] < 1e-3 and damped["lam_osc_last"] < 1e-2
    # closed loop: the four-bar fails within a second at rho_inf = 1 and runs at 0.5
    fb1 = st.oscillation_run(st.four_bar_builder(), 1e-2, 1.0, 1.0, device=device)
    fb5 = st.oscillation_run(st.four_bar_builder(), 1e-2, 3.0, 0.5, device=device)
    assert fb1["status"] != 0
    assert fb5["status"] == 0 and fb5["acc_osc_last"] < 1e-3


def test_largest_stable_step_by_bisection(device):
    r = st.largest_step("RR", 1, 0.5, ratio=1.1, device=device)
    assert r["h_fail"] is not None and r["h_fail"] / r["h_ok"] <= 1.1 + 1e-12
    assert 0.2 < r["h_ok"] < 0.5
    assert st.passes("RR", 1, r["h_ok"], 0.5, device=device)[0]
    assert not st.passes("RR", 1, r["h_fail"], 0.5, device=device)[0]
    # the flexible arm: numerical damping buys step size (rho_inf 0.9 needs a ~6x smaller step than 0.5 with the
    # retry of a failed step, Sec. 5.6; ~10x without it)
    f5 = st.largest_step("FF", 1, 0.5, ratio=1.2, device=device)
    f9 = st.largest_step("FF", 1, 0.9, ratio=1.2, device=device)
    assert f5["h_ok"] > 0.1 and f9["h_ok"] < 0.08 and f9["h_ok"] < f5["h_ok"] / 3


def test_planar_joint_spins_through_many_turns(device):
    """A free body on a planar joint, spinning at 20 rad/s while sliding: 6 turns in 2 s. The joint's exponential
    coordinates are re-charted past pi; position and angle converge at order 2 to the exact uniform motion."""
    from flexwarp.builder import SceneBuilder
    from flexwarp.solver import GeneralizedAlpha, SolverOptions

    vel, omega, t_end = np.array([0.3, -0.2, 0.0]), 20.0, 2.0
    errs = []
    for h in (2e-3, 1e-3):
        b = SceneBuilder(gravity=(0, 0, -9.81))
        body = b.add_body(1.0, [0.01, 0.02, 0.03], position=(0, 0, 0))
        b.set_velocity(body, np.r_[vel, 0, 0, omega])
        b.add_joint("planar", None, body, position=(0, 0, 0), axis=(0, 0, 1))
        model, state = b.finalize(device=device)
        v = state.v.numpy()
        v[0, 6:9] = [vel[0], vel[1], omega]  # joint rates consistent with the body's twist (q = 0)
        state.v.assign(v)
        sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.9))
        sim.initialize(state)
        qmax = 0.0
        for _ in range(int(round(t_end / h))):
            sim.step(state)
            qmax = max(qmax, abs(state.q.numpy()[0, 2]))
        assert state.status.numpy()[0] == 0 and qmax <= np.pi + 1e-9
        r = state.rotations[0, 0]
        ang = np.arctan2(r[1, 0], r[0, 0])
        errs.append(np.linalg.norm(state.positions[0, 0] - vel * t_end)
                    + abs(np.remainder(ang - omega * t_end + np.pi, 2 * np.pi) - np.pi))
    assert errs[0] < 5e-3 and 3.5 < errs[0] / errs[1] < 4.5, errs  # measured 2.0e-3, ratio 4.0


def test_bench_script_refuses_an_unwritable_output_before_running(tmp_path):
    """bench/stability.py imports the package and checks --out and --png before minutes of experiments."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    script = Path(__file__).resolve().parent.parent / "bench" / "stability.py"
    res = subprocess.run([sys.executable, str(script), "--png", str(blocker / "x.png")], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 2 and "--png" in res.stderr and "Traceback" not in res.stderr
