"""The seed two-link arm as an environment: its scene with both joints passive (`two_link_scene`), its rigid
kinematics, and `TwoLinkEnv` (reaching in the horizontal plane, gravity along -z)."""
from __future__ import annotations

import numpy as np
import torch

from flexwarp.builder import SceneBuilder
from flexwarp.envs.manipulator_env import ManipulatorEnv
from flexwarp.envs.scene import ManipulatorScene
from flexwarp.errors import InputError
from flexwarp.scenes import TWO_LINK_MODELS, TwoLinkSpec, rigid_tube_link
from flexwarp.sections import Section


def _two_link_builder(spec: TwoLinkSpec):
    """Geometry of flexwarp.scenes.two_link; both joints passive.
    Returns (builder, link-1 nodes, link-2 nodes, tip node, tip offset)."""
    sec = Section.tube(spec.d_outer, spec.d_inner, spec.material.nu)
    b = SceneBuilder(gravity=spec.gravity, inertia=spec.inertia)
    l1, l2 = spec.length1, spec.length2
    if spec.model[0] == "R":
        n1 = [rigid_tube_link(b, 0.0, l1, sec, spec.material, "link1")]
    else:
        n1 = list(b.add_beam((0, 0, 0), (l1, 0, 0), spec.elements, sec, spec.material, name="link1").nodes)
    if spec.model[1] == "R":
        link2 = rigid_tube_link(b, l1, l2, sec, spec.material, "link2")
        n2, tip, off = [link2], link2, np.array([l2 / 2, 0, 0])
    else:
        n2 = list(b.add_beam((l1, 0, 0), (l1 + l2, 0, 0), spec.elements, sec, spec.material, name="link2").nodes)
        tip, off = n2[-1], np.zeros(3)
    if spec.payload > 0:
        b.add_mass(tip, spec.payload, offset=off)
    damp = spec.joint_damping
    b.add_joint("revolute", None, n1[0], position=(0, 0, 0), axis=(0, 0, 1), damping=damp, name="joint1")
    b.add_joint("revolute", n1[-1], n2[0], position=(l1, 0, 0), axis=(0, 0, 1), damping=damp, name="joint2")
    return b, n1, n2, tip, off


def _rotation_z(angle: torch.Tensor, x0: float) -> torch.Tensor:
    """Rotations about the world z axis through (x0, 0, 0), (..., 4, 4)."""
    c, s = torch.cos(angle), torch.sin(angle)
    r = torch.zeros(angle.shape + (4, 4), dtype=angle.dtype, device=angle.device)
    r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1] = c, -s, s, c
    r[..., 2, 2] = r[..., 3, 3] = 1
    r[..., 0, 3], r[..., 1, 3] = x0 * (1 - c), -x0 * s
    return r


def _two_link_kinematics(base_poses: np.ndarray, link1_nodes, link2_nodes, l1: float, l2: float):
    """(pose_fn, rigid_tip) of the rigid two-link arm (see ManipulatorScene)."""
    base = torch.as_tensor(base_poses)
    idx1, idx2 = torch.as_tensor(link1_nodes), torch.as_tensor(link2_nodes)

    def pose_fn(q):
        """Undeformed node poses at joint angles q (k, 2): link 1 turned by q1, link 2 by q2 about joint 2."""
        q = q.to(torch.float64)
        p0 = base.to(q)
        r1 = _rotation_z(q[:, 0], 0.0)
        poses = p0.expand(q.shape[0], -1, -1, -1).clone()
        poses[:, idx1] = r1[:, None] @ p0[idx1]
        poses[:, idx2] = (r1 @ _rotation_z(q[:, 1], l1))[:, None] @ p0[idx2]
        return poses

    def rigid_tip(q):
        q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
        return torch.stack([l1 * torch.cos(q1) + l2 * torch.cos(q12), l1 * torch.sin(q1) + l2 * torch.sin(q12),
                            torch.zeros_like(q1)], dim=1)

    return pose_fn, rigid_tip


def two_link_scene(spec: TwoLinkSpec | None = None, **kw) -> ManipulatorScene:
    """The seed two-link arm (geometry of flexwarp.scenes.two_link: links along +x, joint axes z, gravity -z)
    with BOTH joints passive, so that State.joint_force drives them (spec.joint_damping acts on both; the
    drive fields of the spec are ignored). Settles under gravity (scene.settle) and includes the rigid kinematics."""
    spec = spec or TwoLinkSpec(**kw)
    if spec.model not in TWO_LINK_MODELS:
        raise InputError(f"model must be one of {TWO_LINK_MODELS}, got {spec.model!r}")
    if not (isinstance(spec.elements, int) and spec.elements >= 1):
        raise InputError(f"elements must be an integer >= 1, got {spec.elements!r}")
    b, n1, n2, tip, off = _two_link_builder(spec)
    l1, l2 = spec.length1, spec.length2
    pose_fn, rigid_tip = _two_link_kinematics(np.array(b.node_pose), n1, n2, l1, l2)
    reach = l1 + l2
    return ManipulatorScene(b, tip_node=tip, tip_offset=off, rigid_tip=rigid_tip, pose_fn=pose_fn, settle=True,
                            target_radius=(max(abs(l1 - l2), 0.15 * reach) + 0.05 * reach, 0.9 * reach))


class TwoLinkEnv(ManipulatorEnv):
    """Reaching with the seed two-link arm (horizontal plane, gravity along -z), both joints actuated.

    Args: num_envs, model ("RR", "RF", "FR", "FF"), elements per flexible link, device, spec (dict of further
    TwoLinkSpec fields, e.g. payload, joint_damping, d_outer) and any ManipulatorEnv keyword (control, dt,
    substeps, action_limit, torque_limit, kp, kd, reward_fn, init_noise, settle, ...).
    Defaults here: torque limits (20, 5) N m, rate limits 2 rad/s, PD gains kp (30, 8) N m/rad,
    kd (12, 2.5) N m s/rad."""

    def __init__(self, num_envs: int, model: str = "FF", elements: int = 2, device: str = "cpu",
                 spec: dict | None = None, **kw):
        kw.setdefault("torque_limit", (20.0, 5.0))
        kw.setdefault("kp", (30.0, 8.0))
        kw.setdefault("kd", (12.0, 2.5))
        scene = two_link_scene(TwoLinkSpec(model=model, elements=elements, **(spec or {})))
        super().__init__(scene, num_envs, device=device, **kw)
