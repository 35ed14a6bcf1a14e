"""Discrete adjoint gradients of trajectory costs against central differences of the full simulation (per-step
joint forces, drive targets, parameters), against the forward sensitivities, with checkpointing, and per instance
of a heterogeneous batch (docs/derivatives_adjoint.md)."""
import numpy as np
import pytest
from derivative_cases import TIGHT, arm, central_fd, crank_targets, four_bar, rel_err, tendon_arm

from flexwarp.builder import finalize_batch
from flexwarp.derivatives import (
    JointCoord,
    NodePoint,
    Param,
    Rollout,
    TrackingCost,
    Velocity,
    gradient,
    point_distance_cost,
    sensitivities,
    vjp,
)

PARAMS = [Param.scale("elem_stiffness"), Param.scale("node_mass"), Param.scale("joint_damping")]


def arm_case(device, **kw):
    b, hd = arm(drive_amplitude=1.0, drive_duration=0.3)
    model, state = b.finalize(device=device)
    tip = NodePoint(hd.tip_node, tuple(hd.tip_offset))
    ro = Rollout(model, TIGHT, [tip, Velocity((6 * hd.tip_node + 1,))], params=PARAMS, initialize=True, **kw)
    # tip distance to a point, summed over the steps, plus the residual lateral tip velocity at the end
    cost_pos = point_distance_cost((2.9, 0.5, 0.0), weights=1.0)

    def cost(y):
        j1, g1 = cost_pos(y)
        j2, g2 = TrackingCost(0.0, columns=[3], weights=0.0, terminal=5.0)(y)
        return j1 + j2, g1 + g2
    return ro, state, cost


def check_gradient(total, grad, x0, eps=(1e-4, 1e-5), tol=1e-6):
    """grad (flat) against central differences of total(x) at two steps (the better one; the two must agree)."""
    x0 = np.asarray(x0, float)
    for idx in np.ndindex(x0.shape):
        f1, f2 = (central_fd(total, x0, idx, e) for e in eps)
        scale = max(np.abs(grad).max(), 1e-300)
        fd_quality = abs(f1 - f2) / scale
        assert fd_quality < 1e-5, (idx, f1, f2)
        err = min(abs(grad[idx] - f1), abs(grad[idx] - f2)) / scale
        assert err < max(tol, 3 * fd_quality), (idx, grad[idx], f1, f2)


def test_adjoint_joint_forces_and_parameters_two_link_arm(device):
    """dJ/du_n for every step's elbow torque and dJ/dtheta (stiffness, mass, damping), one backward pass."""
    ro, state, cost = arm_case(device)
    n = 15
    u0 = ro.default_inputs(state, n) + 0.05
    j, gu, gth, _ = gradient(ro, state, cost, u0)
    assert np.abs(gu).max() > 1e-4
    check_gradient(lambda uu: cost(ro.run(state, uu[None])[0])[0][0], gu[0], u0[0], eps=(1e-3, 1e-4))
    check_gradient(lambda th: cost(ro.run(state, u0, th[None])[0])[0][0], gth[0], np.zeros(3))


def test_adjoint_drive_targets_four_bar(device):
    """Closed loop with a target-driven crank: dJ/d(target_n) and dJ/dtheta against central differences."""
    b, cp = four_bar()
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, [NodePoint(cp.nodes[1]), JointCoord((2,))], params=PARAMS, forces=None,
                 initialize=True)
    u0 = crank_targets(1, 12)
    target = np.array([0.1, 0.2, 0.0, -0.3])
    cost = TrackingCost(target, weights=1.0, terminal=2.0)
    j, gu, gth, _ = gradient(ro, state, cost, u0)
    check_gradient(lambda uu: cost(ro.run(state, uu[None])[0])[0][0], gu[0], u0[0], eps=(1e-4, 1e-5))
    check_gradient(lambda th: cost(ro.run(state, u0, th[None])[0])[0][0], gth[0], np.zeros(3), eps=(1e-3, 1e-4))


def test_adjoint_is_the_transpose_of_the_forward_sensitivities(device):
    """For any output weights g, the adjoint's dJ/dtheta equals g . dy/dtheta of the direct method (to round-off):
    the two are the same linearisation run in opposite directions."""
    ro, state, _ = arm_case(device)
    y, dy, _ = sensitivities(ro, state, steps=10)
    g = np.random.default_rng(3).normal(size=y.shape)
    _, tape = ro.run(state, steps=10)
    _, gth, _ = vjp(ro, tape, g)
    direct = np.einsum("bnm,bnmp->bp", g, dy)
    # relative to the largest entry: one entry is a cancelling sum (round-off of the solves, not of the method)
    np.testing.assert_allclose(gth, direct, rtol=0, atol=1e-10 * np.abs(direct).max())


