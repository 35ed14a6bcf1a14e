"""Options of the generalized-alpha solver, declared once (SOLVER_FIELDS), and its coefficients (Sec. 5.1)."""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from flexwarp.io.schema import REQUIRED, Field, check_fields

# issue 16: structured-solve variants (kernels.linear_solvers.STRUCTURED_VARIANTS) for speed trials, accepted as
# SolverOptions.linear_solver from Python (not in scene files or sweeps); the defaults are unchanged
STRUCTURED_VARIANTS = ("structured_pivot", "structured_swap", "structured_nopivot", "structured_nopivot_cols",
                       "structured_swap_cols", "structured_nopivot_cols_lb4", "structured_nopivot_cols_lb3")


def alpha_coefficients(rho_inf: float):
    """alpha_m = (2 rho - 1)/(rho + 1), alpha_f = rho/(rho + 1), gamma = 1/2 + alpha_f - alpha_m,
    beta = (gamma + 1/2)^2 / 4 (Sec. 5.1)."""
    am = (2 * rho_inf - 1) / (rho_inf + 1)
    af = rho_inf / (rho_inf + 1)
    gamma = 0.5 + af - am
    beta = 0.25 * (gamma + 0.5) ** 2
    return am, af, gamma, beta


SOLVER_FIELDS = (
    Field("dt", "float", "s", REQUIRED, low=0.0, low_open=True, high=1e3, doc="time step h"),
    Field("rho_inf", "float", "-", 0.5, low=0.0, high=1.0,
          doc="spectral radius at infinite frequency (numerical damping)"),
    Field("max_iter", "int", "-", 25, low=1, high=1000, doc="Newton iterations per step before an instance fails"),
    Field("atol", "float", "m, rad", 1e-10, low=0.0, low_open=True, doc="absolute increment tolerance"),
    Field("rtol", "float", "-", 1e-8, low=0.0, doc="relative increment tolerance"),
    Field("scaled", "bool", "", True, doc="Bottasso scaling of the iteration matrix (Sec. 4.3)"),
    Field("linear_solver", "choice", "", "auto", choices=("auto", "structured", "dense"),
          doc="structured elimination (auto: unless beam elements form a cycle) or the dense LU reference"),
    Field("use_graphs", "bool", "", True, doc="replay the step from captured graphs after the first one"),
    Field("coordinates", "choice", "", "nodal", choices=("nodal", "joint"),
          doc="nodal: every body a node on SE(3), joints by multipliers; joint: a tree of rigid bodies stepped on "
              "its joint coordinates (Sec. 15; refused for any beam, loop or multi-coordinate joint)"),
    # issue 16 item 6: the consistent inertia's iteration-matrix tangent
    Field("inertia_tangent", "choice", "", "mass_gyro", choices=("exact", "mass_gyro"),
          doc="consistent inertia's iteration-matrix tangent: mass_gyro (mass matrix and the gyroscopic velocity "
              "tangent, from a step's first iteration; formulation (2.11a), kernels/beam_inertia_mass.py) or exact "
              "(mass, velocity and gravity tangents at every iteration): same residual, results equal to the Newton "
              "tolerance, the mass_gyro step about 2.7x cheaper"),
)
"""SolverOptions' fields, declared once: scene files ([solver]) and sweep configs read the same declarations."""


def solver_field(name: str) -> Field:
    """The declaration of one SolverOptions field ("dt", "rho_inf", ...)."""
    return next(f for f in SOLVER_FIELDS if f.name == name)


@dataclass
class SolverOptions:
    """Options of the generalized-alpha solver; fields, units and bounds in SOLVER_FIELDS."""

    dt: float
    rho_inf: float = 0.5
    max_iter: int = 25
    atol: float = 1e-10
    rtol: float = 1e-8
    scaled: bool = True
    linear_solver: str = "auto"
    use_graphs: bool = True
    coordinates: str = "nodal"
    inertia_tangent: str = "mass_gyro"  # issue 16 item 6

    def __post_init__(self):
        if isinstance(self.dt, np.floating):
            self.dt = float(self.dt)
        solver = self.linear_solver
        if solver in STRUCTURED_VARIANTS:  # issue 16 speed trials: Python API only, checked as "structured"
            self.linear_solver = "structured"
        try:
            check_fields("SolverOptions", SOLVER_FIELDS, self)
        finally:
            self.linear_solver = solver


# ---- set-up warning (issue 17) ----
class UndampedConstraintWarning(UserWarning):
    """rho_inf = 1 (no numerical damping) with joint constraints (formulation Sec. 5.3)."""


def warn_undamped_constraints(options: SolverOptions, n_joint: int):
    """One warning when rho_inf = 1 meets joint constraints: the index-3 iteration then keeps a growing period-2h
    oscillation of accelerations and multipliers (formulation Sec. 5.3; bench/stability.py case 5)."""
    if options.rho_inf >= 1.0 and n_joint > 0:
        warnings.warn(f"rho_inf = 1 with {n_joint} joint(s): no numerical damping of the constraint's period-2h "
                      "oscillation, which grows until Newton fails (a passive pendulum after ~9 s); use rho_inf <= 0.9 "
                      "(see bench/stability.py case 5 and docs/formulation.md Sec. 5.3)", UndampedConstraintWarning,
                      stacklevel=3)
