"""Torch batched environments (flexwarp.envs): gymnasium spaces and vector-env API, seeding, partial resets,
clipping, containment of a diverging instance, equality with the plain simulator and Warp/torch memory sharing.
Small batches only."""
import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from flexwarp.envs import CONTROL_MODES, FAILURE_NAMES, ManipulatorEnv, TwoLinkEnv, two_link_scene
from flexwarp.kernels.codes import Status
from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions


def random_actions(env, steps, seed):
    g = torch.Generator().manual_seed(seed)
    lim = env.action_limit.cpu()
    shape = (env.num_envs, env.num_act)
    return [(2 * torch.rand(shape, generator=g, dtype=torch.float64) - 1) * lim for _ in range(steps)]


@pytest.mark.parametrize("control", CONTROL_MODES)
def test_shapes_dtypes_and_spaces(control, device):
    env = TwoLinkEnv(3, model="FF", elements=1, control=control, device=device, seed=0)
    obs, info = env.reset()
    assert env.obs_dim == 2 * 2 + 12 and env.num_act == 2
    assert obs.shape == (3, env.obs_dim) and obs.dtype == torch.float32
    assert env.observation_space.shape == (3, env.obs_dim) and env.single_observation_space.shape == (env.obs_dim,)
    assert env.action_space.shape == (3, 2) and env.single_action_space.shape == (2,)
    assert env.single_action_space.dtype == np.float32
    assert np.allclose(env.single_action_space.high, env.action_limit.cpu().numpy())
    assert sum(s.stop - s.start for s in env.obs_slices.values()) == env.obs_dim
    assert torch.equal(obs[:, env.obs_slices["target"]], info["target"].float())
    a = torch.as_tensor(np.stack([env.single_action_space.sample() for _ in range(3)]))
    obs, rew, term, trunc, info = env.step(a)
    assert obs.shape == (3, env.obs_dim) and obs.dtype == torch.float32 and torch.isfinite(obs).all()
    assert rew.shape == (3,) and rew.dtype == torch.float32
    assert term.shape == trunc.shape == (3,) and term.dtype == trunc.dtype == torch.bool
    assert info["failure"].shape == (3,) and len(info["failure_reason"]) == 3 and not info["_failure"].any()
    env64 = TwoLinkEnv(2, model="RR", obs_dtype=torch.float64, device=device, seed=0)
    assert env64.reset()[0].dtype == torch.float64


def test_seeding_gives_identical_rollouts(device):
    def rollout(seed):
        env = TwoLinkEnv(3, model="FF", elements=1, control="position", init_noise=0.3, max_episode_steps=3,
                         device=device)
        out = [env.reset(seed=seed)[0]]
        for a in random_actions(env, 5, 1):  # crosses an automatic reset (episodes of 3 steps)
            obs, r, _, trunc, _ = env.step(a)
            out += [obs, r]
        return out, trunc

    a, trunc = rollout(7)
    b, _ = rollout(7)
    c, _ = rollout(8)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not torch.equal(a[0], c[0])


def test_reset_of_chosen_environments_only(device):
    kw = dict(model="FF", elements=1, control="torque", init_noise=0.3, device=device, seed=3)
    env, ref = TwoLinkEnv(3, **kw), TwoLinkEnv(3, **kw)
    env.reset(seed=3)
    ref.reset(seed=3)
    acts = random_actions(env, 6, 2)
    for a in acts[:3]:
        env.step(a)
        ref.step(a)
    before = env.state.to_numpy()
    target = env.target.clone()
    obs, info = env.reset(options={"reset_mask": np.array([False, True, False])})
    after = env.state.to_numpy()
    for name in before:
        np.testing.assert_array_equal(after[name][[0, 2]], before[name][[0, 2]], err_msg=name)
    assert after["time"][1] == 0 and not np.array_equal(after["q"][1], before["q"][1])
    assert torch.equal(env.target[[0, 2]], target[[0, 2]]) and not torch.equal(env.target[1], target[1])
    assert info["_reset"].tolist() == [False, True, False]
    # the untouched instances go on exactly as without the reset (accelerations and multipliers kept)
    for a in acts[3:]:
        o1 = env.step(a)[0]
        o2 = ref.step(a)[0]
        assert torch.equal(o1[[0, 2]], o2[[0, 2]])
    env.reset(options={"env_ids": [2]})
    assert env.state.time.numpy()[2] == 0 and env.state.time.numpy()[0] > 0


