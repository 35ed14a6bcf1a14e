"""SolverOptions.inertia_tangent = "mass_gyro" (issue 16 item 6; kernels/beam_inertia_mass.py): the consistent
inertia's residual equals the exact kernel's to round-off, its mass tangent equals finite differences of that residual
in vdot (to the 3-point quadrature error of a bent element), its mass and velocity tangents equal independent NumPy
quadratures of their definitions and are kept from the first Newton iteration of a step, and runs with it agree with
the exact-tangent runs to the Newton tolerance (against a run converged far below it) on the flexible two-link and on
a free tumbling beam."""
from pathlib import Path

import numpy as np
import pytest
from harness import Evaluator, vector_jacobian_fd
from se3ref import hat
from test_beam_inertia import gauss01, q_mat
from test_tangents import jittered_state

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.io.scene_loader import load_scene
from flexwarp.kernels import beam_inertia_element
from flexwarp.scenes import two_link
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions
from flexwarp.solver.newton_system import INERTIA_KERNELS

SOFT = Material(E=2.0e3, nu=0.3, rho=1000.0)  # soft: the inertia terms dominate the residual being compared
SEC = Section.rectangle(0.05, 0.08)


def free_beam(gravity=(0.3, -1.0, -9.81), elements=3, material=SOFT):
    b = SceneBuilder(gravity=gravity, inertia="consistent")
    b.add_beam((0, 0, 0), (1.0, 0.2, 0.1), elements, SEC, material, name="beam")
    return b


def evaluate(model, state, tangent, pose, v, vdot, scales):
    ev = Evaluator(model, state)
    ev.ws.inertia_tangent = tangent
    return ev.eval(pose, np.zeros(1), v, vdot, np.zeros(max(model.nc, 1)), scales)


@pytest.mark.parametrize("rot_scale", [0.0, 0.1, 0.3])
def test_residual_equals_exact_kernel_and_mass_tangent_matches_fd(rot_scale, rng, device):
    b = free_beam()
    model, state = b.finalize(device=device)
    pose, _ = jittered_state(b, model, rng, rot_scale=rot_scale)
    v, vdot = rng.normal(size=model.nq) * 2.0, rng.normal(size=model.nq) * 5.0
    r_exact, m_exact = evaluate(model, state, "exact", pose, v, vdot, (1.0, 0.0, 1.0, 0.0))
    r_fast, m_fast = evaluate(model, state, "mass_gyro", pose, v, vdot, (1.0, 0.0, 1.0, 0.0))
    scale = np.abs(r_exact).max()
    assert scale > 1.0
    np.testing.assert_allclose(r_fast, r_exact, rtol=0, atol=1e-14 * scale)
    ev = Evaluator(model, state)
    ev.ws.inertia_tangent = "mass_gyro"
    fd = vector_jacobian_fd(ev, pose, np.zeros(1), v, vdot, np.zeros(1), "vdot")
    # M at 3 Gauss points: exact for unbent elements (d_W = 0), ~1e-6 of max |M| at 0.7 rad between two nodes
    tol = {0.0: 1e-13, 0.1: 1e-6, 0.3: 1e-5}[rot_scale]
    np.testing.assert_allclose(m_fast, m_exact, rtol=0, atol=tol * np.abs(m_exact).max())
    np.testing.assert_allclose(m_fast, fd, rtol=0, atol=max(tol, 1e-10) * np.abs(fd).max())
    np.testing.assert_allclose(m_exact, fd, rtol=0, atol=1e-10 * np.abs(fd).max())


def element_blocks(model, pose, tangent_fn):
    """Sum over the elements of tangent_fn(length, M_cs, d) (12 x 12, [v_A; v_B] order) into the nq x nq matrix."""
    out = np.zeros((model.nq, model.nq))
    length, mass = model.elem_length.numpy()[0], model.elem_mass.numpy()[0]
    for e, (na, nb) in enumerate(model.elem_node.numpy()):
        d = se3np.log(se3np.inv(pose[na]) @ pose[nb])
        idx = np.r_[6 * na:6 * na + 6, 6 * nb:6 * nb + 6]
        out[np.ix_(idx, idx)] += tangent_fn(length[e], mass[e], d, idx)
    return out


