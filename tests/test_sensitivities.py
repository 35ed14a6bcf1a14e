"""Step Jacobians (against central differences of the assembled step residual) and forward sensitivities (against
central differences of the full simulation): two-link FF arm, four-bar with a flexible coupler, heterogeneous
batch (docs/derivatives_adjoint.md)."""
import numpy as np
import pytest
from derivative_cases import TIGHT, arm, central_fd, col_err, crank_targets, four_bar, rel_err, tendon_arm
from harness import Evaluator

from flexwarp import se3np
from flexwarp.builder import finalize_batch
from flexwarp.derivatives import JointCoord, NodePoint, Param, Rollout, sensitivities, static_sensitivity, vjp
from flexwarp.derivatives.step_jacobians import StepCoefficients
from flexwarp.solver import solve_static

PARAMS = [Param.scale("elem_stiffness"), Param.scale("node_mass"), Param.scale("joint_damping")]


def step_residual(ev, coef, rec_n, rec1, w, y, nq, nn):
    """G(x_{n+1}(x_n, w), y) of the step from rec_n (x_n) for w = h Dq, y = s lambda (module docstring of
    flexwarp.derivatives.step_jacobians), instance 0."""
    pose = np.array([rec_n["pose"][0, i] @ se3np.exp(w[6 * i : 6 * i + 6]) for i in range(nn)])
    q = rec_n["q"][0].copy()
    q[: nq - 6 * nn] += w[6 * nn :]
    vel = np.stack([rec_n["v"][0], rec_n["vdot"][0], rec_n["a"][0]])
    x_fixed = coef.vel @ vel  # (v', vdot', a') at w = 0
    v1 = x_fixed[0] + coef.gamma_p * w
    vd1 = x_fixed[1] + coef.beta_p * w
    return ev.eval(pose, q, v1, vd1, y / coef.s, (coef.s, coef.s, 0.0, 0.0), time_offset=coef.h)[0]


def perturbed_previous(rec_n, d, nq, nn):
    """x_n moved along the tangent direction d (nx,): H exp(d_H), q + dq, v + dv, vdot + dvdot, a + da."""
    r = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in rec_n.items()}
    for i in range(nn):
        r["pose"][0, i] = r["pose"][0, i] @ se3np.exp(d[6 * i : 6 * i + 6])
    r["q"][0, : nq - 6 * nn] += d[6 * nn : nq]
    for k, name in enumerate(("v", "vdot", "a")):
        r[name][0] += d[nq * (k + 1) : nq * (k + 2)]
    return r