def test_action_clipping(device):
    env = TwoLinkEnv(2, model="RR", control="torque", device=device, seed=0)  # torque limits (20, 5) N m
    env.reset()
    env.step(torch.tensor([[100.0, -100.0], [-3.0, 1.0]]))
    assert env.action_buffer.tolist() == [[20.0, -5.0], [-3.0, 1.0]]
    assert env.joint_force[:, :2].tolist() == [[20.0, -5.0], [-3.0, 1.0]]
    env = TwoLinkEnv(2, model="RR", control="position", action_limit=1.0, torque_limit=(4.0, 1.0), device=device,
                     seed=0)
    env.reset()
    env.step(torch.tensor([[10.0, -10.0], [0.5, 0.25]]))
    assert env.action_buffer.tolist() == [[1.0, -1.0], [0.5, 0.25]]
    assert (env.applied_torque.cpu().abs() <= torch.tensor([4.0, 1.0]) + 1e-15).all()
    env = TwoLinkEnv(1, model="RR", control="velocity", velocity_limit=0.5, device=device, seed=0)
    env.reset()
    env.step(torch.tensor([[3.0, -3.0]]))
    assert env.action_buffer.tolist() == [[0.5, -0.5]]


def test_diverging_instance_is_truncated_flagged_and_reset_others_bitwise_unchanged(device):
    kw = dict(model="FF", elements=1, control="torque", action_limit=1e9, device=device, seed=0)
    env, ref = TwoLinkEnv(3, **kw), TwoLinkEnv(3, **kw)
    obs0, _ = env.reset(seed=0)
    ref.reset(seed=0)
    acts = random_actions(ref, 6, 5)
    acts = [a.clamp(-2, 2) for a in acts]
    for k, a in enumerate(acts):
        wild = a.clone()
        if k == 2:
            wild[1] = torch.tensor([1e9, -1e9])  # a wild torque: Newton cannot follow it
        obs, rew, term, trunc, info = env.step(wild)
        obs_r, rew_r, _, trunc_r, _ = ref.step(a)
        assert torch.equal(obs[[0, 2]], obs_r[[0, 2]]) and torch.equal(rew[[0, 2]], rew_r[[0, 2]])
        s, sr = env.state.to_numpy(), ref.state.to_numpy()
        for name in ("pose", "q", "v", "vdot", "a", "lam", "time"):
            np.testing.assert_array_equal(s[name][[0, 2]], sr[name][[0, 2]], err_msg=name)
        if k == 2:
            assert info["_failure"].tolist() == [False, True, False] and info["failure"][1] != 0
            assert info["failure_reason"][1] != "" and info["failure_reason"][0] == ""
            assert info["failure_reason"][1] == FAILURE_NAMES[int(info["failure"][1])]
            assert trunc.tolist() == [False, True, False] and not term.any()
            assert rew[1] == -env.failure_penalty
            assert info["_final_obs"][1] and torch.isfinite(info["final_obs"][1]).all()
            # reset in the same step: back at the initial state, new target
            assert s["time"][1] == 0 and s["frozen"][1] == 0 and s["status"][1] == 0
            np.testing.assert_array_equal(s["pose"][1], env._template.pose.numpy()[1])
            assert torch.equal(obs[1, :4], obs0[1, :4])
        else:
            assert not info["_failure"].any()
    # a non-finite action is contained the same way
    a = acts[0].clone()
    a[0] = float("nan")
    _, _, _, trunc, info = env.step(a)
    assert info["_failure"].tolist() == [True, False, False] and trunc[0]


