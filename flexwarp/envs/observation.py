"""Observation of the environments: its layout, the physical terms it is made of, and the gymnasium spaces.

Observation of an instance, with n = passive joint coordinates:
  [q (n), qdot (n), tip position (3), tip velocity (3), tip deflection (3), target (3)]
The deflection is the tip position minus the tip of the rigid mechanism at the same joint angles.
"""
from __future__ import annotations

import numpy as np
import torch
from gymnasium.spaces import Box
from gymnasium.vector.utils import batch_space

OBS_PARTS = ("q", "qd", "tip", "tip_vel", "deflection", "target")


def observation_slices(njc: int) -> dict[str, slice]:
    """Where each part of OBS_PARTS lies in an observation row (njc passive joint coordinates)."""
    sizes = {"q": njc, "qd": njc, "tip": 3, "tip_vel": 3, "deflection": 3, "target": 3}
    slices, off = {}, 0
    for name in OBS_PARTS:
        slices[name] = slice(off, off + sizes[name])
        off += sizes[name]
    return slices


def tip_terms(tip_pose, tip_twist, tip_offset, q, qd, rigid_tip, target, torque) -> dict[str, torch.Tensor]:
    """The terms of the observation and of the reward (batch first): q, qd, tip, tip_vel, deflection, target,
    distance (|tip - target|) and torque. tip_pose (B, 4, 4) and tip_twist (B, 6) = (body velocity u, angular
    velocity w) of the tip node; the tip is tip_offset in its frame, moving at R (u + w x offset)."""
    rot, pos = tip_pose[:, :3, :3], tip_pose[:, :3, 3]
    tip = pos + rot @ tip_offset
    u, w = tip_twist[:, :3], tip_twist[:, 3:]
    tip_vel = (rot @ (u + torch.cross(w, tip_offset.expand_as(w), dim=1)).unsqueeze(-1)).squeeze(-1)
    deflection = tip - rigid_tip(q) if rigid_tip is not None else torch.zeros_like(tip)
    return dict(q=q, qd=qd, tip=tip, tip_vel=tip_vel, deflection=deflection, target=target,
                distance=torch.linalg.vector_norm(tip - target, dim=1), torque=torque)


def observation(terms: dict[str, torch.Tensor]) -> torch.Tensor:
    """Observation rows (B, obs_dim) from the terms, in the order of OBS_PARTS."""
    return torch.cat([terms[name] for name in OBS_PARTS], dim=1)


def numpy_dtype(torch_dtype: torch.dtype) -> np.dtype:
    return torch.empty((), dtype=torch_dtype).numpy().dtype


def make_spaces(num_envs: int, obs_dim: int, action_limit: np.ndarray, dtype: np.dtype):
    """gymnasium Boxes (single_observation_space, observation_space, single_action_space, action_space) of
    `dtype`. The action bounds are rounded to `dtype` here (the env clips in float64 against the exact limit)."""
    dtype = np.dtype(dtype)
    lim = np.asarray(action_limit, dtype=np.float64).astype(dtype)
    single_obs = Box(-np.inf, np.inf, shape=(obs_dim,), dtype=dtype)
    single_act = Box(-lim, lim, shape=lim.shape, dtype=dtype)
    return single_obs, batch_space(single_obs, num_envs), single_act, batch_space(single_act, num_envs)
