"""Every tangent against central finite differences of its residual (beams, rigid bodies, gravity, loads,
every joint type, driven joints), at random configurations."""
import numpy as np
import pytest
from harness import Evaluator, config_jacobian_fd, vector_jacobian_fd

from flexwarp import se3np
from flexwarp.builder import Drive, SceneBuilder
from flexwarp.kernels.codes import JointType
from flexwarp.sections import Material, Section

MAT = Material(E=2.0e7, nu=0.3, rho=1000.0)
SEC = Section.rectangle(0.05, 0.08)


def jittered_state(builder, model, rng, pose_scale=0.05, rot_scale=0.3):
    pose = np.array(builder.node_pose)
    for i in range(len(pose)):
        pose[i] = pose[i] @ se3np.exp(np.concatenate([rng.normal(size=3) * pose_scale, rng.normal(size=3) * rot_scale]))
    q = rng.normal(size=max(model.n_jcoord, 1)) * 0.3
    return pose, q


def scene_all_joints(kind, driven=False, inertia="lumped"):
    # the consistent gravity load's tangent leaves out dQ/dd (quasi-Newton, kernels/consistent_gravity.py): no
    # gravity there; test_consistent_gravity_is_exact_for_free_fall checks that load
    gravity = (0.3, -1.0, -9.81) if inertia == "lumped" else (0.0, 0.0, 0.0)
    b = SceneBuilder(gravity=gravity, inertia=inertia)
    beam = b.add_beam((0, 0, 0), (1.0, 0.2, 0.1), 2, SEC, MAT, name="beam")
    body = b.add_body(2.0, [0.1, 0.2, 0.3], position=(1.3, 0.3, 0.2),
                      rotation=se3np.so3_exp(np.array([0.2, -0.1, 0.4])))
    b.add_mass(beam.nodes[1], 0.7, [0.01, 0.02, 0.03], offset=(0.05, -0.02, 0.03))
    b.add_load(beam.last, force=(1.0, -2.0, 3.0), moment=(0.5, 0.2, -0.3))
    b.add_joint("spherical", None, beam.first, position=(0, 0, 0))
    k = JointType.from_label(kind).ncoord
    drive = Drive.sine(0.4, 2.0, 0.3) if driven and k else None
    b.add_joint(kind, beam.last, body, position=(1.15, 0.25, 0.15), axis=(0.2, 0.3, 1.0), pitch=0.05, drive=drive,
                damping=0.7)
    return b


@pytest.mark.parametrize(
    "kind,driven,inertia",
    [("rigid", False, "lumped"), ("revolute", False, "lumped"), ("prismatic", False, "lumped"),
     ("screw", False, "lumped"), ("cylindrical", False, "lumped"), ("planar", False, "lumped"),
     ("spherical", False, "lumped"), ("revolute", True, "lumped"), ("cylindrical", True, "lumped"),
     ("screw", False, "consistent")],
)
def test_assembled_tangents_match_finite_differences(kind, driven, inertia, rng, device):
    b = scene_all_joints(kind, driven, inertia)
    model, state = b.finalize(device=device)
    ev = Evaluator(model, state)
    pose, q = jittered_state(b, model, rng)
    nq, nc = model.nq, model.nc
    zero_v = np.zeros(nq)
    lam = rng.normal(size=nc)
    # configuration tangent K (lambda = 0 and v = vdot = 0, where the omitted terms d(B^T lam)/dq and
    # d(f_inertia)/dq vanish) and the constraint gradient B (any lambda)
    _, mat = ev.eval(pose, q, zero_v, zero_v, np.zeros(nc), (1.0, 1.0, 0.0, 0.0))
    fd = config_jacobian_fd(ev, pose, q, zero_v, zero_v, np.zeros(nc))
    scale = np.abs(fd).max()
    np.testing.assert_allclose(mat[:, :nq], fd, atol=2e-7 * scale)
    # multiplier columns: the dynamic rows' lambda-derivative is B^T
    fd_l = vector_jacobian_fd(ev, pose, q, zero_v, zero_v, lam, "lam")
    np.testing.assert_allclose(mat[:, nq:], fd_l, atol=1e-8 * np.abs(fd_l).max())
    # velocity tangent C_T (+ joint damping) and mass matrix M at random velocities/accelerations
    v = rng.normal(size=nq)
    vdot = rng.normal(size=nq)
    _, mat_c = ev.eval(pose, q, v, vdot, lam, (1.0, 0.0, 0.0, 1.0))
    fd_v = vector_jacobian_fd(ev, pose, q, v, vdot, lam, "v")
    np.testing.assert_allclose(mat_c[:nq, :nq], fd_v[:nq], atol=1e-7 * np.abs(fd_v).max())
    _, mat_m = ev.eval(pose, q, v, vdot, lam, (1.0, 0.0, 1.0, 0.0))
    fd_a = vector_jacobian_fd(ev, pose, q, v, vdot, lam, "vdot")
    np.testing.assert_allclose(mat_m[:nq, :nq], fd_a[:nq], atol=1e-8 * np.abs(fd_a).max())
    assert np.abs(mat).max() > 0 and np.abs(fd_v).max() > 0


