"""MPPI (model-predictive path integral control, Williams et al. 2017), batched: P plants, K rollouts each.

Each control step samples eps ~ N(0, diag(sigma^2)) per interval of the horizon, rolls out u_nom + eps (clipped
to the force limits) on the controller's model from the plant's state (Rollouts), and moves the nominal sequence
by the cost-weighted mean of the noise:

    w_k = exp(-(S_k - min S) / lambda) / sum_j exp(-(S_j - min S) / lambda),   u_nom <- u_nom + sum_k w_k eps_k

with lambda = temperature x (mean S - min S) per plant (a scale-free temperature). The first interval of u_nom is
applied, then the sequence shifts by one interval (warm start). Rollout 0 of each plant is the unperturbed nominal.
"""
from __future__ import annotations

import torch

from flexwarp.control.rollouts import Rollouts
from flexwarp.errors import InputError


def mppi_update(u_nom: torch.Tensor, eps: torch.Tensor, cost: torch.Tensor, lam) -> torch.Tensor:
    """u_nom (P, H, m) + sum_k w_k eps (P, K, H, m), w = softmax(-(cost (P, K) - min) / lam) per plant;
    lam a number or (P,) > 0."""
    lam = torch.as_tensor(lam, dtype=cost.dtype, device=cost.device).reshape(-1, 1)
    if torch.any(lam <= 0):
        raise InputError("MPPI temperature must be > 0")
    bad = ~torch.isfinite(cost)
    if bad.any():  # a NaN or infinite cost gets no weight; a plant whose costs all are keeps its nominal
        cost = torch.where(bad, torch.inf, cost)
        none = bad.all(dim=1, keepdim=True)
        cost = torch.where(none, torch.zeros_like(cost), cost)
        w = torch.softmax(-(cost - cost.min(dim=1, keepdim=True).values) / lam, dim=1)
        return u_nom + torch.einsum("pk,pkhm->phm", torch.where(none, torch.zeros_like(w), w), eps)
    w = torch.softmax(-(cost - cost.min(dim=1, keepdim=True).values) / lam, dim=1)
    return u_nom + torch.einsum("pk,pkhm->phm", w, eps)


class MPPI:
    """mppi = MPPI(rollouts, horizon, hold, sigma, u_limit, temperature=0.1, seed=0); u0 = mppi(targets)

    horizon: intervals of `hold` controller steps; sigma, u_limit, u_min (default -u_limit): one per input of the
    rollouts (rollouts.n_inputs, default 2); targets (P, horizon hold, 3)."""

    def __init__(self, rollouts: Rollouts, horizon: int, hold: int, sigma, u_limit, temperature: float = 0.1,
                 seed: int = 0, u_init=None, u_min=None):
        if not (isinstance(horizon, int) and horizon >= 1 and isinstance(hold, int) and hold >= 1):
            raise InputError(f"horizon and hold must be integers >= 1, got {horizon!r}, {hold!r}")
        if not temperature > 0:
            raise InputError(f"temperature must be > 0, got {temperature!r}")
        self.ro, self.horizon, self.hold, self.temperature = rollouts, horizon, hold, float(temperature)
        dev = rollouts.cost_t.device
        self.m = m = getattr(rollouts, "n_inputs", 2)
        self.sigma = torch.as_tensor(sigma, dtype=torch.float64, device=dev).reshape(-1).expand(m).clone()
        self.u_limit = torch.as_tensor(u_limit, dtype=torch.float64, device=dev).reshape(-1).expand(m).clone()
        self.u_min = -self.u_limit if u_min is None else (
            torch.as_tensor(u_min, dtype=torch.float64, device=dev).reshape(-1).expand(m).clone())
        if torch.any(self.sigma < 0) or torch.any(self.u_limit <= self.u_min):
            raise InputError("sigma must be >= 0 and u_limit above the lower bound")
        self.u_nom = torch.zeros((rollouts.p, horizon, m), dtype=torch.float64, device=dev)
        self.u_nom[:] = torch.clamp(self.u_nom, self.u_min, self.u_limit)
        if u_init is not None:
            self.u_nom[:] = torch.as_tensor(u_init).to(self.u_nom)
        self.gen = torch.Generator(device=dev)
        self.gen.manual_seed(seed)
        self.rollouts_done = 0

    def __call__(self, targets: torch.Tensor, u_tail=None) -> torch.Tensor:
        """First interval of the improved nominal (P, 2); u_tail (P, 2) (default: repeat the last interval) fills
        the interval that the shift opens."""
        p, k = self.ro.p, self.ro.k
        eps = torch.randn((p, k, self.horizon, self.m), generator=self.gen, dtype=torch.float64,
                          device=self.u_nom.device) * self.sigma
        eps[:, 0] = 0
        u = torch.clamp(self.u_nom[:, None] + eps, self.u_min, self.u_limit)
        cost = self.ro.evaluate(u, targets, self.hold)
        eps = u - self.u_nom[:, None]  # the noise actually applied after clipping
        finite = torch.isfinite(cost)  # the temperature's scale from the finite costs (a failed one is skipped)
        if finite.all():
            span = cost.mean(dim=1) - cost.min(dim=1).values
        else:
            c0 = torch.where(finite, cost, torch.zeros_like(cost))
            n = finite.sum(dim=1).clamp(min=1)
            span = c0.sum(dim=1) / n - torch.where(finite, cost, torch.full_like(cost, torch.inf)).min(dim=1).values
            span = torch.where(torch.isfinite(span), span, torch.ones_like(span))
        lam = self.temperature * torch.clamp(span, min=1e-12)
        self.u_nom = torch.clamp(mppi_update(self.u_nom, eps, cost, lam), self.u_min, self.u_limit)
        self.rollouts_done += p * k
        u0 = self.u_nom[:, 0].clone()
        tail = self.u_nom[:, -1:] if u_tail is None else torch.as_tensor(u_tail).to(self.u_nom).reshape(-1, 1, self.m)
        self.u_nom = torch.cat([self.u_nom[:, 1:], tail], dim=1)
        return u0
