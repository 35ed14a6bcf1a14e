"""Control with the simulator in the loop (issue 15): rollouts of the controller's model from the plants' state on
the device, MPPI and adjoint-gradient MPC, PD and open-loop baselines (docs/control.md); input shapers (shapers.py)
and adjoint-optimised moves (move_optimization.py) for vibration-free moves (docs/vibration_free_move.md)."""
from flexwarp.control.arm import Arm, ArmConfig, node_map
from flexwarp.control.closed_loop import (
                                          AdjointController,
                                          MPPIController,
                                          OpenLoopController,
                                          PDController,
                                          run_closed_loop,
                                          scores,
)
from flexwarp.control.costs import CostWeights
from flexwarp.control.gradient_mpc import AdjointOptimiser, GradientMPC, optimise_open_loop
from flexwarp.control.mppi import MPPI, mppi_update
from flexwarp.control.replicate import NodeMap, Replicator
from flexwarp.control.rollouts import Rollouts
from flexwarp.control.study import StudyConfig, run_study, score_table, summary
from flexwarp.control.tasks import Task, inverse_kinematics

__all__ = ["Arm", "ArmConfig", "node_map", "AdjointController", "MPPIController", "OpenLoopController",
           "PDController", "run_closed_loop", "scores", "CostWeights", "AdjointOptimiser", "GradientMPC",
           "optimise_open_loop", "MPPI", "mppi_update", "NodeMap", "Replicator", "Rollouts", "StudyConfig",
           "run_study", "score_table", "summary", "Task", "inverse_kinematics"]
