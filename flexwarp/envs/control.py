"""Control laws of the environments: action -> joint force of the actuated coordinates at one solver substep.

  torque:   tau = a                                   (action = joint torques / forces)
  velocity: tau = clip(kd (a - qd), +-torque_limit)   (action = joint rate targets)
  position: tau = clip(kp (a - q) - kd qd, +-torque_limit)   (action = joint angle / position targets)

In the PD modes the damping part -kd qd is made implicit: kd is added to Model.joint_damping, so the solver
applies -kd qd_{n+1} at the end of the substep inside the Newton solve, and the explicit kd qd_n is added back to
the applied force. An explicit rate feedback on a joint that carries a flexible link is unstable at any useful
gain (the joint node's own inertia is tiny).
"""
from __future__ import annotations

import torch
import warp as wp

from flexwarp.errors import InputError

CONTROL_MODES = ("torque", "velocity", "position")


def check_control_mode(control: str) -> None:
    if control not in CONTROL_MODES:
        raise InputError(f"control must be one of {CONTROL_MODES}, got {control!r}")


def per_coord(name: str, value, n: int) -> torch.Tensor:
    """One non-negative float64 value per actuated coordinate (n,) from a scalar or n values."""
    t = torch.as_tensor(value, dtype=torch.float64).reshape(-1)
    if t.numel() == 1:
        t = t.expand(n)
    if t.numel() != n or not torch.all(torch.isfinite(t)) or torch.any(t < 0):
        raise InputError(f"{name} must be one non-negative number or {n} of them, got {value!r}")
    return t.clone()


def default_action_limit(control: str, torque_limit, velocity_limit, position_limit):
    """The action bound of a control mode when none is given."""
    return {"torque": torque_limit, "velocity": velocity_limit, "position": position_limit}[control]


def add_implicit_damping(model, coord_joint: dict, actuated: list, kd: torch.Tensor) -> None:
    """Adds kd (num_act,) to Model.joint_damping of the actuated coordinates (the implicit part of the PD law)."""
    damp = wp.to_torch(model.joint_damping)
    for k, i in enumerate(actuated):
        j, c = coord_joint[i]
        damp[:, j, c] += kd[k].to(damp.device)


def control_force(control: str, action, q, qd, kp, kd, torque_limit, torque_command: torch.Tensor):
    """Joint force (B, num_act) to put into State.joint_force for one substep; writes the commanded torque into
    `torque_command`. q, qd: joint coordinates and rates of the actuated coordinates at the substep's start."""
    if control == "torque":
        torque_command.copy_(action)
        return action
    if control == "velocity":
        raw = kd * (action - qd)
    else:
        raw = kp * (action - q) - kd * qd
    torch.clamp(raw, -torque_limit, torque_limit, out=torque_command)
    # the solver adds -kd qd_{n+1} (Model.joint_damping): put back the explicit kd qd_n
    return torque_command + kd * qd
