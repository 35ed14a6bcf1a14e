"""The variants of the structured Newton solve (kernels.linear_solvers.STRUCTURED_VARIANTS, issue 16) against the
dense LU reference on assembled systems (FF10, RR, trees and loops with joints and a border, blocks that need a
row exchange, singular blocks), their 6x6 inverses against NumPy, and whole two-link runs against the default."""
import numpy as np
import pytest
import warp as wp
from test_linear_solvers import loop_scene, random_system, tree_scene

from flexwarp import se3np
from flexwarp.kernels import lie
from flexwarp.kernels import linear_solvers as ls
from flexwarp.kernels.codes import Status
from flexwarp.kernels.lie import mat66d
from flexwarp.scenes import tip_positions, two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions, linear_solve
from flexwarp.solver.newton_system import dense_matrix
from flexwarp.solver.options import STRUCTURED_VARIANTS

VARIANTS = ("structured",) + STRUCTURED_VARIANTS
BITWISE = ("structured", "structured_pivot", "structured_swap")


def test_every_variant_is_an_option_and_a_kernel():
    assert set(STRUCTURED_VARIANTS) == set(ls.STRUCTURED_VARIANTS)
    for name in VARIANTS:
        SolverOptions(dt=1e-3, linear_solver=name)


@wp.kernel
def _invert(m: wp.array(dtype=mat66d), which: int, out: wp.array(dtype=mat66d), ok: wp.array(dtype=int)):
    i = wp.tid()
    if which == 0:
        a, k = ls.inverse6(m[i])
    elif which == 1:
        a, k = ls.inverse6_swap(m[i])
    else:
        a, k = ls.inverse6_nopivot(m[i])
    out[i] = a
    ok[i] = k


def _inverses(mats, device):
    m = wp.array(mats, dtype=mat66d, device=device)
    res = []
    for which in range(3):
        out = wp.zeros(len(mats), dtype=mat66d, device=device)
        ok = wp.zeros(len(mats), dtype=int, device=device)
        wp.launch(_invert, dim=len(mats), inputs=[m, which], outputs=[out, ok], device=device)
        res.append((out.numpy(), ok.numpy()))
    return res


def test_inverses_against_numpy(rng, device):
    """Random blocks, blocks whose rows are permuted (a zero leading pivot: the no-pivot form must fall back) and
    blocks with a zero column (singular: every form says so)."""
    good = rng.normal(size=(40, 6, 6)) + 3.0 * np.eye(6)
    perm = good[:, rng.permutation(6), :]
    perm[:, :, 0] = np.where(np.arange(6) == 3, 1.0, 0.0)  # column 0 non-zero in row 3 only
    sing = good.copy()
    sing[:, :, 2] = 0.0
    mats = np.concatenate([good, perm, sing])
    (ref, ok0), (swap, ok1), (nopiv, ok2) = _inverses(mats, device)
    n = 80
    want = np.linalg.inv(mats[:n])
    for inv, ok in ((ref, ok0), (swap, ok1), (nopiv, ok2)):
        assert (ok[:n] == 1).all() and (ok[n:] == 0).all()
        err = np.abs(inv[:n] - want).max(axis=(1, 2)) / np.abs(want).max(axis=(1, 2))
        assert err.max() < 1e-13
    # the conditional row exchanges pick the same pivots and do the same operations per row: bitwise equal
    np.testing.assert_array_equal(swap[:n], ref[:n])


def _fresh_solve(model, ws, saved, method):
    for arr, val in zip((ws.diag, ws.offd, ws.cpl_col, ws.cpl_row, ws.border), saved):
        arr.assign(val)
    ws.status.zero_()
    linear_solve(model, ws, method)
    return ws.sol.numpy().copy(), ws.status.numpy().copy()


def _dense_matrix(model, ws, blocks):
    for arr, val in zip((ws.diag, ws.offd, ws.cpl_col, ws.cpl_row, ws.border), blocks):
        arr.assign(val)
    return dense_matrix(model, ws).numpy().copy()


def _saved(ws):
    return [a.numpy().copy() for a in (ws.diag, ws.offd, ws.cpl_col, ws.cpl_row, ws.border)]


def _systems(rng, device):
    yield "FF10", random_system(two_link(model="FF", elements=10)[0], rng, device, batch=2)
    yield "RR", random_system(two_link(model="RR", elements=1)[0], rng, device, batch=2)
    yield "tree", random_system(tree_scene(rng), rng, device)
    yield "loop", random_system(loop_scene(rng), rng, device)