def test_checkpointing_recomputes_the_same_gradient(device):
    """checkpoint=k keeps a state every k steps and recomputes segments: the same gradient as the stored tape."""
    ro, state, cost = arm_case(device)
    ro_k, _, _ = arm_case(device, checkpoint=4)
    u0 = ro.default_inputs(state, 10) + 0.05
    _, gu, gth, _ = gradient(ro, state, cost, u0)
    y_k, tape_k = ro_k.run(state, u0)
    assert tape_k.records is None and sorted(tape_k.checkpoints) == [0, 4, 8]
    gu_k, gth_k, _ = vjp(ro_k, tape_k, cost(y_k)[1])
    np.testing.assert_allclose(gu_k, gu, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(gth_k, gth, rtol=1e-12)


def test_heterogeneous_batch_gradients_equal_instances_alone(device):
    """Different arms in one batch: each instance's adjoint gradient equals its gradient alone."""
    builders = [arm(drive_amplitude=1.0, drive_duration=0.3, payload=p, joint_damping=c)[0]
                for p, c in ((0.2, 0.3), (0.7, 0.05), (0.4, 0.2))]
    _, hd = arm()
    outputs = [NodePoint(hd.tip_node, tuple(hd.tip_offset))]
    cost = point_distance_cost((2.9, 0.5, 0.0))
    model, state = finalize_batch(builders, device=device)
    ro = Rollout(model, TIGHT, outputs, params=PARAMS, initialize=True)
    u0 = ro.default_inputs(state, 8) + np.linspace(-0.1, 0.1, 3)[:, None, None]
    j, gu, gth, _ = gradient(ro, state, cost, u0)
    for i, bb in enumerate(builders):
        m1, s1 = bb.finalize(device=device)
        j1, gu1, gth1, _ = gradient(Rollout(m1, TIGHT, outputs, params=PARAMS, initialize=True), s1, cost,
                                    u0[i : i + 1])
        assert abs(j[i] - j1[0]) < 1e-12 * abs(j1[0])
        assert rel_err(gu[i], gu1[0]) < 1e-10 and rel_err(gth[i], gth1[0]) < 1e-10
    assert rel_err(gu[0], gu[1]) > 1e-3


def test_tracking_cost_gradient():
    """TrackingCost's dJ/dy against central differences of J."""
    rng = np.random.default_rng(0)
    y = rng.normal(size=(2, 4, 5))
    cost = TrackingCost(rng.normal(size=(4, 2)), columns=[1, 3], weights=rng.uniform(size=4), terminal=2.0)
    j, gy = cost(y)
    for idx in [(0, 0, 1), (1, 3, 3), (1, 2, 0), (0, 3, 1)]:
        fd = central_fd(lambda yy, i=idx[0]: cost(yy)[0][i], y, idx, 1e-6)
        assert abs(fd - gy[idx]) < 1e-8


def test_tendon_and_rest_strain_inputs_tendon_driven_soft_arm(device):
    """A tendon-driven soft arm (two tendons and a rest-curvature input): dJ/du_n of every step's tensions and
    curvature input, and dJ/dtheta, against central differences of the full simulation."""
    b, beam = tendon_arm()
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, [NodePoint(beam.last)], params=[Param.scale("elem_stiffness")], initialize=True)
    assert ro.n_inputs == 3  # two tensions, one curvature input (the clamp has no coordinates)
    n = 8
    u0 = ro.default_inputs(state, n) + np.array([0.5, 0.2, 0.3])
    cost = point_distance_cost((0.28, 0.0, 0.02))
    j, gu, gth, _ = gradient(ro, state, cost, u0)
    assert np.abs(gu[..., :2]).max() > 1e-6 and np.abs(gu[..., 2]).max() > 1e-6
    check_gradient(lambda uu: cost(ro.run(state, uu[None])[0])[0][0], gu[0], u0[0], eps=(1e-3, 1e-4))
    check_gradient(lambda th: cost(ro.run(state, u0, th[None])[0])[0][0], gth[0], np.zeros(1))


def test_bad_input_is_refused_with_one_line(device):
    """Wrong shapes, unknown fields and inputs that do not exist are InputErrors with one line."""
    from flexwarp.errors import InputError
    b, hd = arm()
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, [NodePoint(hd.tip_node)])
    cases = [
        (lambda: ro.run(state, np.zeros((1, 3, 2))), "inputs must have shape"),
        (lambda: ro.run(state), "needs inputs"),
        (lambda: Rollout(model, TIGHT, params=[Param.scale("elem_length")]), "parameter field"),
        (lambda: Rollout(model, TIGHT, params=[Param.scale("node_mass"), Param.scale("node_mass")]), "unique"),
        (lambda: Rollout(model, TIGHT, targets=[(0, 0)]), "not a coordinate of a joint driven"),
        (lambda: Rollout(model, TIGHT, forces=[3]), "passive coordinate indices"),
        (lambda: Rollout(model, TIGHT, checkpoint=0), "checkpoint"),
        (lambda: Rollout(arm(inertia="consistent")[0].finalize(device=device)[0], TIGHT), "lumped"),
        (lambda: vjp(ro, ro.run(state, steps=2)[1], np.zeros((1, 3, 3))), "gy must have shape"),
        (lambda: Rollout(model, TIGHT, params=[Param.direction("d", node_mass=np.zeros((2, 6, 6)))]), "shape"),
    ]
    for fun, text in cases:
        with pytest.raises(InputError, match=text) as err:
            fun()
        assert "\n" not in str(err.value)
