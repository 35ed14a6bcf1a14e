"""Contact tangents (formulation Sec. 13.4) against central finite differences of the assembled residual: the
contact part is isolated as the difference between a scene with its contact pairs and the same scene without
them, at random penetrating configurations and non-zero velocities, so that the configuration derivative of the
damping and friction forces is checked along with the elastic part."""
import numpy as np
import pytest
from harness import Evaluator

from flexwarp import se3np
from flexwarp.builder import SceneBuilder
from flexwarp.contact import contact_forces
from flexwarp.sections import Material, Section

MAT = Material(E=2.0e6, nu=0.3, rho=1100.0)
SEC = Section.circle(0.04)  # outer radius 0.02 m


def contact_scene(with_contact: bool, smoothing: float):
    b = SceneBuilder(gravity=(0.3, -1.0, -9.81))
    beam = b.add_beam((0.0, 0.0, 0.012), (0.6, 0.1, -0.02), 3, SEC, MAT, name="beam")
    ball = b.add_body(1.5, [0.01, 0.02, 0.015], position=(1.0, 0.0, 0.3),
                      rotation=se3np.so3_exp(np.array([0.3, -0.2, 0.5])))
    rod = b.add_body(0.8, [0.004, 0.02, 0.02], position=(-0.5, 0.3, 0.17))
    ground = b.add_ground((0.0, 0.0, 0.0), (0.05, -0.02, 1.0))
    dome = b.add_obstacle("sphere", (0.3, 0.05, -0.3), size=0.33)
    block = b.add_obstacle("box", (1.02, 0.01, 0.1), se3np.so3_exp(np.array([0.0, 0.1, 0.3])), (0.2, 0.15, 0.12))
    pole = b.add_obstacle("capsule", (-0.5, 0.3, 0.05), se3np.so3_exp(np.array([0.1, 1.6, 0.0])), (0.1, 0.12))
    if with_contact:
        law = dict(damping=1.0, friction=0.6, slip_velocity=0.05, smoothing=smoothing)
        b.add_contact(beam, ground, 2e4, **law)  # line contact, r = 0.02
        b.add_contact(beam, dome, 5e3, on="nodes", **law)
        b.add_contact(ball, block, 8e3, radius=0.1, offset=(0.01, -0.02, -0.03), **law)
        b.add_contact(rod, pole, 6e3, radius=0.06, offset=(-0.15, 0.0, -0.02), end_offset=(0.15, 0.01, 0.0),
                      samples=3, **law)
    return b


def jitter(builder, rng):
    pose = np.array(builder.node_pose)
    for i in range(len(pose)):
        pose[i] = pose[i] @ se3np.exp(np.concatenate([rng.normal(size=3) * 0.002, rng.normal(size=3) * 0.1]))
    return pose


def perturbed(pose, node, k, eps):
    p = pose.copy()
    dx = np.zeros(6)
    dx[k] = eps
    p[node] = p[node] @ se3np.exp(dx)
    return p


@pytest.mark.parametrize("smoothing", [4e-3, 1e-2])
def test_contact_tangents_match_finite_differences(smoothing, rng, device):
    """K (elastic, damping and friction parts under right perturbations at fixed body velocities) and C (velocity
    derivative of damping and friction) of every candidate kind against every obstacle shape."""
    bc, b0 = contact_scene(True, smoothing), contact_scene(False, smoothing)
    (mc, sc), (m0, s0) = bc.finalize(device=device), b0.finalize(device=device)
    ec, e0 = Evaluator(mc, sc), Evaluator(m0, s0)
    pose = jitter(bc, rng)
    nq, n = mc.nq, mc.n
    v = rng.normal(size=nq) * 0.3
    zero_a, lam = np.zeros(nq), np.zeros(max(mc.nc, 1))

    def contact_part(p, vel, scales):
        rc, kc = ec.eval(p, np.zeros(1), vel, zero_a, lam, scales)
        r0, k0 = e0.eval(p, np.zeros(1), vel, zero_a, lam, scales)
        return rc - r0, kc - k0

    # every pair touches, in both regimes of (13.2): delta below and above delta_0
    sc.pose.assign(pose[None])
    sc.v.assign(v[None])
    forces = contact_forces(mc, sc)
    assert np.count_nonzero(np.linalg.norm(forces["nodes"][0], axis=1)) >= 6
    assert np.count_nonzero(np.linalg.norm(forces["elements"][0], axis=1)) >= 4
    _, mat_k = contact_part(pose, v, (1.0, 1.0, 0.0, 0.0))
    eps = 1e-7
    fd = np.zeros((n, nq))
    for i in range(mc.n_node):
        for k in range(6):
            rp, _ = contact_part(perturbed(pose, i, k, eps), v, (1.0, 1.0, 0.0, 0.0))
            rm, _ = contact_part(perturbed(pose, i, k, -eps), v, (1.0, 1.0, 0.0, 0.0))
            fd[:, 6 * i + k] = (rp - rm) / (2 * eps)
    scale = np.abs(fd).max()
    assert scale > 1e3
    np.testing.assert_allclose(mat_k[:, :nq], fd, atol=1e-8 * scale)
    # velocity tangent: damping and friction
    _, mat_c = contact_part(pose, v, (1.0, 0.0, 0.0, 1.0))
    fd_v = np.zeros((n, nq))
    for j in range(nq):
        vp, vm = v.copy(), v.copy()
        vp[j] += eps
        vm[j] -= eps
        rp, rm = contact_part(pose, vp, (1.0, 0.0, 0.0, 0.0))[0], contact_part(pose, vm, (1.0, 0.0, 0.0, 0.0))[0]
        fd_v[:, j] = (rp - rm) / (2 * eps)
    scale_v = np.abs(fd_v).max()
    assert scale_v > 1.0
    np.testing.assert_allclose(mat_c[:, :nq], fd_v, atol=1e-8 * scale_v)
