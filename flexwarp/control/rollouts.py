"""K rollouts per plant of the controller's model, from the plants' current state, with costs reduced on the device.

ro = Rollouts(plant_arm, ctrl_config, k, weights, pd=None); cost = ro.evaluate(U, targets, hold)
  U (P, K, Hc, 2) torch joint forces (or, with pd = (kp, kd, u_limit), joint-angle targets of the PD law of
  flexwarp.control.pd evaluated at every controller step) held for `hold` controller steps each, targets
  (P, Hc hold, 3) torch;
  cost (P, K) torch on the device. The plant states are copied into the P K rollout rows by the Replicator
  (same mesh: bitwise; coarser mesh: NodeMap.nodes at the plant nodes of the same material points).
"""
from __future__ import annotations

import torch
import warp as wp

from flexwarp.control.arm import Arm, ArmConfig, node_map
from flexwarp.control.costs import CostWeights, arm_stage_cost, weights_array
from flexwarp.control.pd import PDLaw
from flexwarp.control.replicate import NodeMap, Replicator
from flexwarp.errors import InputError


class Rollouts:
    def __init__(self, plant: Arm, ctrl_cfg: ArmConfig, k: int, weights: CostWeights | None = None, pd=None):
        self.plant = plant
        self.p, self.k = plant.batch, int(k)
        self.arm = Arm(ctrl_cfg, self.p * self.k, plant.device)
        same = (ctrl_cfg.model, ctrl_cfg.elements) == (plant.cfg.model, plant.cfg.elements)
        nmap = (NodeMap.identity(plant.state) if same else
                NodeMap.nodes(plant.state, self.arm.state, node_map(plant, self.arm), 2))
        self.replicate = Replicator(plant.state, self.arm.state, self.k, nmap)
        self.weights = weights or CostWeights()
        self._w = weights_array(self.weights, plant.device)
        self.cost = wp.zeros(self.p * self.k, dtype=wp.float64, device=plant.device)
        self.cost_t = wp.to_torch(self.cost)
        self.force_t = self.arm.views["joint_force"]
        self.steps = 0
        self.pd = PDLaw(self.arm, *pd) if pd is not None else None

    def start(self) -> None:
        """Rollout rows <- plant rows; costs to zero."""
        self.replicate(self.plant.state, self.arm.state)
        self.cost.zero_()

    def step(self, force, target, weight: float) -> None:
        """One controller step of every rollout under force (P K, 2) torch, scoring against target (P, 3) torch
        with step weight `weight` [s]."""
        a = self.arm
        self.force_t[:, :2] = force if self.pd is None else self.pd.force(force)
        a.sim.step(a.state)
        tgt = wp.from_torch(target.contiguous(), dtype=wp.vec3d)
        st = a.state
        wp.launch(arm_stage_cost, dim=self.p * self.k,
                  inputs=[a.tip_node, wp.vec3d(*map(float, a.tip_offset)), a.l1, a.l2, float(weight), self._w, self.k,
                          st.pose, st.q, st.v, st.joint_force, st.status, tgt],
                  outputs=[self.cost], device=a.device)
        self.steps += 1

    def evaluate(self, u, targets, hold: int) -> torch.Tensor:
        """Costs (P, K) of the control sequences u (P, K, Hc, 2) against targets (P, Hc hold, 3)."""
        p, k = self.p, self.k
        if u.ndim != 4 or u.shape[:2] != (p, k) or u.shape[3] != 2:
            raise InputError(f"control sequences must have shape ({p}, {k}, horizon, 2), got {tuple(u.shape)}")
        n = u.shape[2] * hold
        if targets.shape != (p, n, 3):
            raise InputError(f"targets must have shape ({p}, {n}, 3), got {tuple(targets.shape)}")
        self.start()
        h = self.arm.cfg.h
        flat = u.reshape(p * k, u.shape[2], 2)
        for i in range(n):
            self.step(flat[:, i // hold], targets[:, i], h + (self.weights.terminal if i == n - 1 else 0.0))
        return self.cost_t.view(p, k)
