"""ZV / ZVD input shapers (flexwarp.control.shapers) against independent solutions: a single-DOF oscillator
integrated by scipy (zero residual at the design frequency, the closed-form residual ratio off design, ZVD's zero
slope in frequency), and a flexible beam on a driven hub whose first mode is taken from flexwarp.modes."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.control.shapers import residual_ratio, shape, zv, zvd
from flexwarp.derivatives import NodePoint, Rollout
from flexwarp.errors import InputError
from flexwarp.sections import ALUMINIUM_6061, Section
from flexwarp.solver import SolverOptions
from flexwarp.studies.vibration_free_move import in_plane_modes


def oscillator_residual(omega, zeta, command, t_end):
    """Amplitude of x - 1 after the command u(t) (which ends at 1) on x'' + 2 zeta omega x' + omega^2 (x - u) = 0
    from rest, at t_end (scipy DOP853 at rtol 1e-12), un-damped back to its value at the end of the command."""
    wd = omega * math.sqrt(1 - zeta * zeta)

    def rhs(t, y):
        return [y[1], -2 * zeta * omega * y[1] - omega**2 * (y[0] - command(t))]

    sol = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14, max_step=0.02)
    x, v = sol.y[0, -1] - 1.0, sol.y[1, -1]
    return math.hypot(x, (v + zeta * omega * x) / wd)


def step_command(shaper):
    return lambda t: float(np.sum(shaper.amplitudes[shaper.times <= t]))


@pytest.mark.parametrize("zeta", [0.0, 0.1])
@pytest.mark.parametrize("design", [zv, zvd])
def test_shaped_step_leaves_no_residual_at_the_design_frequency(design, zeta):
    f = 1.3
    w = 2 * math.pi * f
    sh = design(f, zeta)
    assert abs(sh.amplitudes.sum() - 1.0) < 1e-15
    t_end = sh.duration + 0.37
    unshaped = oscillator_residual(w, zeta, lambda t: 1.0, t_end)
    shaped = oscillator_residual(w, zeta, step_command(sh), t_end)
    assert unshaped > 0.3
    assert shaped < 1e-8 * unshaped
    # off design: the simulated residual ratio equals the closed form V (which refers to a unit step at the last
    # impulse time t_N: the unshaped step at 0 has decayed by exp(-zeta omega t_N) more)
    for r in (0.7, 1.25):
        ratio = oscillator_residual(r * w, zeta, step_command(sh), t_end) / oscillator_residual(
            r * w, zeta, lambda t: 1.0, t_end)
        v = residual_ratio(sh, r * w, zeta) * math.exp(zeta * r * w * sh.duration)
        assert 0.05 < ratio and abs(ratio - v) < 1e-7


def test_zvd_has_zero_slope_in_frequency_zv_does_not():
    """Residual at omega (1 + d): linear in d for ZV, quadratic for ZVD (its derivative vanishes at d = 0)."""
    f = 2.0
    w = 2 * math.pi * f
    res = {}
    for name, design in (("zv", zv), ("zvd", zvd)):
        sh = design(f)
        res[name] = [oscillator_residual(w * (1 + d), 0.0, step_command(sh), sh.duration + 0.3) for d in (0.04, 0.02)]
    assert abs(res["zv"][0] / res["zv"][1] - 2.0) < 0.05
    assert abs(res["zvd"][0] / res["zvd"][1] - 4.0) < 0.1
    # undamped closed forms: ZV |cos(pi (1 + d) / 2)|, ZVD cos^2(pi (1 + d) / 2)
    for k, d in enumerate((0.04, 0.02)):
        assert abs(res["zv"][k] - math.sin(math.pi * d / 2)) < 1e-7
        assert abs(res["zvd"][k] - math.sin(math.pi * d / 2) ** 2) < 1e-7


def test_shaped_smooth_profile_and_combined_shapers():
    """Convolving any rest-to-rest profile with a shaper cancels the mode (base-excited oscillator); a two-mode
    shaper (ZV(f1) then ZV(f2)) cancels both modes."""
    f1, f2 = 1.1, 3.7
    dur = 0.83

    def base(t):
        tc = np.clip(t, 0.0, dur)
        return tc / dur - np.sin(2 * np.pi * tc / dur) / (2 * np.pi)

    one, both = zv(f1), zv(f1).then(zv(f2))
    assert np.all(np.diff(both.times) >= 0) and abs(both.amplitudes.sum() - 1.0) < 1e-15
    t_end = dur + both.duration + 0.2
    for f in (f1, f2):
        w = 2 * math.pi * f
        plain = oscillator_residual(w, 0.0, base, t_end)
        single = oscillator_residual(w, 0.0, lambda t: float(shape(base, one, t)), t_end)
        double = oscillator_residual(w, 0.0, lambda t: float(shape(base, both, t)), t_end)
        assert plain > 1e-3
        assert double < 1e-7 * plain
        if f == f1:
            assert single < 1e-7 * plain
        else:  # ZV(f1) alone does not cancel the second mode
            assert single > 0.1 * plain


def test_bad_shaper_input_is_refused():
    for args in ((0.0,), (-1.0,), (float("nan"),), (1.0, 1.0), (1.0, -0.1)):
        with pytest.raises(InputError, match="shaper"):
            zv(*args)


def hub_beam(batch, device):
    """A 1.2 m rectangular aluminium beam (3 elements) on a target-driven hub about z, no gravity: its in-plane
    and out-of-plane bending frequencies differ (20 x 10 mm section)."""
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    beam = b.add_beam((0, 0, 0), (1.2, 0, 0), 3, Section.rectangle(0.020, 0.010, 0.33), ALUMINIUM_6061)
    b.add_joint("revolute", None, beam.first, position=(0, 0, 0), drive=Drive.target(0.0))
    model, state = b.finalize(batch=batch, device=device)
    return model, state, beam


def test_shaper_from_modes_cancels_the_beam_first_mode(device):
    """A fast 0.5 rad hub move: ZV / ZVD shapers designed from flexwarp.modes' first in-plane frequency leave far
    less residual tip vibration than the unshaped move (the rest is the higher modes)."""
    model, state, beam = hub_beam(3, device)
    (f1,), _ = in_plane_modes(model, state, 1)
    h, dur, amp = 2e-3, 0.35, 0.5
    sh_zv, sh_zvd = zv(f1), zvd(f1)
    t = h * np.arange(1, int(round((dur + sh_zvd.duration + 0.5) / h)) + 1)

    def base(tau):
        tc = np.clip(tau, 0.0, dur)
        return amp * (tc / dur - np.sin(2 * np.pi * tc / dur) / (2 * np.pi))

    q = np.stack([base(t), shape(base, sh_zv, t), shape(base, sh_zvd, t)])
    ro = Rollout(model, SolverOptions(dt=h, rho_inf=1.0, atol=1e-12, rtol=1e-12), [NodePoint(beam.last)],
                 forces=None, targets="all")
    y, _ = ro.run(state, q[:, :, None])
    after = t > dur + sh_zvd.duration + 1e-9
    # tip deflection in the hub frame (hub at rest at amp after every move): its in-plane component
    normal = np.array([-math.sin(amp), math.cos(amp), 0.0])
    d = y[:, after, :3] @ normal
    ptp = d.max(axis=1) - d.min(axis=1)
    assert ptp[0] > 1e-3
    assert 5 < f1 < 20  # the first in-plane bending mode of a clamped-free 1.2 m, 20 mm wide bar: ~11 Hz
    assert ptp[1] < 0.01 * ptp[0] and ptp[2] < 0.01 * ptp[0]
