"""torch.autograd.Function of a rollout: outputs y (B, N, m) of the inputs u (B, N, nu) and parameters theta (B, P),
with the backward pass by the discrete adjoint (adjoint.vjp; docs/derivatives_adjoint.md §6).

    ro = Rollout(model, options, outputs=[NodePoint(tip, offset)], params=[Param.scale("elem_stiffness")])
    y = rollout_torch(ro, state, u, theta)        # u, theta torch float64 tensors, may require grad
    loss = ((y - target) ** 2).sum(); loss.backward()   # u.grad, theta.grad

The forward run is the ordinary solver on the model's device; tensors may live on any torch device (values pass
through the host). The loss may couple the instances (it is a sum of per-instance gradients either way).
"""
from __future__ import annotations

import numpy as np
import torch

from flexwarp.derivatives.adjoint import vjp
from flexwarp.derivatives.rollout import Rollout


def _np(t):
    return t.detach().to("cpu", torch.float64).numpy()


class RolloutFunction(torch.autograd.Function):
    """RolloutFunction.apply(u, theta, rollout, state) -> y (B, N, m) float64 on u's device."""

    @staticmethod
    def forward(ctx, u, theta, rollout: Rollout, state):
        y, tape = rollout.run(state, _np(u), _np(theta))
        ctx.rollout, ctx.tape = rollout, tape
        ctx.devices = (u.device, theta.device)
        return torch.as_tensor(y, dtype=torch.float64, device=u.device)

    @staticmethod
    def backward(ctx, gy):
        if not (ctx.needs_input_grad[0] or ctx.needs_input_grad[1]):
            return None, None, None, None
        gu, gth, _ = vjp(ctx.rollout, ctx.tape, _np(gy))
        du, dt = ctx.devices
        gu_t = torch.as_tensor(gu, dtype=torch.float64, device=du) if ctx.needs_input_grad[0] else None
        gth_t = torch.as_tensor(gth, dtype=torch.float64, device=dt) if ctx.needs_input_grad[1] else None
        return gu_t, gth_t, None, None


def rollout_torch(rollout: Rollout, state, u: torch.Tensor, theta: torch.Tensor | None = None) -> torch.Tensor:
    """Differentiable outputs y (B, N, m) of u (B, N, nu) and theta (B, P) (None: zeros, no gradient)."""
    if theta is None:
        theta = torch.zeros((rollout.model.batch, rollout.n_params), dtype=torch.float64, device=u.device)
    return RolloutFunction.apply(u, theta, rollout, state)


class TorchRollout(torch.nn.Module):
    """Module form: TorchRollout(rollout, state)(u, theta) -> y; `state` is the initial State of every call."""

    def __init__(self, rollout: Rollout, state):
        super().__init__()
        self.rollout, self.state = rollout, state

    def forward(self, u, theta=None):
        return rollout_torch(self.rollout, self.state, u, theta)

    def default_inputs(self, steps: int) -> torch.Tensor:
        """u (B, steps, nu) holding the initial state's joint forces and targets (a float64 tensor)."""
        return torch.as_tensor(np.ascontiguousarray(self.rollout.default_inputs(self.state, steps)))
