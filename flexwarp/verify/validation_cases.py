"""Validation cases against published results (formulation Sec. 6), gathered under one name:
`from flexwarp.verify import validation_cases as vc`. docs/validation.md is generated from these functions
(validation_report.py) and tests/test_validation.py asserts on the same numbers.

1. roll-up of a cantilever into a full circle, exact (beam_statics.py, Sec. 6.1)
2. 45-degree bend beside Simo & Vu-Quoc, Bathe & Bolourchi and EXUDYN (beam_statics.py, Sec. 6.2)
3. spin-up of a flexible beam, with a linear floating-frame model as an independent check (spinup.py, Sec. 6.4)
4. right-angle cantilever: bounded 3D motion and energy of the free vibration (right_angle.py, Sec. 6.3)
5. rigid two-link arm against its minimal-coordinate ODE (rigid_arm.py, Sec. 6.6)
"""
from __future__ import annotations

from flexwarp.verify.beam_statics import BEND45_LOADS, BEND45_PUBLISHED, bend45, cantilever, rollup
from flexwarp.verify.right_angle import mechanical_energy, right_angle, right_angle_load
from flexwarp.verify.rigid_arm import RR_FORMULATION, rigid_arm
from flexwarp.verify.spinup import SPINUP, spinup_angle, spinup_cases, spinup_exact, spinup_summary

__all__ = [
    "cantilever", "rollup", "BEND45_PUBLISHED", "BEND45_LOADS", "bend45",
    "SPINUP", "spinup_angle", "spinup_exact", "spinup_summary", "spinup_cases",
    "right_angle_load", "mechanical_energy", "right_angle",
    "RR_FORMULATION", "rigid_arm",
]
