"""Dynamics against independent references: minimal-coordinate ODE (order 2 in h), Euler-Bernoulli
frequency, a closed four-bar over a long run, heterogeneous batches and divergence containment."""
import math

import numpy as np
from harness import Evaluator

from flexwarp.builder import SceneBuilder, finalize_batch
from flexwarp.scenes import TwoLinkSpec, tip_positions, two_link
from flexwarp.sections import Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions
from flexwarp.verify.references import four_bar_builder, rr_reference


def test_reference_ode_reproduces_formulation_values():
    th = rr_reference(np.array([math.pi / 2, math.pi]))
    np.testing.assert_allclose(th, [-1.28919125, -1.16347077], atol=2e-8)


def run_two_link(h, t_end, device, rho=0.5, **kw):
    b, hd = two_link(**kw)
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=rho, atol=1e-12, rtol=1e-10))
    sim.initialize(state)
    for _ in range(int(round(t_end / h))):
        sim.step(state)
    assert state.status.numpy()[0] == 0
    return state, hd


def test_rigid_two_link_converges_at_order_two(device):
    t_end = 1.0
    ref = rr_reference(np.array([t_end]))[0]
    errs = []
    hs = [0.02, 0.01, 0.005]
    for h in hs:
        state, _ = run_two_link(h, t_end, device, model="RR")
        errs.append(abs(state.q.numpy()[0, 0] - ref))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 1e-4
    assert np.all(np.abs(rates - 2.0) < 0.25), (errs, rates)


def test_cantilever_first_bending_frequency_within_one_percent(device):
    """Linearised K and M of a clamped 1.5 m aluminium tube, 5 elements, against Euler-Bernoulli."""
    spec = TwoLinkSpec()
    sec = Section.tube(spec.d_outer, spec.d_inner, spec.material.nu)
    # consistent inertia: +0.4 %; lumped: -1.1 % (documented in the README)
    for inertia, tol in (("consistent", 0.01), ("lumped", 0.015)):
        b = SceneBuilder(gravity=(0, 0, 0), inertia=inertia)
        b.add_beam((0, 0, 0), (1.5, 0, 0), 5, sec, spec.material)
        model, state = b.finalize(device=device)
        ev = Evaluator(model, state)
        z = np.zeros(model.nq)
        pose = np.array(b.node_pose)
        _, k = ev.eval(pose, [0.0], z, z, [0.0], (1.0, 1.0, 0.0, 0.0))
        _, m = ev.eval(pose, [0.0], z, z, [0.0], (1.0, 0.0, 1.0, 0.0))
        free = slice(6, model.nq)  # clamp node 0
        w2 = np.sort(np.real(np.linalg.eigvals(np.linalg.solve(m[free, free], k[free, free]))))
        f1 = math.sqrt(w2[0]) / (2 * math.pi)
        ei = spec.material.E * sec.I2
        f_eb = 1.875104069**2 / (2 * math.pi) * math.sqrt(ei / (spec.material.rho * sec.A * 1.5**4))
        assert abs(f1 / f_eb - 1) < tol, (inertia, f1, f_eb)


def test_closed_four_bar_keeps_constraints_over_long_run(device):
    b = four_bar_builder()
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2, rho_inf=0.5))
    sim.initialize(state)
    ev = Evaluator(model, state)
    worst = 0.0
    for k in range(1000):  # 10 s: the crank makes more than three full turns
        sim.step(state)
        if k % 50 == 49:
            r, _ = ev.eval(state.pose.numpy()[0], state.q.numpy()[0], state.v.numpy()[0], state.vdot.numpy()[0],
                           state.lam.numpy()[0], (1.0, 1.0, 0.0, 0.0), time_offset=0.0)
            worst = max(worst, np.abs(r[model.nq :]).max())
    assert state.status.numpy()[0] == 0
    assert worst < 1e-9
    # the crank follows its drive through every turn: its frame angle equals 2 t + pi/2 (mod 2 pi)
    rc = state.pose.numpy()[0, 0, :3, :3]
    crank_angle = math.atan2(rc[1, 0], rc[0, 0])
    assert abs(math.remainder(crank_angle - (2.0 * 10.0 + math.pi / 2), 2 * math.pi)) < 1e-9
    # and the loop closes: the coupler end sits on the rocker pivot circle of radius 0.25 about D
    tip = state.pose.numpy()[0, model.n_node - 2, :3, 3]
    assert abs(np.linalg.norm(tip - np.array([0.30, 0, 0])) - 0.25) < 1e-3


