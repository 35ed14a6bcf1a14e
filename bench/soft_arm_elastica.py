"""The soft arm of flexwarp.scenes.soft_arm in PyElastica (pyelastica, the bench extra): the same rod, the same
drive, tip positions at given times and the wall time of the stepping loop.

Model: CosseratRod.straight_rod(n_elem, start 0, direction, normal, length, radius per element, density,
youngs_modulus = E, shear_modulus = E / (2 (1 + poisson))) (its section: shear coefficient 27/28, J = 2 I, the
same numbers as soft_arm.rod_section); OneEndFixedBC on node 0 and director 0 (the clamp); PositionVerlet, no
damping (flexwarp's beam has none). Drives:
  gravity     GravityForces(g) switched on at t = 0 on the straight arm at rest;
  curvature   rest curvature kappa0(t) = k0 min(t / t_ramp, 1) about the rod's d1 (the normal) on every Voronoi
              domain (rod.rest_kappa; flexwarp: rest strain of bend-3, the curvature about its local z = d1).
"""
from __future__ import annotations

import math
import time

import numpy as np

try:
    import elastica as ea
except ImportError:  # pragma: no cover - the bench extra is optional
    ea = None


def available() -> bool:
    return ea is not None


def _collection():
    class ArmSim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing):
        pass

    return ArmSim()


class _RampedRestCurvature(ea.NoForces if ea is not None else object):
    """Rest curvature about d1 ramped linearly to k0 over t_ramp (written into rod.rest_kappa every stage)."""

    def __init__(self, k0: float, t_ramp: float):
        super().__init__()
        self.k0, self.t_ramp = float(k0), float(t_ramp)

    def apply_torques(self, system, time=0.0):
        f = min(float(time) / self.t_ramp, 1.0) if self.t_ramp > 0 else 1.0
        system.rest_kappa[0, :] = self.k0 * f


def build(spec, drive: dict):
    """(simulator, rod) of the soft arm `spec` (a SoftArmSpec) under `drive` (see the module doc)."""
    from flexwarp.scenes.soft_arm import arm_radii

    r_elem, _ = arm_radii(spec)
    sim = _collection()
    rod = ea.CosseratRod.straight_rod(
        spec.elements, np.zeros(3), np.asarray(spec.direction, float), np.asarray(spec.normal, float),
        spec.length, base_radius=r_elem, density=spec.rho, youngs_modulus=spec.E,
        shear_modulus=spec.E / (2 * (1 + spec.poisson)))
    sim.append(rod)
    sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
    if drive["kind"] == "gravity":
        sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.asarray(drive["g"], float))
    elif drive["kind"] == "curvature":
        sim.add_forcing_to(rod).using(_RampedRestCurvature, k0=drive["k0"], t_ramp=drive["t_ramp"])
    else:
        raise ValueError(f"unknown drive {drive['kind']!r}")
    sim.finalize()
    return sim, rod


def run(spec, drive: dict, dt: float, sample_every: float, t_end: float):
    """Tip positions (n_samples, 3) at t = sample_every, 2 sample_every, ..., t_end, the wall time [s] of the
    stepping loop (median time per sample interval x intervals; build and numba compilation excluded) and ok.
    Stops early (NaN rows, ok False) once the tip leaves a ball of 3 lengths (diverged)."""
    sim, rod = build(spec, drive)
    stepper = ea.PositionVerlet()
    per = int(round(sample_every / dt))
    if per < 1 or abs(per * dt - sample_every) > 1e-9 * sample_every:
        raise ValueError(f"dt {dt} must divide the sample interval {sample_every}")
    n_samples = int(round(t_end / sample_every))
    out = np.full((n_samples, 3), np.nan)
    t = np.float64(0.0)
    walls = []
    for k in range(n_samples):
        t0 = time.perf_counter()
        for _ in range(per):
            t = stepper.step(sim, t, np.float64(dt))
        walls.append(time.perf_counter() - t0)
        wall = float(np.median(walls)) * n_samples  # robust against the other processes of a shared CPU
        tip = rod.position_collection[:, -1]
        if not (np.all(np.isfinite(tip)) and np.linalg.norm(tip) < 3 * spec.length):
            return out, wall, False
        out[k] = tip
    return out, wall, True


def warm_up(spec, drive: dict):
    """Runs a few steps so that numba has compiled everything before timing."""
    run(spec, drive, 1e-5, 1e-5, 3e-5)


def largest_stable(spec, drive: dict, t_end: float, candidates) -> tuple[float, float]:
    """(largest stable dt among the increasing `candidates`, smallest unstable one or NaN): stable = the tip stays
    finite and bounded up to t_end."""
    best, first_bad = math.nan, math.nan
    for dt in candidates:
        _, _, ok = run(spec, drive, dt, dt * max(1, int(round(0.01 / dt))), t_end)
        if not ok:
            first_bad = dt
            break
        best = dt
    return best, first_bad
