"""Stability where methods fail: each experiment runs a weak method and flexwarp's on the same problem.

1. explicit: symplectic (semi-implicit) Euler on the flexible arm's assembled forces and mass matrix (constraints at
   acceleration level) diverges above ~1e-5 s (shear-rotary-inertia mode sqrt(kGA/rhoI) ~ 2.2e5 rad/s), where the
   implicit Lie-group generalized-alpha runs at 1e-2 s (explicit_vs_implicit.py).
2. floating frame: a linear floating-frame model (small-deflection FE in the rotating frame, no geometric stiffening)
   of the Simo & Vu-Quoc spin-up loses centrifugal stiffening and diverges; the SE(3) beam stays bounded and matches
   the linear model *with* stiffening (spinup.py).
3. rotation vector: integrating the rotation vector of a tumbling free body additively (RK4 on psi' = T^-1(psi) w)
   breaks when |psi| nears 2 pi unless psi is reset past pi; the Lie-group update H <- H exp(h Dq) does not care.
   flexwarp's spherical joint re-charts its exponential coordinates past pi (rotation_vector.py).
4. conditioning: cond(S_t) of the unscaled iteration matrix grows like h^-4, the scaled one stays flat; effect on a
   float32 linear solve; Newton iteration counts (float64) for both (conditioning.py).
5. rho_inf = 1 with constraints: undamped period-2h oscillation of accelerations and multipliers (RR arm, four-bar)
   against rho_inf < 1 (oscillation.py).
6. largest stable and converging step per model and rho_inf (scan + bisection), over the full 2 pi s benchmark run
   (largest_step.py).

This module gathers them under one name: `from flexwarp.verify import stability_cases as st`.
"""
from __future__ import annotations

from flexwarp.verify.conditioning import conditioning, iteration_matrix, newton_counts, slope
from flexwarp.verify.explicit_vs_implicit import explicit_critical_step, explicit_euler, highest_frequency, implicit_run
from flexwarp.verify.largest_step import lab_split, largest_step, passes
from flexwarp.verify.oscillation import oscillation_run
from flexwarp.verify.references import four_bar_builder
from flexwarp.verify.rotation_vector import (
    TOP_INERTIA,
    TOP_MASS,
    free_body_reference,
    heavy_top_spherical,
    lie_group_free_body,
    rotation_vector_rk4,
    so3_tan_inv,
)
from flexwarp.verify.spinup import first_bending_frequency_clamped, floating_frame_spinup, spinup_exact, spinup_summary

__all__ = [
    "explicit_euler", "implicit_run", "highest_frequency", "explicit_critical_step",
    "floating_frame_spinup", "first_bending_frequency_clamped", "spinup_exact", "spinup_summary",
    "TOP_INERTIA", "TOP_MASS", "free_body_reference", "so3_tan_inv", "rotation_vector_rk4", "lie_group_free_body",
    "heavy_top_spherical",
    "iteration_matrix", "conditioning", "newton_counts", "slope",
    "oscillation_run", "four_bar_builder",
    "passes", "largest_step", "lab_split",
]