def test_heterogeneous_batch_matches_instances_run_alone(device):
    specs = [dict(model="FF", elements=2, d_outer=0.030, d_inner=0.027, payload=0.0),
             dict(model="FF", elements=2, d_outer=0.034, d_inner=0.030, payload=0.2),
             dict(model="FF", elements=2, d_outer=0.026, d_inner=0.020, payload=0.5, joint_damping=0.05)]
    builders = [two_link(**s)[0] for s in specs]
    hd = two_link(**specs[0])[1]
    model, state = finalize_batch(builders, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=2e-2, rho_inf=0.5))
    sim.initialize(state)
    for _ in range(25):
        sim.step(state)
    batch_tip = tip_positions(state, hd)
    for i, s in enumerate(specs):
        alone, _ = run_two_link_opts(s, 25, device)
        np.testing.assert_allclose(batch_tip[i], tip_positions(alone, hd)[0], atol=1e-12)
    assert np.abs(batch_tip[0] - batch_tip[1]).max() > 1e-3


def run_two_link_opts(spec, steps, device):
    b, hd = two_link(**spec)
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=2e-2, rho_inf=0.5))
    sim.initialize(state)
    for _ in range(steps):
        sim.step(state)
    return state, hd


def test_diverging_instance_is_flagged_and_contained(device):
    good = dict(model="FF", elements=2)
    hd = two_link(**good)[1]
    builders = [two_link(**good)[0] for _ in range(3)]
    builders[1].add_load(hd.tip_node, force=(0, 0, -1.0))  # only instance 1 carries a (scalable) tip load
    model, state = finalize_batch(builders, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=2e-2, rho_inf=0.5, max_iter=8))
    sim.initialize(state)
    for k in range(20):
        if k == 10:  # a 1e9 N impulsive tip load: Newton cannot follow it
            state.load_factor.assign(np.array([1.0, 1e9, 1.0]))
        sim.step(state)
    st = state.status.numpy()
    assert st[0] == 0 and st[2] == 0
    assert st[1] != 0 and state.frozen.numpy()[1] == 1
    assert abs(state.fail_time.numpy()[1] - 11 * 2e-2) < 1e-12
    assert np.all(np.isfinite(state.pose.numpy()[1]))  # the failed instance keeps its last good state
    alone, _ = run_two_link_opts(good, 20, device)
    ref = tip_positions(alone, hd)[0]
    np.testing.assert_allclose(tip_positions(state, hd)[[0, 2]], [ref, ref], atol=1e-12)


def spatial_momentum(state, inertia):
    """Spatial angular momentum R J w of the body node of instance 0."""
    return state.pose.numpy()[0, 0, :3, :3] @ inertia @ state.v.numpy()[0, 3:6]


def test_free_body_without_joints_falls_and_keeps_its_angular_momentum(device):
    """A scene with no joint at all (empty border): free fall under gravity while spinning (the SE(3) update couples
    translation and rotation, so the fall is exact only as h -> 0: order 2) and torque-free rotation (the spatial
    angular momentum R J w is conserved)."""
    j = np.diag([0.1, 0.2, 0.3])
    errs, moments = [], []
    for h in (1e-3, 5e-4):
        b = SceneBuilder(gravity=(0, 0, -9.81))
        body = b.add_body(2.0, np.diag(j), position=(0, 0, 1.0))
        b.set_velocity(body, [0.0, 0.0, 0.0, 1.0, 5.0, 0.2])
        model, state = b.finalize(device=device)
        sim = GeneralizedAlpha(model, SolverOptions(dt=h, rho_inf=0.9))
        sim.initialize(state)
        h0 = spatial_momentum(state, j)
        for _ in range(int(round(0.5 / h))):
            sim.step(state)
        assert state.status.numpy()[0] == 0
        errs.append(np.linalg.norm(state.positions[0, 0] - [0, 0, 1.0 - 0.5 * 9.81 * 0.5**2]))
        moments.append(np.linalg.norm(spatial_momentum(state, j) - h0) / np.linalg.norm(h0))
    assert errs[0] < 1e-4 and 3.5 < errs[0] / errs[1] < 4.5, errs
    assert max(moments) < 1e-3, moments
