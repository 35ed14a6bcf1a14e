"""Verification cases that a clone can rerun: independent references and the experiments behind
docs/validation.md and the stability bench.

The tests (tests/test_validation.py, tests/test_stability.py) and the bench scripts (bench/validation_report.py,
bench/stability.py) import the same functions from here, so that a document shows exactly what a test measures.

  references            independent references and shared scenes (RR ODE, four-bar, 45-degree bend geometry)
  validation_cases      the published cases under one name:
    beam_statics          roll-up into a circle, 45-degree bend (formulation Sec. 6.1, 6.2)
    spinup                spin-up of a flexible beam, and a linear floating-frame model of it (Sec. 6.4)
    right_angle           right-angle cantilever (Sec. 6.3)
    rigid_arm             rigid two-link arm against its ODE (Sec. 6.6)
  validation_report     runs them and renders docs/validation.md
  stability_cases       the six stability experiments under one name:
    explicit_vs_implicit  symplectic Euler against generalized-alpha (assembled.py: residual and matrices)
    spinup                linear floating frame against the SE(3) beam
    rotation_vector       rotation vector against the Lie-group update; heavy top on a spherical joint
    conditioning          condition number of the iteration matrix, scaled and unscaled (Sec. 4.3)
    oscillation           rho_inf = 1 with constraints (Sec. 5.3)
    largest_step          largest stable and converging step
  stability_report      runs them and renders their tables; stability_chart draws the figure
  static_robustness     stiff-axial cantilever vs the elastica, von Mises truss vs its closed form (Sec. 14)

Each case takes `device` (a Warp device name) where it builds a model, and returns plain numbers and NumPy arrays.
Several need scipy (the test and bench extras).
"""