def quadrature(length, fn, n=3):
    s, w = gauss01(n)
    return sum(wk * length * fn(sk) for sk, wk in zip(s, w))


def test_tangents_equal_numpy_quadrature_of_their_definitions(rng, device):
    """M = int Q^T M_cs Q ds and C_g = -int Q^T G(Q v) Q ds, G = d/dv [hat(v)^T M_cs v] by central differences, at
    3 Gauss points, Q from expm (tests/test_beam_inertia.py): the kernel's 3x3-block products to round-off."""
    b = free_beam(elements=2)
    model, state = b.finalize(device=device)
    pose, _ = jittered_state(b, model, rng, rot_scale=0.5)
    v, vdot = rng.normal(size=model.nq), rng.normal(size=model.nq)
    _, m_fast = evaluate(model, state, "mass_gyro", pose, v, vdot, (1.0, 0.0, 1.0, 0.0))
    _, c_fast = evaluate(model, state, "mass_gyro", pose, v, vdot, (1.0, 0.0, 0.0, 1.0))

    def gyro(mcs, vs):
        def f(x):
            return hat(x).T @ mcs @ x
        return np.array([(f(vs + 1e-3 * e) - f(vs - 1e-3 * e)) / 2e-3 for e in np.eye(6)]).T

    m_ref = element_blocks(model, pose, lambda L, mcs, d, idx: quadrature(
        L, lambda s: q_mat(s, d).T @ mcs @ q_mat(s, d)))
    c_ref = element_blocks(model, pose, lambda L, mcs, d, idx: quadrature(
        L, lambda s: -q_mat(s, d).T @ gyro(mcs, q_mat(s, d) @ v[idx]) @ q_mat(s, d)))
    assert np.abs(c_ref).max() > 0
    np.testing.assert_allclose(m_fast, m_ref, rtol=0, atol=1e-13 * np.abs(m_ref).max())
    np.testing.assert_allclose(c_fast, c_ref, rtol=0, atol=1e-12 * np.abs(c_ref).max())
    # against the exact C_T, which also has the Qdot v part: close, not equal
    _, c_exact = evaluate(model, state, "exact", pose, v, vdot, (1.0, 0.0, 0.0, 1.0))
    assert 1e-4 < np.abs(c_fast - c_exact).max() / np.abs(c_exact).max() < 0.5


def test_tangent_is_kept_from_the_first_iteration_of_a_step(rng, device):
    """ws.iters > 0: the residual is the current one, the inertia tangent the one stored at iteration 0."""
    b = free_beam(gravity=(0.0, 0.0, 0.0))
    model, state = b.finalize(device=device)
    ev = Evaluator(model, state)
    ev.ws.inertia_tangent = "mass_gyro"
    scales = (1.0, 0.0, 1.0, 0.1)
    pose_a, _ = jittered_state(b, model, rng)
    pose_b, _ = jittered_state(b, model, rng)
    v, vdot = rng.normal(size=model.nq), rng.normal(size=model.nq)
    r_b, m_b = ev.eval(pose_b, np.zeros(1), v, vdot, np.zeros(1), scales)
    _, m_a = ev.eval(pose_a, np.zeros(1), 2 * v, vdot, np.zeros(1), scales)
    ev.ws.iters.fill_(1)
    r_b1, m_b1 = ev.eval(pose_b, np.zeros(1), v, vdot, np.zeros(1), scales)
    np.testing.assert_array_equal(r_b1, r_b)
    np.testing.assert_array_equal(m_b1, m_a)
    assert np.abs(m_a - m_b).max() > 1e-3 * np.abs(m_b).max()


def run(builder, dt, steps, tangent, device, **opts):
    model, state = builder.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.5, inertia_tangent=tangent, **opts))
    sim.initialize(state)
    vdot0 = state.vdot.numpy().copy()
    iters = []
    for _ in range(steps):
        sim.step(state)
        iters.append(int(state.newton_iters.numpy()[0]))
    assert int(state.status.numpy()[0]) == 0
    return state.pose.numpy()[0, :, :3, 3].copy(), state.v.numpy()[0].copy(), np.array(iters), vdot0


