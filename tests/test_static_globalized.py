"""Globalised statics (issue 17; formulation Sec. 14): the mixed Newton with a line search on the stiff-axial
cantilever against the elastica (Bisshopp & Drucker 1945, computed here with SciPy's solve_bvp) at order 2 in the
element size, arc length through the snap-through of a von Mises truss against its closed form, the 45-degree
bend against the published table, held coordinates against the legacy solver, and per-instance independence."""
import numpy as np
import pytest
from test_beam_static import BEND45, bend45_poses, cantilever
from test_static_hold import ff_arm

from flexwarp.builder import finalize_batch
from flexwarp.errors import InputError
from flexwarp.kernels.codes import Status
from flexwarp.solver import solve_static
from flexwarp.verify import static_robustness as cases
from flexwarp.verify.static_robustness import elastica_tip, stiff_cantilever, truss_load, von_mises_truss

H = cases.TRUSS_RISE


# ---- stiff-axial cantilever (EA L^2 / EI = 1e7) under a tip dead force P L^2 / EI = 10 ----
def test_stiff_axial_cantilever_matches_the_elastica_at_order_two_in_20_load_steps(device):
    ref = elastica_tip(10.0)
    tips = {}
    for n in (10, 20):
        for steps in (20, 2):
            b, beam = stiff_cantilever(n)
            model, state = b.finalize(device=device)
            res = solve_static(model, state, load_steps=steps, method="line_search")
            assert res.converged.all() and np.all(state.status.numpy() == 0)
            assert res.steps[0] == steps and len(res.iterations) == steps  # no load step was cut
            assert max(int(i[0]) for i in res.iterations) <= 10
            assert res.assemblies[0] == sum(int(i[0]) for i in res.iterations)  # no rejected trial either
            tip = state.pose.numpy()[0, beam.last, :2, 3]
            if n in tips:
                np.testing.assert_allclose(tip, tips[n], atol=1e-9)  # 2 or 20 load steps: one equilibrium
            tips[n] = tip
    err10, err20 = np.abs(tips[10] - ref), np.abs(tips[20] - ref)
    assert np.all(err10 < 2e-3) and np.all(err20 < 5e-4)
    order = np.log2(err10 / err20)
    assert np.all((order > 1.9) & (order < 2.1)), order
    # Richardson extrapolation of the two meshes: the elastica to 1e-5 (axial and shear strains ~1e-6)
    np.testing.assert_allclose((4 * tips[20] - tips[10]) / 3, ref, atol=1e-5)


def test_the_legacy_newton_needs_more_than_20_load_steps_there(device):
    b, _ = stiff_cantilever(10)
    model, state = b.finalize(device=device)
    with pytest.raises(RuntimeError, match="did not converge"):
        solve_static(model, state, load_steps=20)