def test_variants_match_dense_lu(rng, device):
    """Every variant on FF10, RR, a tree with a body and three joint kinds, and a closed loop through joints
    (border rows): equal to the dense LU as the default is (1e-9 relative: the systems' conditioning), with a
    backward error near roundoff, and bitwise equal to the default where the operations are the same; and on
    the same systems with one leaf's block row-permuted (no-pivot elimination must fall back, not fail)."""
    for name, (model, ws) in _systems(rng, device):
        saved = _saved(ws)
        for permuted in (False, True):
            blocks = [a.copy() for a in saved]
            if permuted:
                i = ws.plan["order"].numpy()[0] if ws.plan is not None else 0
                blocks[0][i] = blocks[0][i][:, [5, 4, 3, 2, 1, 0], :]  # rows of the whole block row reversed
                blocks[1][:] = 0.0  # keep the system consistent: the leaf's off-diagonal rows are dropped
            mat = _dense_matrix(model, ws, blocks)
            dense, st = _fresh_solve(model, ws, blocks, "dense")
            assert (st == 0).all()
            scale = np.abs(dense).max(axis=1, keepdims=True)
            ref, _ = _fresh_solve(model, ws, blocks, "structured")
            for method in VARIANTS:
                sol, st = _fresh_solve(model, ws, blocks, method)
                assert (st == 0).all(), (name, method)
                # forward error against the dense LU: the default's own bound (conditioning, test_linear_solvers)
                assert (np.abs(sol - dense) / scale).max() < 1e-9, (name, permuted, method)
                if method in BITWISE:  # the default's operations in the same order
                    np.testing.assert_array_equal(sol, ref, err_msg=f"{name} {method}")
                # backward error |S x + r| / (|S| |x| + |r|) near roundoff (the default: 2e-13 on FF10)
                r = ws.resid.numpy()
                back = np.abs(np.einsum("bij,bj->bi", mat, sol) + r).max(axis=1)
                size = np.abs(mat).max(axis=(1, 2)) * np.abs(sol).max(axis=1) + np.abs(r).max(axis=1)
                assert (back / size).max() < 1e-12, (name, permuted, method, (back / size).max())


@pytest.mark.parametrize("bad", ["zero_column", "nan"])
def test_singular_block_is_reported(rng, device, bad):
    model, ws = random_system(tree_scene(rng), rng, device)
    linear_solve(model, ws, "structured")  # builds the plan
    saved = _saved(ws)
    blocks = [a.copy() for a in saved]
    i = ws.plan["order"].numpy()[2]
    if bad == "zero_column":
        blocks[0][i, 1, :, 3] = 0.0  # instance 1
        blocks[1][:, 1] = 0.0  # so that no update from a neighbour refills the column
    else:
        blocks[0][i, 1, 2, 2] = np.nan
    for method in VARIANTS:
        _, st = _fresh_solve(model, ws, blocks, method)
        assert st[1] == Status.SINGULAR.value, (bad, method)
        assert st[0] == 0 and st[2] == 0, (bad, method)


def _run(method, device, steps=30):
    b, hd = two_link(model="FF", elements=10)
    model, state = b.finalize(batch=2, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-3, linear_solver=method))
    sim.initialize(state)
    for _ in range(steps):
        sim.step(state)
    assert (state.status.numpy() == 0).all()
    q = np.concatenate([state.pose.numpy().reshape(2, -1), state.q.numpy(), state.v.numpy()], axis=1)
    return tip_positions(state, hd), q, state.newton_iters.numpy().copy()


def test_two_link_ff10_run_equals_default(device):
    tip0, q0, it0 = _run("auto", device)
    assert np.abs(tip0 - _run("auto", device, steps=1)[0]).max() > 1e-4  # the arm moved
    for method in VARIANTS:
        tip, q, it = _run(method, device)
        np.testing.assert_allclose(tip, tip0, atol=1e-12, rtol=0, err_msg=method)
        np.testing.assert_allclose(q, q0, atol=1e-12, rtol=0, err_msg=method)
        np.testing.assert_array_equal(it, it0)
        if method in BITWISE:
            np.testing.assert_array_equal(tip, tip0, err_msg=method)


