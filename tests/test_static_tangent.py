"""The globalised statics' iteration matrix is the exact tangent of the static residual (formulation Sec. 14.7):
with multipliers lambda != 0 it adds d(B^T lambda)/dx, which the shared assembly leaves out; checked against
central differences of the assembled residual for every joint type, passive and driven, with held coordinates."""
import numpy as np
import pytest
from harness import Evaluator, config_jacobian_fd
from test_tangents import jittered_state, scene_all_joints

from flexwarp.solver.static import held_coordinates
from flexwarp.solver.static_system import StaticSystem


def static_matrix(model, state, pose, q, lam, hold=None):
    state.pose.assign(np.asarray(pose)[None])
    state.q.assign(np.atleast_2d(q))
    state.lam.assign(np.atleast_2d(lam))
    sysm = StaticSystem(model, state, held_coordinates(model, hold), mixed=False)
    sysm.assemble_and_keep(np.ones(1, bool))
    return sysm.matrix()[0]


@pytest.mark.parametrize("kind, driven", [("rigid", False), ("revolute", False), ("prismatic", False),
                                          ("cylindrical", True), ("planar", False), ("spherical", False)])
def test_static_matrix_is_the_exact_tangent_with_multipliers(kind, driven, rng, device):
    b = scene_all_joints(kind, driven)
    model, state = b.finalize(device=device)
    pose, q = jittered_state(b, model, rng)
    lam = rng.normal(size=model.nc) * 50.0
    mat = static_matrix(model, state, pose, q, lam)
    ev = Evaluator(model, state)
    zero = np.zeros(model.nq)
    fd = config_jacobian_fd(ev, pose, q, zero, zero, lam)
    nq = model.nq
    np.testing.assert_allclose(mat[:, :nq], fd, atol=2e-7 * np.abs(fd).max())
    # the shared assembly misses the multiplier term by far more than the tolerance above
    _, shared = ev.eval(pose, q, zero, zero, lam, (1.0, 1.0, 0.0, 0.0))
    assert np.abs(shared[:nq, :nq] - fd[:nq]).max() > 100 * 2e-7 * np.abs(fd).max()


def test_held_coordinates_keep_identity_rows_and_columns(rng, device):
    b = scene_all_joints("cylindrical")
    model, state = b.finalize(device=device)
    pose, q = jittered_state(b, model, rng)
    mat = static_matrix(model, state, pose, q, rng.normal(size=model.nc) * 50.0, hold=[1])
    z = held_coordinates(model, [1]) + 6 * model.n_node
    for i in z:
        expect = np.zeros(model.n)
        expect[i] = 1.0
        np.testing.assert_array_equal(mat[i], expect)
        np.testing.assert_array_equal(mat[:, i], expect)
