"""Independent references and shared scenes used by the tests, the validation report and the benchmarks:
the minimal-coordinate ODE of the rigid two-link arm (formulation Sec. 6.6), a crank-rocker four-bar with a
flexible coupler, and the 45-degree bend geometry (Sec. 6.2)."""
from __future__ import annotations

import math

import numpy as np

from flexwarp import se3np
from flexwarp.builder import Drive, SceneBuilder
from flexwarp.scenes import TwoLinkSpec
from flexwarp.sections import Material, Section


def rr_reference(t_eval, spec=None):
    """Planar minimal-coordinate ODE of the rigid RR arm with q1 = t - sin t (formulation Sec. 6.6): elbow angle at
    t_eval (DOP853, rtol 1e-12). Needs scipy (a test/bench extra)."""
    from scipy.integrate import solve_ivp

    spec = spec or TwoLinkSpec()
    sec = Section.tube(spec.d_outer, spec.d_inner)
    m2 = spec.material.rho * sec.A * spec.length2
    l1, l2 = spec.length1, spec.length2
    rsq = 2 * (sec.I2 + sec.I3) / sec.A  # r_e^2 + r_i^2
    i2 = m2 * (3 * rsq + l2**2) / 12

    def rhs(t, y):
        th2, w2 = y
        th1d, th1dd = 1 - math.cos(t), math.sin(t)
        m21 = i2 + m2 * (l2**2 / 4 + l1 * l2 / 2 * math.cos(th2))
        m22 = i2 + m2 * l2**2 / 4
        return [w2, -(m21 * th1dd + m2 * l1 * l2 / 2 * math.sin(th2) * th1d**2) / m22]

    t_eval = np.asarray(t_eval, dtype=float)
    sol = solve_ivp(rhs, (0, t_eval[-1]), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t_eval)
    return sol.y[0]


def four_bar_builder(rate=2.0):
    """Crank-rocker four-bar (Grashof: ground 0.30, crank 0.10, coupler 0.30, rocker 0.25 m): rigid steel crank
    and rocker, flexible coupler of 4 elements; the crank is driven at a constant rate through full turns."""
    steel = Material(207e9, 0.3, 7800.0)
    sq = Section.rectangle(0.016, 0.016)
    a, d = np.zeros(3), np.array([0.30, 0, 0])
    bpt = np.array([0, 0.10, 0])
    # C from |C - B| = 0.30, |C - D| = 0.25 (upper branch)
    dist, r1, r2 = np.linalg.norm(d - bpt), 0.30, 0.25
    x = (r1**2 - r2**2 + dist**2) / (2 * dist)
    e = (d - bpt) / dist
    cpt = bpt + x * e + math.sqrt(r1**2 - x**2) * np.array([-e[1], e[0], 0])
    b = SceneBuilder(gravity=(0, -9.81, 0))

    def rigid_bar(p, q):
        length = np.linalg.norm(q - p)
        m = steel.rho * sq.A * length
        ang = math.atan2(q[1] - p[1], q[0] - p[0])
        return b.add_body(m, [m * 2 * sq.I2 / sq.A, m * length**2 / 12, m * length**2 / 12], position=(p + q) / 2,
                          rotation=se3np.rot_z(ang))

    crank = rigid_bar(a, bpt)
    coupler = b.add_beam(bpt, cpt, 4, sq, steel)
    rocker = rigid_bar(d, cpt)
    b.add_joint("revolute", None, crank, position=a, drive=Drive.constant_velocity(rate, q0=0.0))
    b.add_joint("revolute", crank, coupler.first, position=bpt)
    b.add_joint("revolute", coupler.last, rocker, position=cpt)
    b.add_joint("revolute", None, rocker, position=d)
    return b


def bend45_poses(n, radius=100.0):
    out = []
    for k in range(n + 1):
        phi = math.pi / 4 * k / n
        out.append(se3np.make(se3np.rot_z(phi), [radius * math.sin(phi), radius * (1 - math.cos(phi)), 0.0]))
    return out


# formulation Sec. 6.2: our SE(3) element with J = 0.141 (matches EXUDYN to the printed digits)
BEND45 = {
    8: {300: (58.60, 22.14, 40.36), 450: (52.05, 18.40, 48.57), 600: (46.98, 15.59, 53.46)},
    16: {300: (58.55, 22.12, 40.45), 450: (51.99, 18.38, 48.67), 600: (46.92, 15.57, 53.57)},
}