@pytest.mark.parametrize("control", ["torque", "position"])
def test_matches_plain_simulator(control, device):
    """Same actions through the env and through builder -> finalize -> GeneralizedAlpha by hand."""
    env = TwoLinkEnv(2, model="FF", elements=1, control=control, settle=False, dt=0.01, substeps=2, device=device,
                     seed=0)
    env.reset(seed=0)
    scene = two_link_scene(model="FF", elements=1)
    model, state = scene.builder.finalize(batch=2, device=device)
    kp, kd, tl = env.kp.cpu().numpy(), env.kd.cpu().numpy(), env.torque_limit.cpu().numpy()
    if control != "torque":
        d = model.joint_damping.numpy()
        d[:, :, 0] += kd
        model.joint_damping.assign(d)
    sim = GeneralizedAlpha(model, SolverOptions(dt=0.01, rho_inf=0.5))
    sim.initialize(state)
    nn = model.n_node
    for a in random_actions(env, 5, 9):
        obs = env.step(a)[0]
        an = a.numpy()
        for _ in range(2):
            if control == "torque":
                f = an
            else:
                q, qd = state.q.numpy(), state.v.numpy()[:, 6 * nn : 6 * nn + 2]
                f = np.clip(kp * (an - q) - kd * qd, -tl, tl) + kd * qd
            state.joint_force.assign(f)
            sim.step(state)
        for name in ("pose", "q", "v", "lam"):
            np.testing.assert_array_equal(getattr(env.state, name).numpy(), getattr(state, name).numpy(), err_msg=name)
        tip = state.pose.numpy()[:, scene.tip_node, :3, 3]
        np.testing.assert_array_equal(obs[:, env.obs_slices["tip"]].cpu().numpy(), tip.astype(np.float32))


def test_warp_and_torch_share_memory(device):
    env = TwoLinkEnv(2, model="RR", device=device, seed=0)
    env.reset()
    jf = env.joint_force
    assert jf.data_ptr() == env.state.joint_force.ptr
    jf[1, 0] = 3.5  # torch -> Warp
    assert env.state.joint_force.numpy()[1, 0] == 3.5
    env.state.joint_force.fill_(0.0)  # Warp -> torch
    assert jf[1, 0] == 0.0
    env.action_buffer[0, 1] = -1.25
    assert env.action_buffer_wp.numpy()[0, 1] == -1.25 and env.action_buffer_wp.ptr == env.action_buffer.data_ptr()
    pose = env._views["pose"]
    assert pose.shape == (2, env.model.n_node, 4, 4) and pose.data_ptr() == env.state.pose.ptr
    before = pose[0, 0, 0, 3].item()
    env.step(torch.tensor([[5.0, 0.0], [5.0, 0.0]]))
    assert pose[0, 0, 0, 3].item() != before  # the view follows the solver's in-place updates


def test_time_limit_final_obs_and_episode_info(device):
    env = TwoLinkEnv(2, model="RR", control="torque", max_episode_steps=2, device=device, seed=1)
    obs0, _ = env.reset(seed=1)
    a = torch.tensor([[10.0, 2.0], [10.0, 2.0]])
    _, _, _, trunc, info = env.step(a)
    assert not trunc.any() and "final_obs" not in info
    obs, _, term, trunc, info = env.step(a)
    assert trunc.all() and not term.any() and info["_final_obs"].all()
    assert info["episode"]["l"].tolist() == [2, 2]
    assert not torch.equal(info["final_obs"][:, :4], obs[:, :4])
    assert torch.equal(obs[:, :4], obs0[:, :4])  # same-step autoreset: back to the initial joint state
    assert env.episode_length.tolist() == [0, 0]