def _run_element(kernel, device, label="FF", elements=10, steps=30):
    b, hd = two_link(model=label, elements=elements)
    model, state = b.finalize(batch=2, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-3))
    sim.ws.element_kernel = kernel
    sim.initialize(state)
    for _ in range(steps):
        sim.step(state)
    assert (state.status.numpy() == 0).all()
    return tip_positions(state, hd), state.pose.numpy().copy(), state.newton_iters.numpy().copy()


def test_element_kernel_columns_equals_default_blocks(rng, device):
    """beam_elements_cols writes the same residual and blocks as beam_elements up to roundoff (random poses and
    tangents, a rest-strain input on some elements so that its path is covered too)."""
    from flexwarp.kernels import beam_element

    b, _ = two_link(model="FF", elements=4)
    model, state = b.finalize(batch=3, device=device)
    ne, nn = model.n_elem, model.n_node
    pose = np.array([[h @ se3np.exp(rng.normal(size=6) * 0.3) for h in b.node_pose] for _ in range(3)])
    tan = np.eye(6) + 0.1 * rng.normal(size=(3, nn, 6, 6))
    args = [wp.array(pose, dtype=wp.mat44d, device=device), wp.array(tan, dtype=mat66d, device=device)]
    act = wp.ones(3, dtype=int, device=device)
    rest_start = wp.array(np.arange(ne + 1) // 2, dtype=int, device=device)  # one input on every other element
    rest_comp = wp.array(rng.integers(0, 6, size=ne), dtype=int, device=device)
    rest_input = wp.array(np.arange(ne) % 2, dtype=int, device=device)
    strain = wp.array(rng.normal(size=(3, 2)) * 0.05, dtype=wp.float64, device=device)
    outs = {}
    for name, kernel in (("default", beam_element.beam_elements), ("columns", beam_element.beam_elements_cols)):
        out = [wp.zeros((2 * ne, 3), dtype=t, device=device) for t in (wp.types.vector(6, wp.float64), mat66d, mat66d)]
        wp.launch(kernel, dim=(ne, 3), inputs=[model.elem_node, model.elem_length, model.elem_d0, model.elem_stiffness,
                                                rest_start, rest_input, rest_comp, 1, act, *args, strain,
                                                state.load_factor, wp.float64(0.7), wp.float64(0.3)],
                  outputs=out, device=device)
        outs[name] = [o.numpy() for o in out]
    for ref, got in zip(outs["default"], outs["columns"]):
        assert np.abs(ref).max() > 0
        np.testing.assert_allclose(got, ref, atol=1e-13 * np.abs(ref).max(), rtol=0)


def test_element_kernel_columns_two_link_run(device):
    tip0, pose0, it0 = _run_element("default", device)
    tip, pose, it = _run_element("columns", device)
    np.testing.assert_allclose(tip, tip0, atol=1e-12, rtol=0)
    np.testing.assert_allclose(pose, pose0, atol=1e-12, rtol=0)
    np.testing.assert_array_equal(it, it0)


@wp.kernel
def _logs(r: wp.array(dtype=wp.mat33d), out: wp.array(dtype=wp.vec3d)):
    i = wp.tid()
    out[i] = lie.so3_log(r[i])


def test_so3_log_every_branch(rng, device):
    """so3_log's branch-picked large-angle axis (compile-time indices) on every branch (small, moderate, large angles
    up to pi, each axis the largest) against the rotation vector the rotations were made from (at pi: up to sign)."""
    axes = rng.normal(size=(60, 3))
    axes[:3] = np.eye(3)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    phi = np.concatenate([[np.pi, np.pi, np.pi], rng.uniform(1.5, np.pi, 27), rng.uniform(0, 1.5, 25),
                          rng.uniform(0, 1e-4, 5)])
    rots = np.array([se3np.exp(np.r_[0, 0, 0, a * p])[:3, :3] for a, p in zip(axes, phi)])
    r = wp.array(rots, dtype=wp.mat33d, device=device)
    out = wp.zeros(60, dtype=wp.vec3d, device=device)
    wp.launch(_logs, dim=60, inputs=[r], outputs=[out], device=device)
    o = out.numpy()
    exact = axes * phi[:, None]
    np.testing.assert_allclose(np.abs(o[:3]), np.abs(exact[:3]), atol=1e-9)
    np.testing.assert_allclose(o[3:], exact[3:], atol=1e-9)


@wp.kernel
def _deriv(x: wp.array(dtype=lie.vec6d), f: wp.array(dtype=lie.vec6d), y: wp.array(dtype=lie.vec6d),
           out: wp.array2d(dtype=lie.vec6d)):
    i = wp.tid()
    p2 = wp.dot(lie.ang(x[i]), lie.ang(x[i]))
    c, a2, da2 = lie.coef_c(p2), lie.coef_a2(p2), lie.coef_da2(p2)
    out[i, 0] = lie.se3_tan_inv_t_deriv_c(x[i], f[i], c, a2, da2) * y[i]
    out[i, 1] = lie.se3_tan_inv_t_deriv_apply(x[i], f[i], y[i], c, a2, da2)


def test_deriv_apply_equals_matrix_form(rng, device):
    """D(x, f) y by vector operations = the 6x6 D(x, f) times y, small and large rotations (1e-14 relative)."""
    n = 50
    x = rng.normal(size=(n, 6)) * np.r_[np.ones(25), np.full(25, 0.02)][:, None]
    f, y = rng.normal(size=(n, 6)), rng.normal(size=(n, 6))
    arrs = [wp.array(a, dtype=lie.vec6d, device=device) for a in (x, f, y)]
    out = wp.zeros((n, 2), dtype=lie.vec6d, device=device)
    wp.launch(_deriv, dim=n, inputs=arrs, outputs=[out], device=device)
    o = out.numpy()
    assert np.abs(o[:, 0]).max() > 0.1
    np.testing.assert_allclose(o[:, 1], o[:, 0], atol=1e-14 * np.abs(o[:, 0]).max(), rtol=0)


def test_swap_inverse_in_a_pivot_tie(device):
    """Where two rows below the diagonal tie for the largest |a_ik| (here in a later column), the conditional row
    exchanges can pick the other row: inverse6_swap then differs from inverse6 at round-off only (bits differ, as
    a NumPy emulation of both loops predicts), and both are numpy's inverse to 1e-13."""
    m = np.array([[-1.0, -1.0, 3.0, 2.2, 3.1, 3.0], [-2.0, 1.1, 2.2, -0.9, 2.1, 0.0],
                  [1.2, -3.0, 0.0, 0.1, 3.0, -2.0], [-1.9, 2.1, -3.0, 1.0, -2.9, -1.9],
                  [2.0, 0.0, -2.9, 1.0, -2.0, 3.0], [2.2, -2.0, 1.2, 0.2, -3.0, -2.9]])
    (ref, ok0), (swap, ok1), _ = _inverses(m[None], device)
    want = np.linalg.inv(m)
    assert ok0[0] == ok1[0] == 1
    for inv in (ref[0], swap[0]):
        assert np.abs(inv - want).max() < 1e-13 * np.abs(want).max()
    if wp.get_device(device).is_cpu:  # the emulation's bits (no fused multiply-adds)
        assert not np.array_equal(ref[0], swap[0])


def test_gpu_auto_variants(device):
    """linear_solver "auto" on a CUDA device takes the column-wise element kernel and the swap-pivot solve (issue 16);
    on the CPU the default kernels stay. Run here with the GPU's choice forced: equal to the default to round-off."""
    b, hd = two_link(model="FF", elements=10)
    model, state = b.finalize(batch=2, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-3))
    on_gpu = wp.get_device(device).is_cuda
    assert (sim.ws.auto_structured == "structured_swap") == on_gpu
    assert (sim.ws.element_kernel == "columns") == on_gpu
    sim.ws.element_kernel, sim.ws.auto_structured = "columns", "structured_swap"
    sim.initialize(state)
    for _ in range(30):
        sim.step(state)
    assert (state.status.numpy() == 0).all()
    q = np.concatenate([state.pose.numpy().reshape(2, -1), state.q.numpy(), state.v.numpy()], axis=1)
    tip0, q0, it0 = _run("structured", device)
    np.testing.assert_allclose(tip_positions(state, hd), tip0, atol=1e-12, rtol=0)
    np.testing.assert_allclose(q, q0, atol=1e-12, rtol=0)
    np.testing.assert_array_equal(state.newton_iters.numpy(), it0)
    assert np.abs(tip0 - _run("structured", device, steps=1)[0]).max() > 1e-4  # the arm moved
