"""The rollout as a torch.autograd.Function: gradients against central differences of the full simulation, a torch
optimiser lowering a trajectory cost, and the environment's differentiable rollout of torque actions."""
import numpy as np
import pytest
import torch
from derivative_cases import TIGHT, arm, central_fd, crank_targets, four_bar, tendon_arm

from flexwarp.derivatives import JointCoord, NodePoint, Param, Rollout, sensitivities, vjp
from flexwarp.derivatives.torch_rollout import TorchRollout, rollout_torch
from flexwarp.envs import TwoLinkEnv

PARAMS = [Param.scale("elem_stiffness"), Param.scale("node_mass")]


def arm_case(device, steps=10):
    b, hd = arm(drive_amplitude=1.0, drive_duration=0.3)
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, [NodePoint(hd.tip_node, tuple(hd.tip_offset)), JointCoord(0)], params=PARAMS,
                 initialize=True)
    u = torch.full((1, steps, 1), 0.05, dtype=torch.float64, requires_grad=True)
    th = torch.zeros((1, 2), dtype=torch.float64, requires_grad=True)
    return ro, state, u, th


def torch_loss(y):
    w = torch.linspace(0.5, 1.5, y.shape[1], dtype=torch.float64)
    return (w[None, :, None] * (y[..., :3] - torch.tensor([2.9, 0.4, 0.0], dtype=torch.float64)) ** 2).sum() \
        + 3.0 * (y[..., 3] ** 2).sum()


def test_backward_matches_finite_differences(device):
    """loss(rollout(u, theta)).backward() against central differences of the same loss of the full simulation."""
    ro, state, u, th = arm_case(device)
    loss = torch_loss(rollout_torch(ro, state, u, th))
    loss.backward()

    def total(uu, tt):
        with torch.no_grad():
            return float(torch_loss(rollout_torch(ro, state, torch.as_tensor(uu), torch.as_tensor(tt))))
    u0, t0 = u.detach().numpy(), th.detach().numpy()
    gu, gt = u.grad.numpy(), th.grad.numpy()
    for n in (0, 4, 9):
        fd = central_fd(lambda x: total(x, t0), u0, (0, n, 0), 1e-4)
        assert abs(fd - gu[0, n, 0]) < 1e-6 * np.abs(gu).max()
    for k in range(2):
        fd = central_fd(lambda x: total(u0, x), t0, (0, k), 1e-4)
        assert abs(fd - gt[0, k]) < 1e-6 * np.abs(gt).max()


def test_optimiser_lowers_a_trajectory_cost_through_the_rollout(device):
    """Adam on the amplitude of a smooth crank-target profile of the four-bar (TorchRollout module, the chain rule
    through torch) moves the coupler midpoint onto the point reached with amplitude 0.3."""
    b, cp = four_bar()
    model, state = b.finalize(device=device)
    sim = TorchRollout(Rollout(model, TIGHT, [NodePoint(cp.nodes[1])], forces=None), state)
    shape = torch.as_tensor(crank_targets(1, 8, rate=1.0))
    with torch.no_grad():
        goal = sim(0.3 * shape)[:, -1]
    amp = torch.zeros((), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([amp], lr=0.05)
    costs = []
    for _ in range(8):
        opt.zero_grad()
        c = 1e4 * ((sim(amp * shape)[:, -1] - goal) ** 2).sum()
        c.backward()
        opt.step()
        costs.append(float(c.detach()))
    assert costs[-1] < 0.05 * costs[0]


def test_env_differentiable_rollout_of_torque_actions(device):
    """TwoLinkEnv: step() accepts actions that require grad; differentiable_rollout's gradient w.r.t. the actions
    matches central differences, and the env's state is untouched by it."""
    env = TwoLinkEnv(2, model="FF", elements=1, control="torque", dt=0.01, substeps=2, device=device, seed=0)
    env.reset(seed=0)
    a = torch.full((2, env.num_act), 0.3, dtype=torch.float64, requires_grad=True)
    env.step(a)  # accepted (not differentiated)
    pose0 = env.state.pose.numpy().copy()
    acts = torch.tensor(np.random.default_rng(0).uniform(-2, 2, (2, 10, env.num_act)), requires_grad=True)
    tip = env.differentiable_rollout(acts)
    assert tip.shape == (2, 10, 3)
    loss = (tip[:, -1, 1] ** 2).sum() + tip[:, :, 1].sum()
    loss.backward()
    np.testing.assert_array_equal(env.state.pose.numpy(), pose0)

    def total(x):
        with torch.no_grad():
            t = env.differentiable_rollout(torch.as_tensor(x))
            return float((t[:, -1, 1] ** 2).sum() + t[:, :, 1].sum())
    x0, g = acts.detach().numpy(), acts.grad.numpy()
    for idx in [(0, 0, 0), (1, 2, 1), (0, 7, 1), (1, 9, 0)]:
        fd = central_fd(total, x0, idx, 1e-3)
        assert abs(fd - g[idx]) < 1e-6 * np.abs(g).max()
    with pytest.raises(Exception, match="torque"):
        TwoLinkEnv(1, model="RR", control="position", device=device).differentiable_rollout(acts[:1])


@pytest.mark.parametrize("scene", ["arm", "four_bar", "tendon_arm"])
def test_torch_backend_matches_numpy_backend(scene, device):
    """backend="torch" (dense matrices on the model's device, torch solves) gives the NumPy backend's sensitivities
    and adjoint gradients to round-off."""
    if scene == "arm":
        b, hd = arm(drive_amplitude=1.0, drive_duration=0.3)
        outputs, kw, u = [NodePoint(hd.tip_node, tuple(hd.tip_offset)), JointCoord(0)], {}, None
    elif scene == "four_bar":
        b, cp = four_bar()
        outputs, kw, u = [NodePoint(cp.nodes[1])], dict(forces=None), crank_targets(1, 8)
    else:
        b, beam = tendon_arm()
        outputs, kw, u = [NodePoint(beam.last)], {}, None
    model, state = b.finalize(device=device)
    res = {}
    for backend in ("numpy", "torch"):
        ro = Rollout(model, TIGHT, outputs, params=PARAMS, initialize=True, backend=backend, **kw)
        y, dy, _ = sensitivities(ro, state, u, steps=8)
        g = np.linspace(-1.0, 1.0, y.size).reshape(y.shape)
        _, tape = ro.run(state, u, steps=8)
        gu, gth, mu0 = vjp(ro, tape, g)
        res[backend] = (dy, gu, gth, mu0)
    for a, b_ in zip(res["numpy"], res["torch"]):
        np.testing.assert_allclose(b_, a, rtol=1e-9, atol=1e-10 * max(np.abs(a).max(), 1e-300))