def test_user_reward_and_success_termination(device):
    env = TwoLinkEnv(2, model="RR", control="torque", reward_fn=lambda t, a: -2.0 * t["distance"], success_radius=10.0,
                     device=device, seed=0)
    env.reset()
    _, rew, term, trunc, info = env.step(torch.zeros(2, 2))
    assert torch.allclose(rew, -2.0 * info["distance"])
    assert term.all() and not trunc.any()  # every target lies within 10 m


def test_rigid_arm_has_no_deflection_and_position_control_tracks(device):
    env = TwoLinkEnv(2, model="RR", control="position", dt=0.02, substeps=2, obs_dtype=torch.float64, device=device,
                     seed=0)
    env.reset()
    goal = torch.tensor([[0.4, -0.3], [-0.2, 0.5]], dtype=torch.float64, device=env.device)
    for _ in range(75):  # 3 s
        obs, _, _, _, info = env.step(goal)
    assert info["deflection"].abs().max() < 1e-8
    assert torch.allclose(obs[:, env.obs_slices["q"]], goal, atol=0.02)


def test_flexible_arm_settles_and_deflects(device):
    env = TwoLinkEnv(2, model="FF", elements=2, control="torque", obs_dtype=torch.float64, device=device, seed=0)
    obs, _ = env.reset()
    defl = obs[:, env.obs_slices["deflection"]]
    assert defl[:, 2].max() < -0.01  # sag under gravity
    assert np.abs(env.state.vdot.numpy()).max() < 1e-6  # settled: starts at rest in static equilibrium
    assert env.settle and env.settle_failures == 0
    obs, *_ = env.step(torch.tensor([[20.0, 5.0], [0.0, 0.0]]))
    assert obs[0, env.obs_slices["qd"]].abs().min() > 0 and obs[1, env.obs_slices["qd"]].abs().max() < 1e-6


def test_builder_function_scene(device):
    """ManipulatorEnv from a builder function: the seed two-link scene, joint 1 driven, joint 2 actuated."""
    env = ManipulatorEnv(lambda: two_link(model="RR"), 2, control="torque", torque_limit=1.0, device=device, seed=0)
    obs, _ = env.reset()
    assert env.num_act == 1 and obs.shape == (2, 2 * 1 + 12)
    obs, *_ = env.step(torch.tensor([[1.0], [-1.0]]))
    assert torch.isfinite(obs).all() and env.state.time.numpy()[0] > 0



@pytest.mark.parametrize("obs_dtype", [torch.float32, torch.float64])
def test_spaces_are_gymnasium_boxes(obs_dtype, device):
    env = TwoLinkEnv(3, model="FF", elements=1, control="position", obs_dtype=obs_dtype, device=device, seed=0)
    np_dtype = np.float32 if obs_dtype == torch.float32 else np.float64
    for space in (env.single_observation_space, env.observation_space, env.single_action_space, env.action_space):
        assert type(space) is Box and space.dtype == np_dtype
    assert env.single_observation_space.shape == (env.obs_dim,) and env.observation_space.shape == (3, env.obs_dim)
    assert env.single_action_space.shape == (2,) and env.action_space.shape == (3, 2)
    assert env.observation_space == batch_space(env.single_observation_space, 3)
    assert env.action_space == batch_space(env.single_action_space, 3)
    lim = env.action_limit.cpu().numpy().astype(np_dtype)
    np.testing.assert_array_equal(env.single_action_space.high, lim)
    np.testing.assert_array_equal(env.single_action_space.low, -lim)
    np.testing.assert_array_equal(env.action_space.high, np.tile(lim, (3, 1)))
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs.cpu().numpy())
    assert not env.observation_space.contains(obs[:2].cpu().numpy())  # wrong batch size
    env.single_action_space.seed(0)
    x = env.single_action_space.sample()
    assert x.shape == (2,) and env.single_action_space.contains(x)
    assert not env.single_action_space.contains(np.array([2 * lim[0], 0.0], dtype=np_dtype))
    env.action_space.seed(1)
    a = env.action_space.sample()
    assert env.action_space.contains(a)
    obs, *_ = env.step(a)  # a NumPy action from the space is accepted
    assert env.observation_space.contains(obs.cpu().numpy())


