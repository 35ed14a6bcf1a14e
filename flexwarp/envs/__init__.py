"""Torch batched environments for RL-style rollouts: gymnasium VectorEnvs whose tensors stay torch.

  scene.py            ManipulatorScene: what an environment is built from
  manipulator_env.py  ManipulatorEnv: the batched gymnasium.vector.VectorEnv over Model/State and the solver
  two_link_env.py     two_link_scene, TwoLinkEnv: the seed two-link arm
  control.py          torque / velocity / position control laws (CONTROL_MODES)
  observation.py      observation layout, its terms, the gymnasium spaces
  rewards.py          default and user rewards
  failures.py         failure codes (FAILURE_NAMES)
  settle.py           episodes that start in static equilibrium under gravity
  soft_arm_env.py     SoftArmEnv: 3D tracking with the soft arm (Elastica-RL case 1), tendon or curvature actuation
  moving_target.py    the moving target of that task

Needs the torch extra (torch and gymnasium).
"""
try:
    import gymnasium  # noqa: F401
    import torch  # noqa: F401
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError(f"flexwarp.envs needs torch and gymnasium ({exc.name} is missing): "
                      "pip install 'flexwarp[torch]'") from exc

from flexwarp.envs.control import CONTROL_MODES
from flexwarp.envs.failures import FAILURE_BOUND, FAILURE_NAMES, FAILURE_NONFINITE
from flexwarp.envs.manipulator_env import ManipulatorEnv
from flexwarp.envs.observation import OBS_PARTS
from flexwarp.envs.scene import ManipulatorScene
from flexwarp.envs.soft_arm_env import SoftArmEnv  # issue 13
from flexwarp.envs.two_link_env import TwoLinkEnv, two_link_scene

__all__ = ["CONTROL_MODES", "FAILURE_BOUND", "FAILURE_NAMES", "FAILURE_NONFINITE", "OBS_PARTS", "ManipulatorEnv",
           "ManipulatorScene", "TwoLinkEnv", "two_link_scene"]
__all__ += ["SoftArmEnv"]  # issue 13
