"""Verification cases that a clone can rerun: independent references and the experiments behind
docs/validation.md and the stability bench.

The tests (tests/test_validation.py, tests/test_stability.py) and the bench scripts (bench/validation_report.py,
bench/stability.py) import the same functions from here, so that a document shows exactly what a test measures.

  references            independent references and shared scenes (RR ODE, four-bar, 45-degree bend geometry)
  validation_cases      published cases (roll-up, 45-degree bend, spin-up, right-angle cantilever, rigid arm)
  validation_report     computes them and writes the markdown of docs/validation.md
  stability_cases       where weak methods fail and flexwarp's does not (six experiments)
  stability_report      computes them, tabulates and charts them

Each case takes `device` (a Warp device name) and returns plain numbers and NumPy arrays. Several need scipy
(the test and bench extras).
"""
