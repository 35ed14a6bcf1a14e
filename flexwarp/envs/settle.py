"""Initial states in static equilibrium under gravity at given joint coordinates (the env's `settle` option).

The passive joint coordinates are held at q0 by solve_static(..., hold="passive") and the rest of the mechanism
is solved (formulation Sec. 2.3), started from the undeformed poses pose_fn(q0).
"""
from __future__ import annotations

import torch
import warp as wp

from flexwarp.solver import solve_static


class StaticSettler:
    """Static node poses at joint coordinates q0; one static model per batch size (cached).

    Args:
      builder: the env's scene builder (its passive coordinates are held during the solve).
      njc: passive joint coordinates of the env's model.
      pose_fn: ManipulatorScene.pose_fn or None.
      device: Warp device.
    """

    def __init__(self, builder, njc: int, pose_fn, device):
        self.builder = builder
        self.njc = njc
        self.pose_fn = pose_fn
        self.device = device
        self.failures = 0  # solves that did not converge (the rigidly posed guess was kept)
        self._models = {}

    def poses(self, q0: torch.Tensor) -> torch.Tensor:
        """Static equilibrium node poses (k, nn, 4, 4) at joint coordinates q0 (k, njc)."""
        k = q0.shape[0]
        if k not in self._models:
            model, state = self.builder.finalize(batch=k, device=str(self.device))
            self._models[k] = (model, state, state.copy())
        model, state, fresh = self._models[k]
        state.assign(fresh)
        wp.to_torch(state.q)[:, : self.njc].copy_(q0)
        pose = wp.to_torch(state.pose)
        if self.pose_fn is not None:
            pose.copy_(self.pose_fn(q0).to(pose))
        try:
            solve_static(model, state, load_steps=1, hold="passive")
        except RuntimeError:  # keep the rigidly posed guess
            self.failures += 1
            return self.pose_fn(q0).to(pose) if self.pose_fn is not None else wp.to_torch(fresh.pose).clone()
        return pose.clone()

    def clear(self) -> None:
        self._models.clear()
