"""Joint-space PD law with implicit rate feedback, on any batch of the arm (plant or rollouts).

f = clip(kp (q* - q) - kd qd, +-u_limit) at every step. As in flexwarp.envs.control, kd is added to
Model.joint_damping (the solver applies -kd qd_{n+1} inside the Newton solve) and kd qd_n is added back to the
explicit force: an explicit rate feedback on a joint carrying a flexible link is unstable at useful gains.
Installing the law changes the arm's Model.joint_damping.
"""
from __future__ import annotations

import torch
import warp as wp

from flexwarp.errors import InputError


class PDLaw:
    def __init__(self, arm, kp, kd, u_limit):
        dev = arm.views["q"].device
        as2 = lambda name, x: torch.as_tensor(x, dtype=torch.float64, device=dev).reshape(-1).expand(2).clone()
        self.kp, self.kd, self.u_limit = as2("kp", kp), as2("kd", kd), as2("u_limit", u_limit)
        if torch.any(self.kp < 0) or torch.any(self.kd < 0) or torch.any(self.u_limit <= 0):
            raise InputError("PD gains must be >= 0 and force limits > 0")
        damp = wp.to_torch(arm.model.joint_damping)
        damp[:, 0, 0] += self.kd[0]
        damp[:, 1, 0] += self.kd[1]
        nn = arm.model.n_node
        self.q, self.qd = arm.views["q"][:, :2], arm.views["v"][:, 6 * nn : 6 * nn + 2]
        self.applied = torch.zeros_like(self.q)

    def force(self, q_goal: torch.Tensor) -> torch.Tensor:
        """Explicit joint force (B, 2) to write into State.joint_force; `applied` holds the clipped PD force."""
        torch.clamp(self.kp * (q_goal - self.q) - self.kd * self.qd, -self.u_limit, self.u_limit, out=self.applied)
        return self.applied + self.kd * self.qd