def test_driven_joint_time_derivative(rng, device):
    """The acceleration-level constraint used for consistent initial conditions equals the second time
    derivative of Phi along the motion (d2/dt2 of Phi(H exp(t v), q(t)) at fixed vdot = 0)."""
    b = scene_all_joints("revolute", driven=True)
    model, state = b.finalize(device=device)
    ev = Evaluator(model, state)
    pose, q = jittered_state(b, model, rng)
    v = rng.normal(size=model.nq) * 0.5

    def phi_at(t):
        p = np.array([pose[i] @ se3np.exp(t * v[6 * i : 6 * i + 6]) for i in range(model.n_node)])
        qq = q + t * v[6 * model.n_node :]
        r, _ = ev.eval(p, qq, v, np.zeros(model.nq), np.zeros(model.nc), (1.0, 0.0, 1.0, 0.0), time_offset=t)
        return r[model.nq :]

    dt = 1e-3
    fd2 = (phi_at(dt) - 2 * phi_at(0.0) + phi_at(-dt)) / dt**2
    acc = _acc_level(ev, pose, q, v)
    np.testing.assert_allclose(acc, fd2, atol=1e-4 * (1 + np.abs(fd2).max()))


def _acc_level(ev, pose, q, v):
    import warp as wp

    from flexwarp.kernels.lie import mat66d
    from flexwarp.solver import assemble

    m = ev.model
    dev = m.device
    ev.ws.active.fill_(1)
    assemble(m, ev.ws, ev.state, wp.array(pose[None], dtype=wp.mat44d, device=dev),
             wp.array(np.tile(np.eye(6), (1, m.n_node, 1, 1)), dtype=mat66d, device=dev),
             wp.array(q[None], dtype=wp.float64, device=dev), wp.array(v[None], dtype=wp.float64, device=dev),
             wp.zeros((1, m.nq), dtype=wp.float64, device=dev), wp.zeros((1, m.nc), dtype=wp.float64, device=dev),
             1.0, 0.0, 1.0, 0.0, acc_level=1)
    return ev.ws.resid.numpy()[0, m.nq :].copy()


@pytest.mark.parametrize("inertia", ["lumped", "consistent"])
def test_consistent_gravity_is_exact_for_free_fall(inertia, device):
    """A beam on a vertical prismatic joint falls freely: every node accelerates at g with no rotation and the
    joint carries no load (a lumped load with a consistent mass would spin the nodes)."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81), inertia=inertia)
    beam = b.add_beam((0, 0, 0), (1.2, 0.3, 0.0), 3, SEC, MAT)
    b.add_joint("prismatic", None, beam.first, position=(0, 0, 0), axis=(0, 0, 1))
    model, state = b.finalize(device=device)
    from flexwarp.solver import GeneralizedAlpha, SolverOptions

    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2))
    sim.initialize(state)
    acc = state.vdot.numpy()[0]
    rot = state.pose.numpy()[0, :, :3, :3]
    for i in range(model.n_node):
        np.testing.assert_allclose(rot[i] @ acc[6 * i : 6 * i + 3], [0, 0, -9.81], atol=1e-9)
        np.testing.assert_allclose(acc[6 * i + 3 : 6 * i + 6], 0.0, atol=1e-8)
    np.testing.assert_allclose(state.lam.numpy()[0], 0.0, atol=1e-8)
