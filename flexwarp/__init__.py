"""flexwarp: batched flexible-manipulator simulation on Warp.

Public API: SceneBuilder, Drive, finalize_batch, Section, Material, SolverOptions, GeneralizedAlpha,
solve_static, Model, State.
"""
import warp as _wp

if _wp.config.log_level is None or _wp.config.log_level < _wp.LOG_WARNING:
    _wp.config.log_level = _wp.LOG_WARNING  # silence per-module "load" lines

from flexwarp.builder import Drive, SceneBuilder, finalize_batch  # noqa: E402
from flexwarp.errors import InputError  # noqa: E402
from flexwarp.model import Model, State  # noqa: E402
from flexwarp.sections import Material, Section  # noqa: E402
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static  # noqa: E402

__all__ = ["Drive", "SceneBuilder", "finalize_batch", "InputError", "Model", "State", "Material", "Section",
           "GeneralizedAlpha", "SolverOptions", "solve_static"]
