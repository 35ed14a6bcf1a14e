"""The structured (block elimination) Newton solve against the dense LU reference on random chains, trees and
closed loops, and the automatic choice."""
import numpy as np
import pytest
import warp as wp

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.kernels.lie import mat66d
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions, Workspace, assemble, elimination_plan, linear_solve

MAT = Material(E=5e8, nu=0.3, rho=1200.0)
SEC = Section.circle(0.03)


def chain(b, start, direction, n, parent_node=None, joint="revolute"):
    p0 = np.asarray(start, float)
    beam = b.add_beam(p0, p0 + np.asarray(direction, float), n, SEC, MAT)
    b.add_joint(joint, parent_node, beam.first, position=p0, axis=(0.1, 0.2, 1.0))
    return beam


def tree_scene(rng):
    b = SceneBuilder(gravity=(0, 0, -9.81))
    trunk = chain(b, (0, 0, 0), (1, 0, 0), 3)
    br1 = b.add_beam((1, 0, 0), (1.5, 0.6, 0.1), 2, SEC, MAT, start_node=None)
    b.add_joint("spherical", trunk.last, br1.first, position=(1, 0, 0))
    # a branch sharing the trunk's last node directly (a beam tree, no joint)
    br2 = b.add_beam((1, 0, 0), (1.6, -0.5, -0.2), 3, SEC, MAT, start_node=trunk.last)
    body = b.add_body(1.5, [0.01, 0.02, 0.03], position=(1.8, -0.6, -0.2))
    b.add_joint("cylindrical", br2.last, body, position=(1.6, -0.5, -0.2), axis=(1, 1, 0))
    return b


def loop_scene(rng):
    """Two chains joined at both ends: a closed loop through joints."""
    b = SceneBuilder(gravity=(0, -9.81, 0))
    c1 = chain(b, (0, 0, 0), (0, 1, 0), 3)
    c2 = chain(b, (1, 0, 0), (0, 1, 0), 3)
    bar = b.add_beam((0, 1, 0), (1, 1, 0), 4, SEC, MAT)
    b.add_joint("revolute", c1.last, bar.first, position=(0, 1, 0))
    b.add_joint("spherical", c2.last, bar.last, position=(1, 1, 0))
    return b


def ring_scene(rng):
    """Beam elements forming a cycle (no forest): the structured path is unavailable."""
    b = SceneBuilder(gravity=(0, 0, -9.81))
    n0 = b.add_node(se3np.make(np.eye(3), [0, 0, 0]))
    beam1 = b.add_beam((0, 0, 0), (1, 0, 0), 2, SEC, MAT, start_node=n0)
    beam2 = b.add_beam((1, 0, 0), (2, 0, 0), 2, SEC, MAT, start_node=beam1.last)
    b.add_beam((2, 0, 0), (3, 0, 0), 1, SEC, MAT, start_node=beam2.last, end_node=n0)
    b.add_joint("rigid", None, n0, position=(0, 0, 0))
    return b


def random_system(builder, rng, device, batch=3):
    model, state = builder.finalize(batch=batch, device=device)
    ws = Workspace(model)
    ws.active.fill_(1)
    pose = np.array([[h @ se3np.exp(rng.normal(size=6) * 0.02) for h in builder.node_pose] for _ in range(batch)])
    p = wp.array(pose, dtype=wp.mat44d, device=device)
    nq = model.nq
    v = wp.array(rng.normal(size=(batch, nq)), dtype=wp.float64, device=device)
    a = wp.array(rng.normal(size=(batch, nq)), dtype=wp.float64, device=device)
    lam = wp.array(rng.normal(size=(batch, max(model.nc, 1))), dtype=wp.float64, device=device)
    q = wp.array(rng.normal(size=(batch, max(model.n_jcoord, 1))) * 0.1, dtype=wp.float64, device=device)
    tan = wp.array(np.tile(np.eye(6), (batch, model.n_node, 1, 1)), dtype=mat66d, device=device)
    h = 1e-2
    assemble(model, ws, state, p, tan, q, v, a, lam, 0.25 * h * h, 0.25 * h * h, 1.3, 0.25 * h * h * 20, time_offset=h)
    return model, ws


def solve_both(model, ws):
    resid, diag, offd = ws.resid.numpy().copy(), ws.diag.numpy().copy(), ws.offd.numpy().copy()
    cc, cr, bd = ws.cpl_col.numpy().copy(), ws.cpl_row.numpy().copy(), ws.border.numpy().copy()
    linear_solve(model, ws, "dense")
    dense = ws.sol.numpy().copy()
    for arr, val in ((ws.diag, diag), (ws.offd, offd), (ws.cpl_col, cc), (ws.cpl_row, cr), (ws.border, bd)):
        arr.assign(val)
    linear_solve(model, ws, "structured")
    return dense, ws.sol.numpy().copy(), resid


@pytest.mark.parametrize("scene", [tree_scene, loop_scene])
def test_structured_solve_matches_dense_reference(scene, rng, device):
    b = scene(rng)
    model, ws = random_system(b, rng, device)
    assert elimination_plan(model) is not None
    dense, structured, resid = solve_both(model, ws)
    assert np.abs(dense).max() > 0
    np.testing.assert_allclose(structured, dense, atol=1e-9 * np.abs(dense).max(), rtol=0)
    assert ws.status.numpy().max() == 0


def test_serial_two_link_chain_matches_dense(rng, device):
    from flexwarp.scenes import two_link

    for model_name in ("RR", "RF", "FR", "FF"):
        model, ws = random_system(two_link(model=model_name, elements=5)[0], rng, device, batch=2)
        dense, structured, _ = solve_both(model, ws)
        np.testing.assert_allclose(structured, dense, atol=1e-9 * np.abs(dense).max(), rtol=0)


def test_cycle_of_beam_elements_falls_back_to_dense(rng, device):
    b = ring_scene(rng)
    model, state = b.finalize(device=device)
    assert elimination_plan(model) is None
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2))
    sim.initialize(state)
    for _ in range(5):
        sim.step(state)
    assert state.status.numpy()[0] == 0
    assert sim.ws.mat is not None  # the dense path was used


def test_trajectories_agree_between_solvers(device):
    from flexwarp.scenes import tip_positions, two_link

    tips = {}
    for method in ("dense", "structured"):
        b, hd = two_link(model="FF", elements=3)
        model, state = b.finalize(batch=2, device=device)
        sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2, linear_solver=method))
        sim.initialize(state)
        for _ in range(50):
            sim.step(state)
        tips[method] = tip_positions(state, hd)
    np.testing.assert_allclose(tips["structured"], tips["dense"], atol=1e-9, rtol=0)