@pytest.mark.parametrize("control", CONTROL_MODES)
def test_no_warning_from_construction_reset_and_step(control, device):
    """gymnasium warns when a Box's bounds lose precision; nothing here may warn."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for obs_dtype in (torch.float32, torch.float64):
            env = TwoLinkEnv(2, model="RF", elements=1, control=control, obs_dtype=obs_dtype, max_episode_steps=1,
                             device=device, seed=0)
            env.reset(seed=0)
            env.step(env.action_space.sample())  # ends the episodes: autoreset included
            env.close()


def test_gymnasium_vector_env_api(device):
    env = TwoLinkEnv(2, model="RR", control="torque", max_episode_steps=3, device=device, seed=0)
    assert isinstance(env, VectorEnv) and env.unwrapped is env and env.num_envs == 2
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert "num_envs=2" in repr(env)
    with pytest.raises(TypeError):
        env.reset(0)  # gymnasium's reset takes keyword arguments only
    obs, info = env.reset(seed=4)
    assert isinstance(env.np_random, np.random.Generator) and env.np_random_seed == 4
    assert torch.is_tensor(obs) and obs.device == torch.device(env.device) and isinstance(info, dict)
    out = env.step(torch.zeros(2, 2))
    assert len(out) == 5 and all(torch.is_tensor(x) and x.device == torch.device(env.device) for x in out[:4])
    assert isinstance(out[4], dict)
    # every key with a per-instance mask follows gymnasium's info convention: "key" and "_key" of (B,) entries
    assert out[4]["_failure"].dtype == torch.bool and out[4]["_failure"].shape == (2,)
    assert not env.closed
    env.close()
    assert env.closed
    env.close()  # a second close is a no-op


class _RewardsToNumpy(gymnasium.vector.VectorWrapper):
    """Hands reward, terminated and truncated on as NumPy arrays (what gymnasium's NumPy-based wrappers expect)."""

    def step(self, actions):
        obs, rew, term, trunc, info = self.env.step(actions)
        return obs, rew.cpu().numpy(), term.cpu().numpy(), trunc.cpu().numpy(), info


def test_gymnasium_episode_statistics_wrapper_agrees(device):
    """gymnasium's own RecordEpisodeStatistics (same-step autoreset read from the metadata) over the env records
    the same episode returns and lengths as the env's info["episode"]."""
    env = TwoLinkEnv(2, model="RR", control="torque", max_episode_steps=3, obs_dtype=torch.float64, device=device,
                     seed=0)
    wrapped = RecordEpisodeStatistics(_RewardsToNumpy(env), stats_key="gym_episode")
    assert wrapped.unwrapped is env and wrapped.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    wrapped.reset(seed=0)
    ends = 0
    for a in random_actions(env, 7, 3):
        info = wrapped.step(a)[4]
        if "episode" in info:
            ends += 1
            done = info["_episode"].cpu().numpy()
            np.testing.assert_array_equal(info["_gym_episode"], done)
            r = info["episode"]["r"].cpu().numpy()[done]
            np.testing.assert_allclose(info["gym_episode"]["r"][done], r, rtol=1e-12)
            np.testing.assert_array_equal(info["gym_episode"]["l"][done], info["episode"]["l"].cpu().numpy()[done])
            assert (r != 0).all()
    assert ends == 2 and wrapped.episode_count == 4


def test_failure_names_follow_solver_status():
    assert FAILURE_NAMES[0] == ""
    for s in Status:
        if s != Status.OK:
            assert FAILURE_NAMES[int(s)] == s.text
    assert len(set(FAILURE_NAMES.values())) == len(FAILURE_NAMES)
