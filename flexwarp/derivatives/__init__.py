"""Derivatives of the simulation (issue 14).

Linearisation and modes (docs/derivatives.md):
  linearize  Linearization, linearize: M, C, K, B and input matrices about a state
  modes      Modes, modes, modes_of: natural frequencies and mode shapes of the constrained system
  damped_modes  DampedModes, damped_modes, damped_modes_of: complex eigenvalues and damping ratios

Trajectory sensitivities and adjoint gradients (docs/derivatives_adjoint.md):
  step_jacobians  StepJacobians, StepLinearization: Jacobians of one converged generalized-alpha step
  structured      block sets of the step matrices, their NumPy elimination (Woodbury for cross blocks), block_plan
  block_ops       products and structured solves of the step's block matrices on the device (or NumPy)
  parameters      Param, ParamSet: linear parameter directions in stiffness, mass, load and damping arrays
  inputs          InputMap: per-step joint forces and drive targets
  outputs         NodePoint, JointCoord, Velocity: outputs with their tangent Jacobians
  rollout         Rollout, Tape: the differentiable forward run (stored or checkpointed)
  sensitivities   sensitivities: forward (direct) sensitivities to parameters
  static_sensitivity  static_sensitivity: dx/dtheta of a static equilibrium (a rollout's static start)
  adjoint         vjp, gradient: discrete adjoint, one transposed solve per step
  costs           TrackingCost, point_distance_cost
  torch_rollout   RolloutFunction, rollout_torch: torch.autograd.Function (imports torch lazily)
"""
from flexwarp.derivatives.adjoint import gradient, vjp
from flexwarp.derivatives.costs import TrackingCost, point_distance_cost
from flexwarp.derivatives.damped_modes import DampedModes, damped_modes, damped_modes_of
from flexwarp.derivatives.inputs import InputMap
from flexwarp.derivatives.linearize import Linearization, linearize
from flexwarp.derivatives.modes import Modes, modes, modes_of
from flexwarp.derivatives.outputs import JointCoord, NodePoint, Velocity
from flexwarp.derivatives.parameters import Param, ParamSet
from flexwarp.derivatives.rollout import Rollout, Tape
from flexwarp.derivatives.sensitivities import sensitivities
from flexwarp.derivatives.static_sensitivity import static_sensitivity
from flexwarp.derivatives.step_jacobians import StepJacobians, StepLinearization

__all__ = ["Linearization", "linearize", "Modes", "modes", "modes_of", "DampedModes", "damped_modes", "damped_modes_of"]
__all__ += ["gradient", "vjp", "TrackingCost", "point_distance_cost", "InputMap", "JointCoord", "NodePoint",
            "Velocity", "Param", "ParamSet", "Rollout", "Tape", "sensitivities", "StepJacobians",
            "StepLinearization", "static_sensitivity"]