def compare_runs(builder, dt, steps, device):
    """Both tangents against a run converged to 1e-14: the same distance (Newton tolerance), iterations alike."""
    p_ref, v_ref, _, _ = run(builder, dt, steps, "exact", device, atol=1e-14, rtol=1e-14, max_iter=60)
    out = {}
    for tangent in ("exact", "mass_gyro"):
        p, v, it, vdot0 = run(builder, dt, steps, tangent, device)
        out[tangent] = (np.abs(p - p_ref).max() / np.abs(p_ref).max(), np.abs(v - v_ref).max() / np.abs(v_ref).max(),
                        it.mean(), vdot0)
    (pe, ve, ie, a0e), (pf, vf, i_f, a0f) = out["exact"], out["mass_gyro"]
    np.testing.assert_array_equal(a0f, a0e)  # initialize: one solve with the exact kernel
    assert pf < 1e-7 and vf < max(3 * ve, 1e-7), (pe, ve, pf, vf)
    assert i_f <= 1.1 * ie, (ie, i_f)
    return out


def test_two_link_run_agrees_with_exact_tangent(device):
    b, _ = two_link(model="FF", elements=5, inertia="consistent")
    compare_runs(b, 1e-2, 150, device)


def test_tumbling_free_beam_agrees_with_exact_tangent(device):
    """A free beam spinning about a tilted axis (no gravity): gyroscopic and centrifugal loads, bending."""
    b = free_beam(gravity=(0.0, 0.0, 0.0), elements=4, material=Material(E=2.0e6, nu=0.3, rho=1000.0))
    b.set_rotation_about((1.0, 3.0, 8.0), point=(0.5, 0.1, 0.05))
    compare_runs(b, 5e-3, 150, device)


def test_option_is_validated_and_read_from_scene_files():
    with pytest.raises(InputError) as e:
        SolverOptions(dt=0.01, inertia_tangent="fast")
    assert str(e.value) == "SolverOptions.inertia_tangent: expected one of ['exact', 'mass_gyro'], got 'fast'"
    assert SolverOptions(dt=0.01).inertia_tangent == "mass_gyro"  # the default since session 5
    assert INERTIA_KERNELS["exact"] is beam_inertia_element.beam_inertia_consistent  # the full tangent: the old kernel
    text = (Path(__file__).resolve().parents[1] / "examples" / "scenes" / "two_link.toml").read_text()
    assert "[solver]\n" in text
    _, _, spec = load_scene(text.replace("[solver]\n", '[solver]\ninertia_tangent = "mass_gyro"\n'), check=False)
    assert spec.options.inertia_tangent == "mass_gyro"
    with pytest.raises(InputError) as e:
        load_scene(text.replace("[solver]\n", '[solver]\ninertia_tangent = "massgyro"\n'), check=False)
    msg = str(e.value)
    assert "\n" not in msg and "solver.inertia_tangent" in msg and "'massgyro'" in msg


def test_two_link_command_line_inertia_tangent(tmp_path, device, capsys):
    """`flexwarp two-link --inertia consistent --inertia-tangent mass_gyro`: the tips of the exact-tangent run to the
    Newton tolerance, the same Newton iterations; refused with --study in one line."""
    from flexwarp.cli import EXIT_INPUT, EXIT_OK, main

    runs = {}
    for tangent in ("exact", "mass_gyro"):
        out = tmp_path / f"{tangent}.npz"
        assert main(["two-link", "--model", "FF2", "--inertia", "consistent", "--inertia-tangent", tangent, "--dt",
                     "1e-2", "--t-end", "1", "--quiet", "--device", device, "--out", str(out)]) == EXIT_OK
        runs[tangent] = np.load(out)
    tip = runs["exact"]["tip"]
    assert np.ptp(tip[0, :, 2]) > 1e-2  # the arm moved
    np.testing.assert_allclose(runs["mass_gyro"]["tip"], tip, atol=1e-7, rtol=0)
    assert abs(runs["mass_gyro"]["newton_iters"].mean() - runs["exact"]["newton_iters"].mean()) < 0.1
    capsys.readouterr()
    assert main(["two-link", "--study", "--inertia-tangent", "mass_gyro", "--out-dir", str(tmp_path / "s")]) \
        == EXIT_INPUT
    err = capsys.readouterr().err.strip()
    assert "--inertia-tangent belongs to one run" in err and "\n" not in err
