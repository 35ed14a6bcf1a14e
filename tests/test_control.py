"""flexwarp.control: rollouts from the plants' state, MPPI, adjoint MPC, PD baseline, input checks."""
from dataclasses import fields

import numpy as np
import pytest
import torch

from flexwarp.control import (
    MPPI,
    AdjointOptimiser,
    Arm,
    ArmConfig,
    CostWeights,
    NodeMap,
    PDController,
    Replicator,
    Rollouts,
    Task,
    inverse_kinematics,
    mppi_update,
    node_map,
    run_closed_loop,
)
from flexwarp.errors import InputError


def _plant(device, elements=4, batch=2, steps=5):
    """FF plant, instances moved apart by different joint forces."""
    plant = Arm(ArmConfig(elements=elements, h=2e-3), batch, device)
    plant.static_start([0.1, 0.0])  # a bent elbow is held by a reaction in the static start
    f = torch.tensor([[5.0, -2.0], [-3.0, 4.0], [1.0, 1.0]][:batch], dtype=torch.float64)
    for _ in range(steps):
        plant.views["joint_force"][:, :2] = f.to(plant.views["q"].device)
        plant.sim.step(plant.state)
    return plant


def test_replication_is_bitwise_and_steps_like_the_plant(device):
    plant = _plant(device)
    ro = Rollouts(plant, plant.cfg, 3)
    ro.start()
    for f in fields(plant.state):
        a, b = getattr(plant.state, f.name).numpy(), getattr(ro.arm.state, f.name).numpy()
        assert np.array_equal(np.repeat(a, 3, axis=0), b, equal_nan=True), f.name
    force = torch.tensor([[2.0, 1.0], [-1.0, 0.5]], dtype=torch.float64, device=plant.views["q"].device)
    for _ in range(3):
        plant.views["joint_force"][:, :2] = force
        ro.force_t[:, :2] = force.repeat_interleave(3, dim=0)
        plant.sim.step(plant.state)
        ro.arm.sim.step(ro.arm.state)
    for name in ("pose", "q", "v", "vdot", "a", "lam"):
        a, b = getattr(plant.state, name).numpy(), getattr(ro.arm.state, name).numpy()
        assert np.array_equal(np.repeat(a, 3, axis=0), b), name


def test_node_map_to_a_coarser_mesh_copies_the_material_points(device):
    plant = _plant(device, elements=4)
    ctrl = Arm(ArmConfig(elements=2, h=1e-2, payload=1.2), 2 * 2, device)
    nmap = node_map(plant, ctrl)
    Replicator(plant.state, ctrl.state, 2, NodeMap.nodes(plant.state, ctrl.state, nmap, 2))(plant.state, ctrl.state)
    pp, pc = plant.state.pose.numpy(), ctrl.state.pose.numpy()
    np.testing.assert_array_equal(np.repeat(pp[:, nmap], 2, axis=0), pc)
    vp, vc = plant.state.v.numpy(), ctrl.state.v.numpy()
    nnp, nnc = plant.model.n_node, ctrl.model.n_node
    np.testing.assert_array_equal(np.repeat(vp[:, 6 * nnp:], 2, axis=0), vc[:, 6 * nnc:])
    np.testing.assert_array_equal(np.repeat(plant.tip(), 2, axis=0), ctrl.tip())
    assert list(nmap) == [0, 2, 4, 5, 7, 9]  # link 1 nodes 0..4, link 2 nodes 5..9 of the plant


