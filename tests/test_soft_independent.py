"""Independent checks of issue 13's capabilities (helper Q1), on scenes the other soft-robot tests do not cover:
tendons (two opposite tendons, a tendon with a tip load against the Rucker-Webster BVP, per-instance tensions
changing every step), contact (sphere on a box edge, friction on an incline, Hunt-Crossley restitution against a
scipy ODE of the same law, energy in a frictionless undamped bounce, a capsule body's lever rule, a propped
cantilever on a capsule, a batch where only some instances touch)."""
import math

import numpy as np
import pytest

from flexwarp import se3np
from flexwarp.actuation import set_tendon_tension
from flexwarp.builder import SceneBuilder, finalize_batch
from flexwarp.contact import contact_forces
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static

G = 9.81
SILICONE = Material(E=1.0e6, nu=0.45, rho=1100.0)
ROD = Section.circle(0.02)


def fn_law(delta, k, d0):
    """Elastic normal force of (13.2)."""
    return 0.0 if delta <= 0 else (0.5 * k * delta * delta / d0 if delta < d0 else k * (delta - 0.5 * d0))


def bisect(f, lo, hi, n=200):
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def simulate(model, state, dt, steps, record=None, rho_inf=0.5):
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=rho_inf))
    sim.initialize(state)
    out = []
    for _ in range(steps):
        sim.step(state)
        assert state.status.numpy().max() == 0, "newton did not converge"
        if record is not None:
            out.append(record(state))
    return np.array(out)


# ---------------------------------------------------------------- tendons
def test_two_opposite_tendons_only_compress():
    """Equal tensions at (0, r) and (0, -r): the moments cancel, the beam stays straight with axial strain
    -2T/EA (every node exactly on the shortened axis)."""
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    length, n, r, t = 0.5, 5, 0.007, 2.5
    beam = b.add_beam((0, 0, 0), (length, 0, 0), n, ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    b.add_tendon(beam, offset=(0.0, r), tension=t)
    b.add_tendon(beam, offset=(0.0, -r), tension=t)
    model, state = b.finalize()
    solve_static(model, state, load_steps=2)
    ea = ROD.stiffness(SILICONE)[0, 0]
    x = np.linspace(0, length, n + 1) * (1 - 2 * t / ea)
    np.testing.assert_allclose(state.positions[0], np.column_stack([x, 0 * x, 0 * x]), atol=1e-12)
    np.testing.assert_allclose(state.rotations[0], np.broadcast_to(np.eye(3), (n + 1, 3, 3)), atol=1e-12)


def test_tendon_with_a_tip_load_converges_to_the_rucker_webster_bvp():
    """A straight tendon (bending toward +y) plus a dead tip load along -z: a 3D shape no closed form gives; the
    tip converges at order 2 to the Cosserat-rod tendon BVP extended with the tip load (flexwarp/verify)."""
    from flexwarp.verify.tendon_rod import HelicalRoute, solve_tendon_rod

    length, r, t, force = 0.4, 0.006, 0.4, np.array([0.0, 0.0, -0.05])
    _, p, _ = solve_tendon_rod(length, ROD.stiffness(SILICONE), [(t, HelicalRoute(r, 0.0, 0.0, length))], steps=4,
                               tip_force=force, tol=1e-8)
    err = []
    for n in (8, 16):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        beam = b.add_beam((0, 0, 0), (length, 0, 0), n, ROD, SILICONE)
        b.add_joint("rigid", None, beam.first)
        b.add_tendon(beam, offset=(r, 0.0), tension=t)
        b.add_load(beam.last, force=force)
        model, state = b.finalize()
        solve_static(model, state, load_steps=8, max_iter=100)
        err.append(np.linalg.norm(state.positions[0, -1] - p[-1]))
    assert p[-1][1] > 0.02 and p[-1][2] < -0.1  # both loads matter
    assert err[1] < 1.5e-4 and 3.6 < err[0] / err[1] < 4.4  # measured 4.43e-4, 1.11e-4


def tendon_beam(offset_y, n=4):
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    beam = b.add_beam((0, 0, 0), (0.3, 0, 0), n, ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    b.add_tendon(beam, offset=(offset_y, 0.004))
    b.add_tendon(beam, offset=(-0.005, 0.0), end=beam.nodes[2])
    return b


def test_per_instance_tensions_changing_every_step_equal_solo_runs():
    """A batch of three instances (different routes) whose tensions follow different schedules, written every
    step: each instance's trajectory equals its own batch-1 run to round-off."""
    offs = (0.006, 0.0, -0.004)
    sched = lambda i, k: [0.3 * (i + 1) * abs(math.sin(0.3 * k + i)), 0.2 * (k % 3) * (i != 1)]  # noqa: E731
    steps, dt = 12, 5e-3
    model, state = finalize_batch([tendon_beam(y) for y in offs])
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt))
    sim.initialize(state)
    batch = []
    for k in range(steps):
        set_tendon_tension(model, state, [sched(i, k) for i in range(3)])
        sim.step(state)
        batch.append(state.positions)
    for i, y in enumerate(offs):
        m1, s1 = tendon_beam(y).finalize()
        sim1 = GeneralizedAlpha(m1, SolverOptions(dt=dt))
        sim1.initialize(s1)
        for k in range(steps):
            set_tendon_tension(m1, s1, sched(i, k))
            sim1.step(s1)
            np.testing.assert_allclose(batch[k][i], s1.positions[0], atol=1e-13)
    assert np.abs(batch[-1][0] - batch[-1][1]).max() > 3e-4  # the instances differ (8e-4)
