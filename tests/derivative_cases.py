"""Scenes and finite-difference helpers of the derivative tests (test_sensitivities, test_adjoint,
test_torch_rollout): the two-link FF arm, a four-bar with a flexible coupler and a target-driven crank."""
import math

import numpy as np

from flexwarp import se3np
from flexwarp.builder import Drive, SceneBuilder
from flexwarp.scenes.two_link_arm import two_link
from flexwarp.sections import ALUMINIUM_6061, Section
from flexwarp.solver import SolverOptions

TIGHT = SolverOptions(dt=1e-2, atol=1e-13, rtol=1e-13, max_iter=60)


def arm(**kw):
    """Two-link FF arm, one element per link, tip payload and joint damping (joint 2 passive)."""
    spec = dict(model="FF", elements=1, payload=0.2, joint_damping=0.3)
    spec.update(kw)
    return two_link(**spec)


def four_bar(coupler_elements=2, crank=0.10, damping=0.02):
    """Crank-rocker four-bar (ground 0.30, crank 0.10, coupler 0.30, rocker 0.25 m) in the xy plane under gravity:
    rigid aluminium crank and rocker, a flexible aluminium coupler; the crank is driven by kind "target" (its angle
    is a per-step input), the other three revolute joints are passive and damped. Returns (builder, coupler Beam)."""
    sq = Section.rectangle(0.012, 0.012)
    mat = ALUMINIUM_6061
    a, d = np.zeros(3), np.array([0.30, 0, 0])
    bpt = np.array([0, crank, 0])
    dist, r1, r2 = np.linalg.norm(d - bpt), 0.30, 0.25
    x = (r1**2 - r2**2 + dist**2) / (2 * dist)
    e = (d - bpt) / dist
    cpt = bpt + x * e + math.sqrt(r1**2 - x**2) * np.array([-e[1], e[0], 0])
    b = SceneBuilder(gravity=(0, -9.81, 0))

    def rigid_bar(p, q):
        length = np.linalg.norm(q - p)
        m = mat.rho * sq.A * length
        ang = math.atan2(q[1] - p[1], q[0] - p[0])
        return b.add_body(m, [m * 2 * sq.I2 / sq.A, m * length**2 / 12, m * length**2 / 12], position=(p + q) / 2,
                          rotation=se3np.rot_z(ang))

    crank_node = rigid_bar(a, bpt)
    coupler = b.add_beam(bpt, cpt, coupler_elements, sq, mat)
    rocker = rigid_bar(d, cpt)
    b.add_joint("revolute", None, crank_node, position=a, drive=Drive.target(0.0))
    b.add_joint("revolute", crank_node, coupler.first, position=bpt, damping=damping)
    b.add_joint("revolute", coupler.last, rocker, position=cpt, damping=damping)
    b.add_joint("revolute", None, rocker, position=d, damping=damping)
    return b, coupler


def crank_targets(batch, steps, dt=TIGHT.dt, rate=3.0):
    """A smooth crank ramp q(t) = rate t^2 / (2 T) sampled at t_{n+1}, (batch, steps, 1)."""
    t = dt * np.arange(1, steps + 1)
    q = rate * t**2 / (2 * t[-1])
    return np.repeat(q[None, :, None], batch, axis=0)


def central_fd(fun, x0, index, eps):
    """(fun(x0 + eps e_index) - fun(x0 - eps e_index)) / (2 eps) for an array argument."""
    xp, xm = np.array(x0, float), np.array(x0, float)
    xp[index] += eps
    xm[index] -= eps
    return (fun(xp) - fun(xm)) / (2 * eps)


def rel_err(a, ref):
    """max |a - ref| / max |ref|."""
    return float(np.max(np.abs(np.asarray(a) - ref)) / max(np.max(np.abs(ref)), 1e-300))


def col_err(a, ref, floor=1e-6):
    """Largest column-wise relative error max_j max_i |a_ij - ref_ij| / max(max_i |ref_ij|, floor max |ref|): each
    column against its own scale, columns below `floor` times the largest entry against that floor."""
    a, ref = np.asarray(a), np.asarray(ref)
    scale = np.max(np.abs(ref), axis=0)
    scale = np.maximum(scale, floor * max(scale.max(), 1e-300))
    return float(np.max(np.max(np.abs(a - ref), axis=0) / scale))


def tendon_arm(n_elem=3):
    """A soft silicone cantilever (rigid clamp) under gravity with two tendons (a straight one to the tip, one to
    the first element's end) and a rest-curvature input on the last element: the tendon-driven soft arm."""
    from flexwarp.sections import Material
    silicone, rod = Material(E=1.0e6, nu=0.45, rho=1100.0), Section.circle(0.02)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    beam = b.add_beam((0, 0, 0), (0.3, 0, 0), n_elem, rod, silicone, name="arm")
    b.add_joint("rigid", None, beam.first)
    b.add_tendon(beam, offset=(0.0, 0.008), tension=1.0, name="upper")
    b.add_tendon(beam, offset=(0.006, 0.0), end=beam.nodes[1], tension=0.5, name="side")
    b.add_rest_strain(beam, components=("kappa_y",), elements=[n_elem - 1])
    return b, beam
