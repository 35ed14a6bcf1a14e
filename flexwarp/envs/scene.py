"""What an environment is built from: the scene description `ManipulatorScene` and the forms accepted for it."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError


@dataclass
class ManipulatorScene:
    """What an environment needs besides the builder.

    Attributes:
      builder: the instance; the coordinates to control must be passive (no Drive) joints.
      tip_node, tip_offset: node carrying the end effector and the tip in its frame [m].
      actuated: passive coordinates that take the action (default: all).
      rigid_tip: q (B, njc) tensor -> (B, 3) tip of the rigid mechanism (for the deflection; None: zero).
      pose_fn: q (k, njc) tensor -> (k, nn, 4, 4) undeformed node poses at joint coordinates q (needed for
        random initial joint angles, `init_noise`); None: initial joint angles are not randomized.
      settle: the scene can start episodes in static equilibrium under gravity at their initial joint angles
        (solve_static with the passive coordinates held, started from pose_fn(q)), so that they start at rest
        without a transient (the env's `settle` option).
      target_radius, target_z: the default target sampler draws targets uniformly in radius and angle in the
        annulus [target_radius[0], target_radius[1]] about the z axis, in the plane z = target_z.
      position_limit: default limit of position targets [rad or m].
    """

    builder: SceneBuilder
    tip_node: int
    tip_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    actuated: Sequence[int] | None = None
    rigid_tip: Callable | None = None
    pose_fn: Callable | None = None
    settle: bool = False
    target_radius: tuple = (0.5, 2.5)
    target_z: float = 0.0
    position_limit: float = math.pi


def as_scene(scene) -> ManipulatorScene:
    """A ManipulatorScene from a ManipulatorScene, a SceneBuilder (tip: its last node), a (builder, handles) pair
    (tip: handles.tip_node, handles.tip_offset) or a callable returning one of these."""
    if callable(scene) and not isinstance(scene, (ManipulatorScene, SceneBuilder)):
        scene = scene()
    if isinstance(scene, ManipulatorScene):
        return scene
    if isinstance(scene, SceneBuilder):
        return ManipulatorScene(scene, tip_node=len(scene.node_pose) - 1)
    if isinstance(scene, tuple) and len(scene) == 2 and isinstance(scene[0], SceneBuilder):
        builder, handles = scene
        return ManipulatorScene(builder, tip_node=int(handles.tip_node),
                                tip_offset=np.asarray(getattr(handles, "tip_offset", np.zeros(3))))
    raise InputError("scene must be a ManipulatorScene, a SceneBuilder, a (SceneBuilder, handles) pair or a "
                     f"callable returning one, got {type(scene).__name__}")