def test_mppi_update_matches_the_gaussian_closed_form():
    """u = u0 + eps, eps ~ N(0, s^2 I), weights exp(-J/lam), J = (u - a)^T A (u - a): the weighted mean tends to
    (I/s^2 + 2A/lam)^-1 (u0/s^2 + 2A a/lam)."""
    g = torch.Generator().manual_seed(1)
    p, k, h, m = 2, 200_000, 2, 2
    s, lam = 0.7, 2.0
    u0 = torch.tensor([[[0.3, -0.2], [0.0, 0.5]], [[-1.0, 0.0], [0.2, 0.1]]], dtype=torch.float64)
    a = torch.tensor([[[1.0, 0.5], [-0.5, 0.0]], [[0.0, 1.0], [1.0, -1.0]]], dtype=torch.float64)
    diag = torch.tensor([[0.5, 1.0], [2.0, 0.25]], dtype=torch.float64)
    eps = s * torch.randn((p, k, h, m), generator=g, dtype=torch.float64)
    cost = (diag * (u0[:, None] + eps - a[:, None]) ** 2).sum(dim=(2, 3))
    got = mppi_update(u0, eps, cost, lam)
    prec = 1 / s**2 + 2 * diag / lam
    want = (u0 / s**2 + 2 * diag * a / lam) / prec
    # standard error of a weighted mean ~ posterior sd / sqrt(effective samples)
    assert torch.max(torch.abs(got - want)) < 5 * torch.max(prec**-0.5) / np.sqrt(k / 4)
    w = torch.softmax(-cost / lam, dim=1)  # the exact finite-sample weighted mean
    torch.testing.assert_close(got, u0 + torch.einsum("pk,pkhm->phm", w, eps), rtol=1e-12, atol=1e-12)


def test_mppi_lowers_the_rollout_cost(device):
    plant = _plant(device, batch=1, steps=0)
    ro = Rollouts(plant, ArmConfig(elements=2, h=1e-2), 16, CostWeights(effort=0.0))
    mp = MPPI(ro, horizon=3, hold=2, sigma=(10.0, 5.0), u_limit=(40.0, 20.0), seed=3)
    tg = torch.zeros((1, 6, 3), dtype=torch.float64, device=mp.u_nom.device)
    tg[..., 0], tg[..., 1] = 1.0, 2.5
    c0 = ro.evaluate(torch.zeros((1, 16, 3, 2), dtype=torch.float64, device=tg.device), tg, 2)[0, 0].item()
    for _ in range(4):
        mp.u_nom = torch.cat([mp.u_nom[:, :1], mp.u_nom[:, :-1]], dim=1)  # undo the shift: same problem again
        mp(tg)
    u = torch.cat([mp.u_nom[:, -1:], mp.u_nom[:, :-1]], dim=1)[:, None].expand(1, 16, 3, 2).contiguous()
    assert ro.evaluate(u, tg, 2)[0, 0].item() < c0


def _optimiser(device, hold=2, horizon=3):
    arm = Arm(ArmConfig(elements=2, h=1e-2), 1, device)
    arm.static_start([0.3, 0.0])
    opt = AdjointOptimiser(arm, CostWeights(), hold, (40.0, 20.0))
    tg = np.zeros((1, horizon * hold, 3))
    tg[..., 0], tg[..., 1] = 1.0, 2.5
    return arm, opt, tg


def test_adjoint_mpc_gradient_against_finite_differences_and_device_cost(device):
    arm, opt, tg = _optimiser(device)
    rng = np.random.default_rng(0)
    u = rng.normal(0, 5.0, (1, 3, 2))
    du = rng.normal(0, 1.0, u.shape)
    j, g = opt.value_grad(arm.state, u, tg)
    e = 1e-4
    jp, _ = opt.value_grad(arm.state, u + e * du, tg)
    jm, _ = opt.value_grad(arm.state, u - e * du, tg)
    fd = (jp - jm) / (2 * e)
    assert abs(fd[0] - (g * du).sum()) < 1e-6 * abs(fd[0])
    # the device stage-cost kernel scores the same sequence alike (solver tolerances differ: 1e-7)
    plant = Arm(ArmConfig(elements=2, h=1e-2), 1, device)
    plant.static_start([0.3, 0.0])
    ro = Rollouts(plant, ArmConfig(elements=2, h=1e-2), 1)
    uc = torch.as_tensor(u[:, None], device=ro.cost_t.device)
    c = ro.evaluate(uc, torch.as_tensor(tg, device=ro.cost_t.device), 2)[0, 0].item()
    assert abs(c - j[0]) < 1e-7 * abs(j[0])


