"""Issue 14: one failed instance never touches the others' derivatives. Rollout(..., on_failure="nan") flags a
frozen or diverged instance (rollout.failed, tape.failed), gives it NaN outputs/gradients/sensitivities, and every
other instance's gradient (adjoint) and sensitivity (direct) equals its own solo batch-1 run, on the block
(structured) and the dense path (NumPy and torch), stored and checkpointed tapes; on_failure="raise" (default) still
refuses."""
import sys

import numpy as np
import pytest
from test_derivatives_independent import rollout_spring_chain, spring_chain

from flexwarp.derivatives import TrackingCost, gradient, sensitivities
from flexwarp.errors import InputError

N = 6
COST = TrackingCost(np.array([0.1, 0.0, 0.05, 0.02, 0.1]), weights=1.0, terminal=2.0)


def inputs(ro, state):
    """Different inputs per instance (so that a mixed-up row would show)."""
    u = ro.default_inputs(state, N) + 0.1
    return u + 0.05 * np.arange(u.shape[0])[:, None, None] * np.array([1.0, 0.2])


def solo(device, u_row, structured, **kw):
    model, state, n2 = spring_chain(device, batch=1)
    ro = rollout_spring_chain(model, n2, **kw)
    ro.jac.set_structured(structured)
    _, gu, gth, y = gradient(ro, state, COST, u_row[None])
    ys, dy, sx = sensitivities(ro, state, u_row[None])
    return gu[0], gth[0], y[0], dy[0], sx[0]


def batch_run(device, freeze=None, u_edit=None, structured=True, **kw):
    model, state, n2 = spring_chain(device, batch=3)
    ro = rollout_spring_chain(model, n2, on_failure="nan", **kw)
    if ro.jac.structured != structured:
        ro.jac.set_structured(structured)
    if freeze is not None:
        fr = state.frozen.numpy()
        fr[freeze] = 1
        state.frozen.assign(fr)
    u = inputs(ro, state)
    if u_edit is not None:
        u_edit(u)
    j, gu, gth, y = gradient(ro, state, COST, u)
    failed = ro.failed.copy()
    ys, dy, sx = sensitivities(ro, state, u)
    assert np.array_equal(ro.failed, failed)
    return u, failed, (gu, gth, y, dy, sx), j


def check_others(device, u, failed, res, structured, bad):
    assert failed.tolist() == [i == bad for i in range(3)]
    gu, gth, y, dy, sx = res
    for arr in (gu, gth, dy, sx):
        assert np.isnan(arr[bad]).all()
    for i in (set(range(3)) - {bad}):
        ref = solo(device, u[i], structured)
        for got, want in zip((gu[i], gth[i], y[i], dy[i], sx[i]), ref):
            assert np.all(np.isfinite(got))
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(np.abs(want).max(), 1e-300))


@pytest.mark.parametrize("structured", [True, False])
def test_frozen_from_start(device, structured):
    """Instance 1 frozen before the first step: instances 0 and 2 as alone, instance 1 NaN and flagged."""
    u, failed, res, j = batch_run(device, freeze=1, structured=structured)
    assert np.isnan(j[1]) and np.isfinite(j[[0, 2]]).all()
    assert np.isnan(res[2][1]).all()  # outputs of the frozen instance
    check_others(device, u, failed, res, structured, bad=1)


@pytest.mark.parametrize("structured", [True, False])
def test_diverges_mid_run(device, structured):
    """Instance 2 gets a 1e9 N m joint torque from step 3 on: Newton fails there (status non-OK); its outputs are
    finite before, NaN from step 3; instances 0 and 1 as alone, also with a checkpointed tape (recomputed)."""

    def kick(u):
        u[2, 3:, 1] = 1e9

    u, failed, res, _ = batch_run(device, u_edit=kick, structured=structured)
    y = res[2]
    assert np.isfinite(y[2, :3]).all() and np.isnan(y[2, 3:]).all()
    check_others(device, u, failed, res, structured, bad=2)
    _, failed_c, res_c, _ = batch_run(device, u_edit=kick, structured=structured, checkpoint=4)
    assert np.array_equal(failed_c, failed)
    for a, b in zip(res_c[:2], res[:2]):
        np.testing.assert_allclose(a[:2], b[:2], rtol=0, atol=1e-12 * np.abs(b[:2]).max())


@pytest.mark.parametrize("structured", [True, False])
def test_poisoned_step_matrix_stays_apart(device, structured):
    """A failed instance whose step record is garbage (NaN pose and increment): with it flagged (jac.skip), the
    block factor does not raise and the dense solve uses the identity; the others' solves are those of the clean
    record (bitwise: every operation is per instance)."""
    model, state, n2 = spring_chain(device, batch=3)
    ro = rollout_spring_chain(model, n2, on_failure="nan")
    ro.jac.set_structured(structured)
    _, tape = ro.run(state, inputs(ro, state))
    rec = tape.records[2]
    rhs = np.random.default_rng(0).standard_normal((3, model.n, 2))
    clean = [ro.jac.at(rec).solve(rhs), ro.jac.at(rec).solve_t(rhs)]
    bad = {k: v.copy() for k, v in rec.items()}
    bad["pose"][1], bad["xi"][1] = np.nan, np.nan
    ro.jac.skip = np.array([False, True, False])
    lin = ro.jac.at(bad)
    for got, want in zip([lin.solve(rhs), lin.solve_t(rhs)], clean):
        assert np.array_equal(got[[0, 2]], want[[0, 2]])
    ro.jac.skip = None
    with np.errstate(all="ignore"):
        try:
            lin = ro.jac.at(bad)
            poisoned = np.isnan(lin.solve(rhs)[1]).all()
        except np.linalg.LinAlgError:
            poisoned = True
    assert poisoned  # without the flag the garbage shows (raises or NaN): the test above is not vacuous


def test_torch_backend(device):
    """backend "torch" (dense, torch.linalg.solve with the identity for the failed): instance 1 frozen, instance 2
    failing at step 3; instance 0's gradient and sensitivities as on the NumPy backend's solo run."""
    pytest.importorskip("torch")

    def kick(u):
        u[2, 3:, 1] = 1e9

    u, failed, res, _ = batch_run(device, freeze=1, u_edit=kick, structured=False, backend="torch")
    assert failed.tolist() == [False, True, True]
    ref = solo(device, u[0], False)
    for got, want in zip(res, ref):
        np.testing.assert_allclose(got[0], want, rtol=0, atol=1e-12 * np.abs(want).max())
    for arr in (res[0], res[1], res[3], res[4]):
        assert np.isnan(arr[1:]).all()


def test_raise_is_the_default(device):
    model, state, n2 = spring_chain(device, batch=3)
    fr = state.frozen.numpy()
    fr[1] = 1
    state.frozen.assign(fr)
    ro = rollout_spring_chain(model, n2)
    with pytest.raises(RuntimeError, match=r"instance\(s\) \[1\] failed .*frozen"):
        gradient(ro, state, COST, inputs(ro, state))
    with pytest.raises(RuntimeError, match=r"instance\(s\) \[1\] failed"):
        sensitivities(ro, state, inputs(ro, state))
    with pytest.raises(InputError, match="on_failure"):
        rollout_spring_chain(model, n2, on_failure="skip")


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
