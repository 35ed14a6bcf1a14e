"""flexwarp.derivatives.linearize against central finite differences of the assembled residual (configuration
along the tangent, velocities, accelerations, joint forces, drive targets), away from equilibrium, with nonzero
multipliers, velocities and accelerations, for the lumped and the consistent inertia (with gravity, where the
iteration matrix leaves terms out), and per instance of a heterogeneous batch."""
import numpy as np
import pytest
from harness import Evaluator, config_jacobian_fd, vector_jacobian_fd
from test_tangents import jittered_state

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.derivatives import linearize
from flexwarp.sections import Material, Section

MAT = Material(E=2.0e7, nu=0.3, rho=1000.0)
SEC = Section.rectangle(0.05, 0.08)


def scene(inertia, drive=None):
    b = SceneBuilder(gravity=(0.3, -1.0, -9.81), inertia=inertia)
    beam = b.add_beam((0, 0, 0), (1.0, 0.2, 0.1), 2, SEC, MAT)
    body = b.add_body(2.0, [0.1, 0.2, 0.3], position=(1.3, 0.3, 0.2))
    b.add_mass(beam.nodes[1], 0.7, [0.01, 0.02, 0.03], offset=(0.05, -0.02, 0.03))
    b.add_load(beam.last, force=(1.0, -2.0, 3.0), moment=(0.5, 0.2, -0.3))
    b.add_joint("spherical", None, beam.first, position=(0, 0, 0), damping=0.3)
    b.add_joint("revolute", beam.last, body, position=(1.15, 0.25, 0.15), axis=(0.2, 0.3, 1.0), damping=0.7,
                drive=drive)
    return b


def random_state(b, model, state, rng):
    pose, q = jittered_state(b, model, rng)
    v, vdot = rng.normal(size=model.nq), rng.normal(size=model.nq)
    lam = rng.normal(size=model.nc) * 5.0
    tau = rng.normal(size=max(model.n_jcoord, 1))
    for arr, x in ((state.pose, pose), (state.q, q), (state.v, v), (state.vdot, vdot), (state.lam, lam),
                   (state.joint_force, tau)):
        arr.assign(np.asarray(x)[None])
    return pose, q, v, vdot, lam


@pytest.mark.parametrize("inertia", ["lumped", "consistent"])
def test_linearization_matches_finite_differences(inertia, rng, device):
    b = scene(inertia)
    model, state = b.finalize(device=device)
    pose, q, v, vdot, lam = random_state(b, model, state, rng)
    lin = linearize(model, state)
    nq = model.nq
    ev = Evaluator(model, state)
    fd_x = config_jacobian_fd(ev, pose, q, v, vdot, lam)
    # full tangent, including d(B^T lambda)/dx and (consistent inertia) the dQ/dd terms of inertia and gravity
    np.testing.assert_allclose(lin.K[0], fd_x[:nq], atol=1e-7 * np.abs(fd_x[:nq]).max())
    np.testing.assert_allclose(lin.B[0], fd_x[nq:], atol=1e-8 * np.abs(fd_x[nq:]).max())
    fd_v = vector_jacobian_fd(ev, pose, q, v, vdot, lam, "v")
    np.testing.assert_allclose(lin.C[0], fd_v[:nq], atol=1e-8 * np.abs(fd_v).max())
    fd_a = vector_jacobian_fd(ev, pose, q, v, vdot, lam, "vdot")
    np.testing.assert_allclose(lin.M[0], fd_a[:nq], atol=1e-9 * np.abs(fd_a).max())
    # the quasi-Newton iteration matrix alone (without d(B^T lambda)/dx, dQ/dd) misses by far more than that
    r_k = ev.eval(pose, q, v, vdot, lam, (1.0, 1.0, 0.0, 0.0))[1][:nq, :nq]
    assert np.abs(r_k - fd_x[:nq]).max() > 1e3 * np.abs(lin.K[0] - fd_x[:nq]).max()
    # residual and joint-force input: r = ... - tau on the passive coordinate rows (4.4)
    r0, _ = ev.eval(pose, q, v, vdot, lam, (1.0, 1.0, 0.0, 0.0))
    np.testing.assert_allclose(lin.residual[0], r0[:nq], atol=1e-12 * np.abs(r0).max())
    sel = np.zeros((nq, model.n_jcoord))
    sel[6 * model.n_node + np.arange(model.n_jcoord), np.arange(model.n_jcoord)] = 1.0
    np.testing.assert_allclose(lin.F_joint[0], sel, atol=1e-12)
    assert lin.G_drive.shape == (1, model.nc, 0) and len(lin.labels) == nq