@pytest.mark.parametrize("scene", ["arm", "four_bar", "tendon_arm"])
def test_step_jacobians_match_residual_differences(scene, device):
    """J_w (the exact iteration matrix, with the joints' geometric stiffness), dG/dx_n = E P, dG/du and dG/dtheta
    of one converged step against central differences of the step residual G."""
    if scene == "arm":
        b, hd = arm()
        outputs, forces, targets, u = [NodePoint(hd.tip_node)], "all", None, None
    elif scene == "four_bar":
        b, cp = four_bar()
        outputs, forces, targets = [NodePoint(cp.nodes[1])], None, "all"
        u = crank_targets(1, 6)
    else:
        b, beam = tendon_arm()
        outputs, forces, targets, u = [NodePoint(beam.last)], None, None, None
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, outputs, params=PARAMS, forces=forces, targets=targets)
    _, tape = ro.run(state, u, steps=6)
    rec_n, rec1 = tape.records[-2], tape.records[-1]
    lin = ro.jac.at(rec1)
    m = ro.model
    nq, nn, nx = m.nq, m.n_node, 4 * m.nq
    coef = StepCoefficients(TIGHT)
    ev = Evaluator(m, state)
    ev.state.time.assign(rec1["time"])
    ev.state.joint_force.assign(rec1["joint_force"])
    ev.state.drive_target.assign(rec1["drive_target"])
    for f in ("tendon_tension", "strain_input"):
        getattr(ev.state, f).assign(rec1[f])
    w0, y0 = rec1["xi"][0], coef.s * rec1["lam"][0]

    def g_of_wy(z):
        return step_residual(ev, coef, rec_n, rec1, z[:nq], z[nq:], nq, nn)

    z0 = np.concatenate([w0, y0])
    fd_w = np.stack([central_fd(g_of_wy, z0, c, 1e-5 if c < nq else 1e-2) for c in range(m.n)], axis=1)
    assert col_err(lin.jw[0], fd_w) < 1e-7
    # without the geometric stiffness K_g (the Newton loop's matrix) the same comparison fails
    ro.jac._load(rec1)
    kg = ro.jac._geometric()[0][0]
    newton = lin.jw[0].copy()
    newton[:, :nq] -= kg @ lin.apply_q(np.eye(nq)[None])[0][:nq]
    assert col_err(newton, fd_w) > 1e-5

    def g_of_x(d):
        return step_residual(ev, coef, perturbed_previous(rec_n, d, nq, nn), rec1, w0, y0, nq, nn)

    fd_x = np.stack([central_fd(g_of_x, np.zeros(nx), c, 1e-5) for c in range(nx)], axis=1)
    gx, _, _ = lin.dense()
    assert col_err(gx[0], fd_x) < 1e-7
    gu_fd, u_rec = [], ro.inputs.current(ev.state)
    for k in range(ro.n_inputs):
        def g_of_u(uu, k=k):
            ro.inputs.apply(ev.state, uu[None], rec1["joint_force"], rec1["drive_target"])
            return g_of_wy(z0)
        gu_fd.append(central_fd(g_of_u, ro.inputs.current(ev.state)[0], k, 1e-4))
    assert col_err(lin.g_u[0], np.stack(gu_fd, axis=1)) < 1e-7
    ro.inputs.apply(ev.state, u_rec, rec1["joint_force"], rec1["drive_target"])

    def g_of_theta(th):  # G is linear in theta: a large step is exact up to round-off
        ro.pset.set(th[None])
        return g_of_wy(z0)

    fd_t = np.stack([central_fd(g_of_theta, np.zeros(ro.n_params), k, 0.1) for k in range(ro.n_params)], axis=1)
    ro.pset.set(np.zeros((1, ro.n_params)))
    assert col_err(lin.g_theta[0], fd_t) < 1e-7


def check_against_fd(fun, dy, n_params, eps=(1e-4, 1e-5), tol=1e-6):
    """dy (..., P) against central differences of the full simulation at two steps: the error must be below tol,
    or below 3x the differences' own disagreement where that is larger (the finite difference is not that good)."""
    for k in range(n_params):
        f1, f2 = (central_fd(fun, np.zeros(n_params), k, e) for e in eps)
        fd_quality = rel_err(f1, f2)
        assert fd_quality < 1e-5, (k, fd_quality)
        err = min(rel_err(dy[..., k], f1), rel_err(dy[..., k], f2))
        assert err < max(tol, 3 * fd_quality), (k, err, fd_quality)




def arm_rollout(model, hd, **kw):
    params = PARAMS + [Param.payload(hd.tip_node, tuple(hd.tip_offset))]
    outputs = [NodePoint(hd.tip_node, tuple(hd.tip_offset)), JointCoord(0)]
    return Rollout(model, TIGHT, outputs, params=params, initialize=True, **kw)


def test_forward_sensitivities_two_link_arm(device):
    """Tip position and elbow angle of the FF arm vs stiffness, mass, damping and payload, through the consistent
    initialisation, against central differences of the full simulation."""
    b, hd = arm(drive_amplitude=1.0, drive_duration=0.3)
    model, state = b.finalize(device=device)
    ro = arm_rollout(model, hd)
    y, dy, _ = sensitivities(ro, state, steps=20)
    assert np.abs(dy).max() > 1e-4  # parameters move the outputs
    check_against_fd(lambda th: ro.run(state, steps=20, theta=th[None])[0], dy, ro.n_params)


def test_forward_sensitivities_four_bar(device):
    """Closed loop: coupler midpoint and passive joint angles vs stiffness, mass and damping, with per-step crank
    targets, against central differences."""
    b, cp = four_bar()
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, [NodePoint(cp.nodes[1]), JointCoord((0, 1, 2))], params=PARAMS, forces=None,
                 initialize=True)
    u = crank_targets(1, 20)
    y, dy, _ = sensitivities(ro, state, u)
    check_against_fd(lambda th: ro.run(state, u, theta=th[None])[0], dy, ro.n_params, eps=(1e-3, 1e-4))


