"""Rewards of the environments.

Default reward: -|tip - target| - deflection_weight |deflection| - action_weight mean((action / limit)^2);
failed instances get -failure_penalty. A user `reward_fn(terms, action) -> (B,) tensor` replaces the default;
`terms` holds torch tensors "q", "qd", "tip", "tip_vel", "deflection", "target", "distance", "torque" (batch first).
"""
from __future__ import annotations

import torch


def default_reward(terms: dict, action: torch.Tensor, action_limit: torch.Tensor, deflection_weight: float,
                   action_weight: float) -> torch.Tensor:
    a = action / action_limit.clamp_min(1e-12)
    return (-terms["distance"] - deflection_weight * torch.linalg.vector_norm(terms["deflection"], dim=1)
            - action_weight * (a * a).mean(dim=1))


def user_reward(reward_fn, terms: dict, action: torch.Tensor, num_envs: int, device) -> torch.Tensor:
    """reward_fn(terms, action) as a float64 (B,) tensor on `device`."""
    return torch.as_tensor(reward_fn(terms, action), device=device).to(torch.float64).reshape(num_envs)


def penalize_failures(reward: torch.Tensor, failed: torch.Tensor, failure_penalty: float) -> torch.Tensor:
    return torch.where(failed, torch.full_like(reward, -failure_penalty), reward)
