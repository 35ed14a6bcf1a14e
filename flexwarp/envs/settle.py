"""Initial states in static equilibrium under gravity at given joint coordinates (the env's `settle` option).

The passive joint coordinates are held at q0 through the scene's static twin (the same scene with every passive
coordinate driven by Drive.target) and the rest of the mechanism is solved by solve_static (formulation
Sec. 2.3), started from the undeformed poses pose_fn(q0).
"""
from __future__ import annotations

import torch
import warp as wp

from flexwarp.errors import InputError
from flexwarp.kernels.codes import DriveKind
from flexwarp.solver import solve_static


class StaticSettler:
    """Static node poses at joint coordinates q0 through the static twin; one twin per batch size (cached).

    Args:
      static_builder: the twin (see ManipulatorScene.static_builder).
      coord_joint: passive coordinate i -> (joint j, coordinate c of joint j) of the env's model.
      n_node, n_joint: node and joint counts of the env's model (the twin must have the same).
      pose_fn: ManipulatorScene.pose_fn or None.
      device: Warp device.
    """

    def __init__(self, static_builder, coord_joint: dict, n_node: int, n_joint: int, pose_fn, device):
        if len(static_builder.node_pose) != n_node or len(static_builder.joints) != n_joint:
            raise InputError("scene.static_builder must have the nodes and joints of scene.builder")
        for j, _ in coord_joint.values():
            if static_builder.joints[j].drive != DriveKind.TARGET:
                raise InputError(f"scene.static_builder: joint {j} must be driven by Drive.target")
        self.builder = static_builder
        self.coord_joint = coord_joint
        self.pose_fn = pose_fn
        self.device = device
        self.failures = 0  # solves that did not converge (the rigidly posed guess was kept)
        self._twins = {}

    def poses(self, q0: torch.Tensor) -> torch.Tensor:
        """Static equilibrium node poses (k, nn, 4, 4) at joint coordinates q0 (k, njc)."""
        k = q0.shape[0]
        if k not in self._twins:
            model, state = self.builder.finalize(batch=k, device=str(self.device))
            self._twins[k] = (model, state, state.copy())
        model, state, fresh = self._twins[k]
        state.assign(fresh)
        target = wp.to_torch(state.drive_target)
        for i, (j, c) in self.coord_joint.items():
            target[:, 3 * j + c, 0] = q0[:, i]
        pose = wp.to_torch(state.pose)
        if self.pose_fn is not None:
            pose.copy_(self.pose_fn(q0).to(pose))
        try:
            solve_static(model, state, load_steps=1)
        except RuntimeError:  # keep the rigidly posed guess
            self.failures += 1
            return self.pose_fn(q0).to(pose) if self.pose_fn is not None else wp.to_torch(fresh.pose).clone()
        return pose.clone()

    def clear(self) -> None:
        self._twins.clear()
