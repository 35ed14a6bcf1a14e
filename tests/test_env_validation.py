"""The environments refuse bad arguments at the edge with one clear line (issue 17 item 4): seeds, reset masks and
env ids, options, actions (dtype, shape, device, grad), the constructor's device and counts, calls after close().
Each case is one that raised a raw Python/NumPy/torch error or was silently reinterpreted before."""
import numpy as np
import pytest
import torch

from flexwarp.envs import TwoLinkEnv
from flexwarp.envs.validation import EnvClosedError, check_action, check_env_ids, check_seed
from flexwarp.errors import InputError


@pytest.fixture(scope="module")
def env():
    e = TwoLinkEnv(3, model="RR", device="cpu", seed=0)
    e.reset(seed=0)
    return e


def _refused(fn, *words):
    with pytest.raises(InputError) as e:
        fn()
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg
    return msg


BAD_SEEDS = [2**64, -1, float("nan"), 1.5, 1.0, "1", [1], True, np.bool_(True), 1 + 0j, torch.ones(2, 2)]


@pytest.mark.parametrize("seed", BAD_SEEDS, ids=[repr(s) for s in BAD_SEEDS])
def test_bad_seeds_are_refused(env, seed):
    _refused(lambda: env.reset(seed=seed), "seed", "[0, 2**64)")
    _refused(lambda: check_seed(seed), "seed")


def test_seeds_in_range_are_taken_as_given(env):
    assert check_seed(None) is None and check_seed(np.uint64(2**64 - 1)) == 2**64 - 1
    o1, _ = env.reset(seed=2**64 - 1)  # the largest seed works, and reseeding repeats the targets
    t1 = env.target.clone()
    env.reset(seed=2**64 - 1)
    assert torch.equal(t1, env.target)
    env.reset(seed=np.int64(5))
    t5 = env.target.clone()
    env.reset(seed=5)
    assert torch.equal(t5, env.target)


@pytest.mark.parametrize("ids, words", [
    ([-1], ["env_ids", "0..2", "-1"]), ([3], ["env_ids", "3"]), ([1, 1], ["distinct"]), ([1.0], ["integer ids"]),
    ("1", ["integer ids"]), (torch.tensor([0.5]), ["integer ids"]), (np.array([True, False, True]), ["integer ids"]),
    ([[0, 1]], ["integer ids"]),
])
def test_bad_env_ids_are_refused(env, ids, words):
    _refused(lambda: env.reset(options={"env_ids": ids}), *words)


def test_good_env_ids_reset_exactly_those_rows(env):
    m = check_env_ids(np.array([0, 2]), 3, "cpu")
    assert m.tolist() == [True, False, True]
    assert check_env_ids(torch.tensor([1]), 3, "cpu").tolist() == [False, True, False]
    assert check_env_ids(2, 3, "cpu").tolist() == [False, False, True]
    _, info = env.reset(options={"env_ids": [2]})
    assert info["_reset"].tolist() == [False, False, True]


@pytest.mark.parametrize("mask, words", [
    ("abc", ["reset_mask", "bool"]), (np.array(["a", "b", "c"]), ["bool"]), (np.ones(3, int), ["bool"]),
    (np.ones((3, 1), bool), ["shape (3,)"]), (np.ones(4, bool), ["shape (3,)"]), (torch.ones(3), ["bool tensor"]),
    (torch.ones(3, dtype=torch.bool, device="meta"), ["device"]),
])
def test_bad_masks_are_refused(env, mask, words):
    _refused(lambda: env.reset(options={"reset_mask": mask}), *words)


def test_bad_options_are_refused(env):
    _refused(lambda: env.reset(options=[1]), "options", "dict")
    _refused(lambda: env.reset(options={"mask": np.ones(3, bool)}), "unknown key 'mask'")
    _refused(lambda: env.reset(options={"reset_mask": np.ones(3, bool), "env_ids": [0]}), "both")
    _, info = env.reset(options={"reset_mask": [False, True, False]})  # a list of bools is a mask
    assert info["_reset"].tolist() == [False, True, False]


BAD_ACTIONS = [
    ("a", ["real floating"]), (None, ["None"]), (torch.zeros(3, 2, dtype=torch.complex64), ["complex64"]),
    (np.zeros((3, 2), complex), ["complex"]), (torch.zeros(3, 2, dtype=torch.int64), ["int64"]),
    ([["a", "b"]] * 3, ["real floating"]), (torch.zeros(3, 3), ["shape (3, 2)"]), (torch.zeros(6), ["shape"]),
    (torch.zeros(3, 2, requires_grad=True), ["require grad"]), (torch.zeros(3, 2, device="meta"), ["device"]),
    ([[0, 0]] * 3, ["real floating"]),
]


@pytest.mark.parametrize("action, words", BAD_ACTIONS, ids=[str(i) for i in range(len(BAD_ACTIONS))])
def test_bad_actions_are_refused(env, action, words):
    before = env.state.q.numpy().copy()
    _refused(lambda: env.step(action), "actions", *words)
    np.testing.assert_array_equal(env.state.q.numpy(), before)  # nothing stepped


def test_good_actions_and_the_grad_switch(env):
    env.step(np.zeros((3, 2), np.float32))
    env.step([[0.0, 0.0]] * 3)
    env.step(torch.zeros(3, 2, dtype=torch.float64))
    a = torch.zeros(3, 2, requires_grad=True)
    assert check_action(a, (3, 2), "cpu", allow_grad=True) is a  # the one switch a gradient option turns on


@pytest.mark.parametrize("kw, words", [
    (dict(device="cuda:7"), ["device 'cuda:7' is not available"]), (dict(device="tpu"), ["device 'tpu'"]),
    (dict(device=5), ["device", "5"]), (dict(num_envs=True), ["num_envs", "integer >= 1"]),
    (dict(num_envs=2.0), ["num_envs"]), (dict(seed=1.5), ["seed"]), (dict(init_noise="x"), ["init_noise"]),
    (dict(init_noise=float("nan")), ["init_noise"]), (dict(state_bound=0.0), ["state_bound", "> 0"]),
    (dict(success_radius=-1.0), ["success_radius"]), (dict(substeps=0), ["substeps"]),
    (dict(action_weight=1j), ["action_weight"]),
])
def test_bad_constructor_arguments_are_refused(kw, words):
    args = dict(num_envs=2, model="RR", device="cpu")
    args.update(kw)
    _refused(lambda: TwoLinkEnv(**args), *words)


def test_calls_after_close_are_refused():
    e = TwoLinkEnv(1, model="RR", device="cpu", seed=0)
    e.reset(seed=0)
    e.step(torch.zeros(1, 2))
    e.close()
    for call in (lambda: e.step(torch.zeros(1, 2)), lambda: e.reset(), e.observe):
        with pytest.raises(EnvClosedError, match="is closed"):
            call()
    e.close()  # closing twice stays harmless
