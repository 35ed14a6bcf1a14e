"""The seed two-link arm with both joints force-controlled (flexwarp.envs.two_link_env geometry), as a plant or as
a controller's model: batched Model/State, tip and rigid kinematics, the static start, the plant -> model node map.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
import warp as wp

from flexwarp.envs.settle import StaticSettler
from flexwarp.envs.two_link_env import _two_link_builder, _two_link_kinematics
from flexwarp.errors import InputError
from flexwarp.scenes import TwoLinkSpec
from flexwarp.solver import GeneralizedAlpha, SolverOptions


@dataclass
class ArmConfig:
    """One arm model: the seed's two links ("FF", "RR", ...), elements per flexible link, time step h [s],
    tip payload [kg] and the viscous damping of both joints [N m s/rad]."""

    model: str = "FF"
    elements: int = 10
    h: float = 1.0e-3
    payload: float = 1.0
    joint_damping: float = 0.5

    def mismatched(self, elements: int, h: float, factor: float = 1.2) -> "ArmConfig":
        """A cheaper model of this arm: other mesh and step, payload and damping times `factor`."""
        return replace(self, elements=elements, h=h, payload=self.payload * factor,
                       joint_damping=self.joint_damping * factor)


class Arm:
    """Batched two-link arm, both joints passive with State.joint_force as the input.

    arm = Arm(config, batch, device); arm.static_start(q0) puts every instance at rest in static equilibrium under
    gravity at joint angles q0 (2,) and initialises the accelerations."""

    def __init__(self, cfg: ArmConfig, batch: int, device: str = "cpu", rho_inf: float = 0.8):
        if not (isinstance(batch, (int, np.integer)) and batch >= 1):
            raise InputError(f"batch must be an integer >= 1, got {batch!r}")
        if not (np.isfinite(cfg.h) and cfg.h > 0):
            raise InputError(f"time step h must be > 0, got {cfg.h!r}")
        if cfg.payload < 0 or cfg.joint_damping < 0:
            raise InputError("payload and joint_damping must be >= 0")
        self.cfg = cfg
        self.spec = TwoLinkSpec(model=cfg.model, elements=cfg.elements, payload=cfg.payload,
                                joint_damping=cfg.joint_damping)
        self.builder, self.link1, self.link2, self.tip_node, self.tip_offset = _two_link_builder(self.spec)
        self.l1, self.l2 = self.spec.length1, self.spec.length2
        self.pose_fn, self.rigid_tip_fn = _two_link_kinematics(np.array(self.builder.node_pose), self.link1,
                                                               self.link2, self.l1, self.l2)
        self.device = device
        self.batch = int(batch)
        self.model, self.state = self.builder.finalize(batch=self.batch, device=device)
        self.options = SolverOptions(dt=cfg.h, rho_inf=rho_inf)
        self.sim = GeneralizedAlpha(self.model, self.options)
        self.views = {k: wp.to_torch(getattr(self.state, k)) for k in ("pose", "q", "v", "joint_force", "status")}
        self._settler = None

    def static_start(self, q0) -> None:
        q0 = torch.as_tensor(np.asarray(q0, dtype=np.float64).reshape(1, 2))
        if self._settler is None:
            self._settler = StaticSettler(self.builder, 2, self.pose_fn, self.device)
        poses = self._settler.poses(q0)
        self.views["pose"].copy_(poses.to(self.views["pose"]).expand_as(self.views["pose"]))
        self.views["q"][:, :2] = q0.to(self.views["q"])
        self.views["v"].zero_()
        self.views["joint_force"].zero_()
        self.sim.initialize(self.state)

    def tip(self) -> np.ndarray:
        """Tip positions (B, 3) [m]."""
        pose = self.views["pose"][:, self.tip_node].cpu().numpy()
        return pose[:, :3, 3] + pose[:, :3, :3] @ np.asarray(self.tip_offset)

    def joints(self) -> np.ndarray:
        return self.views["q"][:, :2].cpu().numpy().copy()

    def rigid_tip(self, q) -> np.ndarray:
        return self.rigid_tip_fn(torch.as_tensor(q)).numpy()

    def link_nodes(self):
        return list(self.link1), list(self.link2)


def node_map(plant: Arm, ctrl: Arm) -> np.ndarray:
    """Plant node of each controller node at the same material point: node i of a controller link of e_c
    elements is node i e_p / e_c of the plant's link of e_p elements (e_p a multiple of e_c; rigid links: their
    body)."""
    out = np.zeros(ctrl.model.n_node, dtype=np.int64)
    for lp, lc in zip(plant.link_nodes(), ctrl.link_nodes()):
        ep, ec = len(lp) - 1, len(lc) - 1
        if (ep == 0) != (ec == 0):
            raise InputError("plant and controller links must both be rigid or both flexible")
        if ec and ep % ec:
            raise InputError(f"plant elements per link ({ep}) must be a multiple of the controller's ({ec})")
        for i, c in enumerate(lc):
            out[c] = lp[i * ep // ec] if ec else lp[0]
    return out
