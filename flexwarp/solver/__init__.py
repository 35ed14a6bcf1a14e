"""The solver layer: options, the Newton system (assembly and linear solve), the Lie-group generalized-alpha
integrator and the static solver (formulation Sec. 4.3, 5).

  options            SOLVER_FIELDS, SolverOptions, alpha_coefficients
  elimination        elimination_plan of the structured linear solver
  workspace          Workspace (scratch arrays), block_array, zero
  newton_system      assemble, dense_matrix, linear_solve
  generalized_alpha  GeneralizedAlpha
  static             solve_static (with held coordinates)
  static_system      StaticSystem: the globalised statics' Newton system (mixed tangent, kept matrix, trials)
  static_paths       StaticResult, the line-search Newton and its load stepping (Sec. 14.3, 14.4)
  static_arc         arc-length continuation (Sec. 14.5, 14.6)
  rigid_tree         JointCoordinates, make_solver: rigid trees on joint coordinates (Sec. 15)
"""
from flexwarp.solver.elimination import elimination_plan
from flexwarp.solver.generalized_alpha import GeneralizedAlpha
from flexwarp.solver.newton_system import assemble, dense_matrix, linear_solve
from flexwarp.solver.options import SOLVER_FIELDS, SolverOptions, alpha_coefficients
from flexwarp.solver.rigid_tree import JointCoordinates, make_solver
from flexwarp.solver.static import held_coordinates, solve_static
from flexwarp.solver.static_paths import StaticResult
from flexwarp.solver.workspace import Workspace, block_array, zero

__all__ = [
    "GeneralizedAlpha", "SolverOptions", "SOLVER_FIELDS", "solve_static", "held_coordinates", "alpha_coefficients",
    "Workspace", "block_array", "zero", "assemble", "dense_matrix", "linear_solve", "elimination_plan",
    "StaticResult", "JointCoordinates", "make_solver",
]