def test_drive_target_input_matrix(rng, device):
    """G_drive = -dPhi/dq_target by central differences; at the initial pose of a commuting joint it is the
    joint's axis column A (Sec. 4.2: B_q = -A at the solution)."""
    b = scene("lumped", drive=Drive.target(0.2))
    model, state = b.finalize(device=device)
    lin0 = linearize(model, state)
    axis = np.zeros(model.nc)
    axis[6 + 5] = 1.0  # joint 1, rotation about its local z
    np.testing.assert_allclose(lin0.G_drive[0, :, 0], axis, atol=1e-9)
    assert lin0.drive_coords.tolist() == [[1, 0]]
    pose, q, v, vdot, lam = random_state(b, model, state, rng)
    lin = linearize(model, state)
    ev = Evaluator(model, state)
    tgt = state.drive_target.numpy().copy()
    cols = []
    for sgn in (1.0, -1.0):
        t = tgt.copy()
        t[0, 3, 0] += sgn * 1e-6
        state.drive_target.assign(t)
        cols.append(ev.eval(pose, q, v, vdot, lam, (1.0, 1.0, 0.0, 0.0))[0][model.nq:])
    state.drive_target.assign(tgt)
    fd = -(cols[0] - cols[1]) / 2e-6
    np.testing.assert_allclose(lin.G_drive[0, :, 0], fd, atol=1e-8 * np.abs(fd).max())
    assert np.abs(fd).max() > 0.1


def test_heterogeneous_batch_matches_each_instance(rng, device):
    """Each instance of a batch (different states and parameters) linearises as it does alone."""
    builders = [scene("lumped"), scene("lumped")]
    builders[1].add_load(builders[1].elements[-1].nodes[1], force=(0.0, 5.0, 0.0))
    from flexwarp.builder import finalize_batch

    model, state = finalize_batch(builders, device=device)
    pose = [jittered_state(bb, model, rng) for bb in builders]
    state.pose.assign(np.array([p for p, _ in pose]))
    state.q.assign(np.array([q for _, q in pose]))
    state.lam.assign(rng.normal(size=(2, model.nc)))
    lin = linearize(model, state)
    for i, bb in enumerate(builders):
        m1, s1 = bb.finalize(device=device)
        s1.pose.assign(state.pose.numpy()[i : i + 1])
        s1.q.assign(state.q.numpy()[i : i + 1])
        s1.lam.assign(state.lam.numpy()[i : i + 1])
        one = linearize(m1, s1)
        for name in ("M", "C", "K", "B", "residual"):
            np.testing.assert_allclose(getattr(lin, name)[i], getattr(one, name)[0], rtol=0, atol=1e-9)


def test_tendon_and_rest_strain_input_matrices(rng, device):
    """F_tendon and F_strain against central differences of the assembled residual in the tension (about 3 N) and
    the rest-strain inputs, at a random pose of a clamped beam with a tendon and curvature inputs."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    beam = b.add_beam((0, 0, 0), (0.4, 0.0, 0.0), 3, Section.circle(0.02), Material(E=1e6, nu=0.45, rho=1100.0))
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    b.add_tendon(beam, offset=(0.0, 0.006), tension=3.0)
    b.add_rest_strain(beam, components=("kappa_y", "kappa_z"))
    model, state = b.finalize(device=device)
    pose, q = jittered_state(b, model, rng, pose_scale=0.01, rot_scale=0.1)
    state.pose.assign(pose[None])
    state.strain_input.assign(rng.normal(size=(1, model.n_strain_input)))
    lin = linearize(model, state)
    ev = Evaluator(model, state)
    nq, z = model.nq, np.zeros(model.nq)
    for name, mat in (("tendon_tension", lin.F_tendon), ("strain_input", lin.F_strain)):
        base = getattr(state, name).numpy().copy()
        assert mat.shape == (1, nq, base.shape[1])
        for c in range(base.shape[1]):
            rs = []
            for sgn in (1.0, -1.0):
                u = base.copy()
                u[0, c] += sgn * 1e-3
                getattr(state, name).assign(u)
                rs.append(ev.eval(pose, q, z, z, np.zeros(model.nc), (1.0, 1.0, 0.0, 0.0))[0][:nq])
            getattr(state, name).assign(base)
            fd = -(rs[0] - rs[1]) / 2e-3
            assert np.abs(fd).max() > 1e-3
            np.testing.assert_allclose(mat[0, :, c], fd, atol=1e-8 * np.abs(fd).max())