def test_heterogeneous_batch_equals_instances_alone(device):
    """finalize_batch of different arms: each instance's sensitivities equal its own run alone."""
    specs = [dict(payload=0.2), dict(payload=0.6, joint_damping=0.1, d_outer=0.034)]
    builders = [arm(drive_amplitude=1.0, drive_duration=0.3, **s) for s in specs]
    hd = builders[0][1]
    model, state = finalize_batch([bb for bb, _ in builders], device=device)
    y, dy, _ = sensitivities(arm_rollout(model, hd), state, steps=12)
    for i, (bb, _) in enumerate(builders):
        m1, s1 = bb.finalize(device=device)
        y1, dy1, _ = sensitivities(arm_rollout(m1, hd), s1, steps=12)
        np.testing.assert_allclose(y[i], y1[0], rtol=0, atol=1e-12)
        assert rel_err(dy[i], dy1[0]) < 1e-10
    assert rel_err(dy[0], dy[1]) > 1e-3  # the instances differ


def test_design_parameter_against_rebuilt_scenes(device):
    """Param.design (outer tube diameter of both links): the direct sensitivities of the tip trajectory against
    central differences of simulations of scenes rebuilt with d_outer +- eps (mass, stiffness, payload unchanged)."""
    d0 = 0.030

    def build(d):
        return arm(drive_amplitude=1.0, drive_duration=0.3, d_outer=d)

    b, hd = build(d0)
    model, state = b.finalize(device=device)
    tip = [NodePoint(hd.tip_node, tuple(hd.tip_offset))]
    ro = Rollout(model, TIGHT, tip, params=[Param.design("d_outer", build, d0)], initialize=True)
    _, dy, _ = sensitivities(ro, state, steps=15)

    def run(d):
        m, s = build(d)[0].finalize(device=device)
        return Rollout(m, TIGHT, tip, initialize=True).run(s, steps=15)[0]
    f1, f2 = ((run(d0 + e) - run(d0 - e)) / (2 * e) for e in (1e-5, 1e-6))
    fd_quality = rel_err(f1, f2)
    assert fd_quality < 1e-4 and np.abs(dy).max() > 1e-2
    assert min(rel_err(dy[..., 0], f1), rel_err(dy[..., 0], f2)) < max(1e-6, 3 * fd_quality)


def test_static_start_sensitivity_against_resolved_equilibria(device):
    """static_sensitivity of the arm's static equilibrium under gravity (elbow held) and the direct sensitivities
    of a move that starts there (s0), against central differences of solve_static + the simulation per theta."""
    b, hd = arm(drive_amplitude=1.0, drive_duration=0.3)
    model, state = b.finalize(device=device)
    params = [Param.scale("elem_stiffness"), Param.payload(hd.tip_node, tuple(hd.tip_offset))]
    ro = Rollout(model, TIGHT, [NodePoint(hd.tip_node, tuple(hd.tip_offset))], params=params)

    def static_state(th):
        ro.pset.set(th[None])
        st = state.copy()
        solve_static(ro.model, st, hold="passive", tol=1e-14)
        return st

    st0 = static_state(np.zeros(2))
    dx0, dys, ys = static_sensitivity(ro, st0, hold="passive")
    assert abs(ys[0, 2]) > 1e-3  # the tip sags
    _, dy, _ = sensitivities(ro, st0, steps=10, s0=dx0)
    for k in range(2):
        def static_tip(th):
            return ro.outputs[0].value(ro.model, {"pose": static_state(th).pose.numpy()})

        def moved_tip(th):
            return ro.run(static_state(th), steps=10, theta=th[None])[0]
        fd_s = central_fd(static_tip, np.zeros(2), k, 1e-4)
        assert rel_err(dys[..., k], fd_s) < 1e-6
        fd_m1, fd_m2 = (central_fd(moved_tip, np.zeros(2), k, e) for e in (1e-4, 1e-5))
        assert min(rel_err(dy[..., k], fd_m1), rel_err(dy[..., k], fd_m2)) < max(1e-6, 3 * rel_err(fd_m1, fd_m2))
    # the adjoint with the same static start: dJ/dtheta = gy . dy/dtheta
    gy = np.random.default_rng(5).normal(size=dy.shape[:3])
    _, tape = ro.run(st0, steps=10)
    _, gth, _ = vjp(ro, tape, gy, s0=dx0)
    np.testing.assert_allclose(gth, np.einsum("bnm,bnmp->bp", gy, dy), rtol=1e-10)
