"""The vibration-free move (flexwarp.control.move_optimization, flexwarp.studies.vibration_free_move): the
parametrised move keeps the rest-to-rest boundary conditions and is the seed's drive law at c = 0 (flexwarp.drive_law),
its derivatives and the limit penalty's gradient against finite differences, the target-driven arm against the
seed scene's own rest-to-rest drive, and a short optimisation lowers its cost within the limits."""
import math

import numpy as np
import pytest

from flexwarp.control.move_optimization import MoveBasis, MoveLimits, optimize_move
from flexwarp.derivatives import NodePoint, Rollout
from flexwarp.drive_law import drive_law
from flexwarp.errors import InputError
from flexwarp.kernels.codes import DriveKind
from flexwarp.scenes.two_link_arm import two_link
from flexwarp.solver import solve_static
from flexwarp.studies import vibration_free_move as vfm

TINY = dict(elements=1, dt=2e-2, n_terms=4, post=0.6)


def test_basis_keeps_rest_to_rest_conditions_and_is_the_seed_at_zero():
    basis = MoveBasis(2 * math.pi, 2 * math.pi, 6)
    t = np.linspace(-0.5, 7.5, 801)
    q, qd, qdd = drive_law(DriveKind.REST_TO_REST, (0.0, 2 * math.pi, 2 * math.pi, 0.0), np.clip(t, 0, None))
    x0 = basis.evaluate(np.zeros(6), t)
    assert np.max(np.abs(x0 - np.stack([q, qd, qdd]))) < 1e-12
    c = np.array([0.3, -0.2, 0.1, 0.05, -0.04, 0.02])
    for end in (0.0, basis.duration):
        x = basis.evaluate(c, np.array([end]))
        assert abs(x[0, 0] - (0.0 if end == 0 else 2 * math.pi)) < 1e-12 and np.all(np.abs(x[1:, 0]) < 1e-12)
    # derivatives against central differences of q inside the move
    h = 1e-5
    ti = np.linspace(0.1, basis.duration - 0.1, 37)
    x = basis.evaluate(c, ti)
    xp, xm = basis.evaluate(c, ti + h), basis.evaluate(c, ti - h)
    assert np.max(np.abs((xp[0] - xm[0]) / (2 * h) - x[1])) < 1e-8
    assert np.max(np.abs((xp[1] - xm[1]) / (2 * h) - x[2])) < 1e-8


def test_limit_penalty_gradient_and_violation():
    basis = MoveBasis(2 * math.pi, 2 * math.pi, 4)
    lim = MoveLimits(max_rate=2.1, max_accel=1.2)
    c = np.array([0.4, 0.3, -0.2, 0.1])
    p, g = lim.penalty(basis, c)
    assert p > 0
    fd = np.array([(lim.penalty(basis, c + 1e-6 * e)[0] - lim.penalty(basis, c - 1e-6 * e)[0]) / 2e-6
                   for e in np.eye(4)])
    assert np.max(np.abs(fd - g)) < 1e-6 * max(np.abs(g).max(), 1.0)
    rate, accel = lim.violation(basis, np.zeros(4))
    assert abs(rate - 2.0 / 2.1) < 1e-6 and abs(accel - 1.0 / 1.2) < 1e-6  # the seed: 2 rad/s, 1 rad/s^2
    assert lim.penalty(basis, np.zeros(4))[0] == 0.0


def test_optimize_move_on_a_quadratic():
    """The driver itself (no simulation): a quadratic objective with a known minimiser inside the limits."""
    basis = MoveBasis(1.0, 2.0, 3)
    target = np.array([0.01, -0.02, 0.005])
    res = optimize_move(lambda c: (float(np.sum((c - target) ** 2)), 2 * (c - target)), basis,
                        MoveLimits(5.0, 5.0), maxiter=50, step=0.01)
    assert np.max(np.abs(res.coefficients - target)) < 1e-6 and res.cost_final < 1e-8 * res.cost_initial


def test_target_driven_arm_equals_the_seed_scene(device):
    """MoveArm('passive') driven through its per-step targets with q1 = t - sin t reproduces the seed scene's
    rest-to-rest drive (flexwarp.scenes.two_link, FF1) from the same static start."""
    s = vfm.MoveSettings(**TINY)
    arm = vfm.MoveArm("passive", s, 1, device)
    t = arm.times[:60]
    y, _ = arm.rollout.run(arm.state, MoveBasis(2 * math.pi, 2 * math.pi, 0).base(t)[0][None, :, None])
    b, hd = two_link(model="FF", elements=1)
    model, state = b.finalize(device=device)
    solve_static(model, state, load_steps=2, hold=[hd.joint2])
    ro = Rollout(model, arm.options, [NodePoint(hd.tip_node)], forces=None, targets=None)
    y_seed, _ = ro.run(state, steps=60)
    assert np.max(np.abs(y[0, :, :3] - y_seed[0])) < 1e-12  # identical up to round-off (8.9e-16 here)


def test_locked_variant_shapers_and_optimiser_beat_the_seed(device):
    """FF1 at h = 2e-2: the shapers from flexwarp.modes and a few L-BFGS-B iterations through the adjoint each cut
    the seed's residual vibration; the optimised cost falls and the limits hold."""
    s = vfm.MoveSettings(maxiter=3, **TINY)
    scores, series, _ = vfm.run_variant("locked", s, device, log=lambda *_: None)
    seed = scores["open_loop"]["residual_m"]
    assert seed > 1e-4
    assert scores["zv"]["residual_m"] < 0.1 * seed and scores["zvd"]["residual_m"] < 0.1 * seed
    opt = scores["optimized"]
    assert opt["cost_final"] < 0.01 * opt["cost_initial"] and opt["residual_m"] < 0.1 * seed
    assert max(opt["limit_ratio"]) <= 1.0
    assert series["tip"].shape == (4, series["t"].size, 3)
    assert np.all(np.isfinite(series["torque"])) and opt["peak_torque_nm"] > 0


def test_passive_variant_cost_falls(device):
    s = vfm.MoveSettings(maxiter=3, **TINY)
    commands, info = vfm.variant_commands("passive", s, device, log=lambda *_: None)
    res = info["result"]
    assert res.cost_final < 0.5 * res.cost_initial
    assert max(info["limits"].violation(info["basis"], res.coefficients)) <= 1.0 + 1e-3


def test_bad_settings_are_refused():
    with pytest.raises(InputError, match="elements"):
        vfm.MoveSettings(elements=0)
    with pytest.raises(InputError, match="dt"):
        vfm.MoveSettings(dt=-1.0)
    with pytest.raises(InputError, match="elbow"):
        vfm.MoveArm("free", vfm.MoveSettings(**TINY))


def test_perturbed_models_of_the_robust_design(device):
    """MoveArm's per-instance theta (stiffness, mass scales): the static tip sag of the locked arm, nearly a linear
    cantilever, scales as (1 + mass) / (1 + stiffness) (q L^4 / 8 EI)."""
    theta = np.array([(0.0, 0.0), (0.1, 0.0), (0.0, -0.1)])
    arm = vfm.MoveArm("locked", vfm.MoveSettings(**TINY), 3, device, theta)
    sag = -arm.tip0[:, 2]
    assert sag[0] > 0.02
    assert abs(sag[1] / sag[0] - 1 / 1.1) < 2e-3 and abs(sag[2] / sag[0] - 0.9) < 2e-3
