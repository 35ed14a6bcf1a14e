"""flexwarp: batched flexible-manipulator simulation on Warp.

Public API: SceneBuilder, Drive, finalize_batch, Section, Material, SolverOptions, GeneralizedAlpha,
solve_static, Model, State, the codes JointType, DriveKind, Status, and parse_label for two-link model labels.
"""
from importlib.metadata import PackageNotFoundError as _NotInstalled
from importlib.metadata import version as _version

import warp as _wp

if _wp.config.log_level is None or _wp.config.log_level < _wp.LOG_WARNING:
    _wp.config.log_level = _wp.LOG_WARNING  # silence per-module "load" lines

from flexwarp.builder import Drive, SceneBuilder, finalize_batch  # noqa: E402
from flexwarp.errors import InputError  # noqa: E402
from flexwarp.kernels.codes import DriveKind, JointType, Status  # noqa: E402
from flexwarp.labels import parse_label  # noqa: E402
from flexwarp.model import Model, State  # noqa: E402
from flexwarp.sections import Material, Section  # noqa: E402
from flexwarp.solver import GeneralizedAlpha, SolverOptions, solve_static  # noqa: E402

try:
    __version__ = _version("flexwarp")
except _NotInstalled:  # a source tree that was not installed
    __version__ = "unknown"

__all__ = ["Drive", "SceneBuilder", "finalize_batch", "InputError", "Model", "State", "Material", "Section",
           "GeneralizedAlpha", "SolverOptions", "solve_static", "JointType", "DriveKind", "Status", "parse_label",
           "__version__"]

# ---- issue 14: derivatives (linearisation and modes) ----
from flexwarp.derivatives import Linearization, Modes, linearize, modes  # noqa: E402

__all__ += ["linearize", "Linearization", "modes", "Modes"]
