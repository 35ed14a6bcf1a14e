"""Derivatives of the simulation (issue 14): linearisation and modes (docs/derivatives.md).

  linearize  Linearization, linearize: M, C, K, B and input matrices about a state
  modes      Modes, modes, modes_of: natural frequencies and mode shapes of the constrained system
"""
from flexwarp.derivatives.linearize import Linearization, linearize
from flexwarp.derivatives.modes import Modes, modes, modes_of

__all__ = ["Linearization", "linearize", "Modes", "modes", "modes_of"]