def test_adjoint_descent_reduces_the_cost(device):
    arm, opt, tg = _optimiser(device, hold=4, horizon=5)
    tg[...] = arm.tip()[0] + np.array([0.0, 0.2, 0.0])  # a target the horizon can reach
    u = np.zeros((1, 5, 2))
    j0, _ = opt.value_grad(arm.state, u, tg)
    _, best, jb = opt.descend(arm.state, u, tg, 5)
    assert jb[0] < 0.8 * j0[0] and np.all(np.abs(best) <= np.array([40.0, 20.0]))


def test_pd_baseline_reaches_the_target_on_the_rr_arm(device):
    plant = Arm(ArmConfig(model="RR", elements=1, h=1e-2, payload=1.0), 1, device)
    task = Task("payload", goal=(0.8, 2.2), duration=8.0)
    plant.static_start(task.q0)
    tr = run_closed_loop(plant, PDController(plant, task, (60.0, 30.0), (20.0, 8.0), (40.0, 20.0)), task, 0.05)
    err = np.linalg.norm(tr.tip[:, 0, :2] - np.array(task.goal), axis=1)
    assert err[-1] < 5e-3 and err[-1] < 0.2 * err[tr.t.size // 2], (err[-1], err[tr.t.size // 2])
    q = inverse_kinematics(np.array([task.goal]), 1.5, 1.5)
    np.testing.assert_allclose(plant.rigid_tip(q)[0, :2], task.goal, atol=1e-12)


def test_bad_input_gives_one_line_errors(device):
    plant = _plant(device, batch=1, steps=0)
    other = Arm(ArmConfig(elements=3, h=1e-2), 2, device)
    cases = [
        (lambda: Replicator(plant.state, other.state, 3), "plants x rollouts"),
        (lambda: Replicator(plant.state, other.state, 0), "integer >= 1"),
        (lambda: node_map(plant, other), "multiple"),
        (lambda: Task("jump").check(3.0), "kind"),
        (lambda: Task("payload", goal=(4.0, 0.0)).check(3.0), "out of reach"),
        (lambda: Arm(ArmConfig(h=-1.0), 1, device), "time step"),
        (lambda: CostWeights(track=-1.0).check(), "track"),
        (lambda: MPPI(Rollouts(plant, plant.cfg, 2), 2, 1, (1, 1), (1, 1), temperature=0.0), "temperature"),
        (lambda: Rollouts(plant, plant.cfg, 2).evaluate(torch.zeros((1, 3, 2, 2)), torch.zeros((1, 2, 3)), 1),
         "shape"),
    ]
    for fn, words in cases:
        with pytest.raises(InputError, match=words) as ei:
            fn()
        assert "\n" not in str(ei.value)


def test_example_cli_rejects_a_bad_method(tmp_path, capsys):
    from flexwarp.control.example_cli import main

    assert main("x", Task(), 1.0, ["--methods", "mppi,nope", "--out", str(tmp_path / "o")]) == 2
    out = capsys.readouterr().out.strip()
    assert out.startswith("error: --methods") and "\n" not in out


def test_soft_arm_rollouts_start_on_the_plant_and_mppi_clips_tensions(device):
    from flexwarp.control.soft_arm_mpc import SoftArm, SoftConfig, SoftRollouts

    plant = SoftArm(SoftConfig(elements=4, h=1e-2), 1, device)
    plant.tension.copy_(torch.tensor([[50.0, 0.0, 0.0, 0.0]], dtype=torch.float64))
    for _ in range(3):
        plant.sim.step(plant.state)
    ro = SoftRollouts(plant, SoftConfig(elements=2, h=1e-2), 3, t_max=100.0)
    ro.replicate(plant.state, ro.arm.state)
    np.testing.assert_array_equal(np.repeat(plant.state.pose.numpy()[:, [0, 2, 4]], 3, axis=0),
                                  ro.arm.state.pose.numpy())
    mp = MPPI(ro, 2, 2, 50.0, 100.0, u_min=0.0)
    tg = torch.zeros((1, 4, 3), dtype=torch.float64, device=mp.u_nom.device)
    u0 = mp(tg)
    assert u0.shape == (1, 4) and torch.all((u0 >= 0) & (u0 <= 100.0))
    with pytest.raises(InputError, match="multiple"):
        SoftRollouts(plant, SoftConfig(elements=3), 2, t_max=100.0)