# ---- von Mises truss: snap-through by arc length ----
def test_arc_length_follows_the_von_mises_truss_through_snap_through(device):
    w_lim, p_lim = cases.truss_limit()
    p_ref = 1.5 * truss_load(2.5 * H)  # beyond the limit load: reached on the far branch only
    b, apex = von_mises_truss(p_ref)
    model, state = b.finalize(device=device)
    res = solve_static(model, state, load_steps=30, method="arc_length")  # ds: 1/30 of the initial tangent's
    assert res.converged.all() and np.all(state.status.numpy() == 0)
    lam = res.load_factor[:, 0]
    assert len(lam) < 100
    w = H - res.positions[:, 0, apex, 1]
    # every point of the path is an equilibrium of the closed form
    np.testing.assert_allclose(lam * p_ref, truss_load(w), atol=1e-9 * p_ref)
    # the path rises to the limit load, falls through zero (the bars flat at w = H) to the mirrored minimum, and
    # climbs the far branch to the target
    def extremum(k):  # the parabola through the three path points around an extremum of the load
        c = np.polyfit(w[k - 1 : k + 2], lam[k - 1 : k + 2] * p_ref, 2)
        return np.polyval(c, -c[1] / (2 * c[0]))

    k_top, k_bottom = int(np.argmax(lam[: len(lam) // 2])), int(np.argmin(lam))
    assert 0 < k_top < k_bottom < len(lam) - 1 and w[k_top - 1] < w_lim < w[k_top + 1]
    assert extremum(k_top) == pytest.approx(p_lim, rel=2e-3)
    assert extremum(k_bottom) == pytest.approx(-p_lim, rel=2e-3)  # the mirrored limit point (w = 2H - w_lim)
    assert np.all(np.diff(w[:-1]) > 0) and w[-1] > 2 * H  # the last point: brought back to the target
    assert lam[-1] == 1.0
    assert w[-1] == pytest.approx(cases.truss_far_branch(p_ref), abs=1e-9)


# ---- the published 45-degree bend and the held coordinates ----
@pytest.mark.parametrize("steps", [3, 10])
def test_45_degree_bend_with_the_line_search_matches_the_published_table(steps, device):
    e, g = 1e7, 0.5e7
    k = np.diag([e, g * 5 / 6, g * 5 / 6, g * 0.141, e / 12, e / 12])
    for load, ref in BEND45[8].items():
        b, beam = cantilever(8, None, k, poses=bend45_poses(8))
        b.add_load(beam.last, force=(0, 0, load))
        model, state = b.finalize(device=device)
        assert solve_static(model, state, load_steps=steps, method="line_search").converged.all()
        np.testing.assert_allclose(state.pose.numpy()[0, beam.last, :3, 3], ref, atol=0.011)


def test_held_coordinates_give_the_legacy_equilibrium(device):
    model, state = ff_arm((0.0, -9.81, 0.0)).finalize(device=device)
    legacy_model, legacy = ff_arm((0.0, -9.81, 0.0)).finalize(device=device)
    solve_static(legacy_model, legacy, load_steps=2, hold="passive")
    assert solve_static(model, state, load_steps=2, hold="passive", method="line_search").converged.all()
    np.testing.assert_allclose(state.pose.numpy(), legacy.pose.numpy(), atol=1e-10)
    np.testing.assert_allclose(state.lam.numpy(), legacy.lam.numpy(), rtol=1e-8, atol=1e-8)
    np.testing.assert_array_equal(state.q.numpy(), legacy.q.numpy())


# ---- batching ----
def test_a_failing_instance_does_not_touch_the_others(device):
    builders = [stiff_cantilever(10, p=p)[0] for p in (2.0, 10.0, 4.0, 6.0)]
    builders[2].node_load[-1][1] = np.nan  # poisoned behind the builder's input checks
    model, state = finalize_batch(builders, device=device)
    res = solve_static(model, state, load_steps=4, method="line_search")
    assert list(res.converged) == [True, True, False, True]
    status = state.status.numpy()
    assert status[2] == Status.NOT_CONVERGED and status[[0, 1, 3]].tolist() == [0, 0, 0]
    # the failed instance keeps its last converged (here: initial) configuration
    np.testing.assert_array_equal(state.pose.numpy()[2], np.array(builders[2].node_pose))
    for i in (0, 1, 3):
        alone_model, alone = builders[i].finalize(device=device)
        solve_static(alone_model, alone, load_steps=4, method="line_search")
        np.testing.assert_array_equal(state.pose.numpy()[i], alone.pose.numpy()[0])


def test_bad_method_or_options_are_one_line_input_errors(device):
    model, state = stiff_cantilever(2)[0].finalize(device=device)
    for kwargs, words in (({"method": "trust"}, "method must be one of"), ({"psi": 1.0}, "need method"),
                          ({"method": "line_search", "psi": 1.0}, "unknown options"),
                          ({"method": "arc_length", "load_steps": 0}, "load_steps must be")):
        with pytest.raises(InputError, match=words) as e:
            solve_static(model, state, **kwargs)
        assert "\n" not in str(e.value)


def test_load_control_past_the_limit_point_continues_by_arc_length(device):
    p_ref = 1.5 * float(truss_load(2.5 * H))
    b, apex = von_mises_truss(p_ref)
    model, state = b.finalize(batch=2, device=device)
    state.load_factor.assign(np.array([1.0, 0.5 * cases.truss_limit()[1] / p_ref]))  # beyond / below the limit
    res = solve_static(model, state, load_steps=10, method="line_search")
    assert res.converged.all() and res.method == "line_search+arc_length"
    w = H - state.pose.numpy()[:, apex, 1, 3]
    assert w[0] == pytest.approx(cases.truss_far_branch(p_ref), abs=1e-9)
    # below the limit load: load control alone, on the near branch
    assert truss_load(w[1]) == pytest.approx(0.5 * cases.truss_limit()[1], rel=1e-9) and w[1] < H
    model, state = b.finalize(device=device)
    res = solve_static(model, state, load_steps=10, method="line_search", continuation=False)
    assert not res.converged[0] and state.status.numpy()[0] == Status.NOT_CONVERGED
    assert state.load_factor.numpy()[0] < cases.truss_limit()[1] / p_ref  # stopped below the limit load


@pytest.mark.parametrize("load_factor", [1.0, 0.0])
def test_gravity_alone_gives_the_legacy_equilibrium_with_every_method(load_factor, device):
    """No node loads: the load factor scales nothing, every method solves the gravity sag once."""
    from flexwarp.builder import SceneBuilder
    from flexwarp.sections import Material, Section

    b = SceneBuilder(gravity=(0, 0, -9.81))
    beam = b.add_beam((0, 0, 0), (1, 0, 0), 4, Section.rectangle(0.02, 0.02), Material(E=1e9, nu=0.3, rho=1e3))
    b.add_joint("rigid", None, beam.first)
    tips = []
    for method in ("newton", "line_search", "arc_length"):
        model, state = b.finalize(device=device)
        state.load_factor.assign(np.array([load_factor]))
        res = solve_static(model, state, load_steps=2, method=method)
        assert method == "newton" or res.converged.all()
        tips.append(state.pose.numpy()[0, beam.last, :3, 3])
    np.testing.assert_allclose(tips[1:], [tips[0]] * 2, atol=1e-12)
    assert tips[0][2] < -0.03
