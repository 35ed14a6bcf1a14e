"""The seed paper's two-link manipulator (formulation Sec. 7): links rigid (R) or flexible (F), joint 1 driven,
joint 2 passive, both about z."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.errors import InputError
from flexwarp.labels import LINK_KINDS
from flexwarp.sections import ALUMINIUM_6061, Material, Section

TWO_LINK_MODELS = LINK_KINDS


@dataclass
class TwoLinkSpec:
    """Two links of length [m] along +x, tube d_outer/d_inner [m], material; joint 1 (z, origin) driven,
    joint 2 (z, x = L1) passive; gravity (0, 0, -9.81)."""

    model: str = "FF"
    elements: int = 1
    length1: float = 1.5
    length2: float = 1.5
    d_outer: float = 0.030
    d_inner: float = 0.027
    material: Material = ALUMINIUM_6061
    drive: str = "rest-to-rest"
    payload: float = 0.0
    joint_damping: float = 0.0
    drive_amplitude: float = 2 * math.pi
    drive_duration: float = 2 * math.pi
    inertia: str = "lumped"
    gravity: tuple = (0.0, 0.0, -9.81)


@dataclass
class TwoLinkHandles:
    """What a two-link builder made: the links (Beam handles or body node indices), the tip and the joints."""

    link1: object
    link2: object
    tip_node: int
    tip_offset: np.ndarray  # tip position in the tip node frame [m]
    joint1: int
    joint2: int


def rigid_tube_link(b: SceneBuilder, start_x, length, section: Section, mat: Material, name):
    """Rigid body of a straight tube along +x from start_x [m]: its mass and inertia about its centre."""
    m = mat.rho * section.A * length
    rsq = 2 * (section.I2 + section.I3) / section.A  # r_e^2 + r_i^2 for a tube
    jxx = m * rsq / 2
    jyy = m * (3 * rsq + length**2) / 12
    return b.add_body(m, [jxx, jyy, jyy], position=(start_x + length / 2, 0, 0), name=name)


def two_link(spec: TwoLinkSpec | None = None, **kw) -> tuple[SceneBuilder, TwoLinkHandles]:
    """Builder of the seed benchmark (formulation Sec. 7); model in RR, RF, FR, FF; `elements` per flexible link."""
    spec = spec or TwoLinkSpec(**kw)
    if spec.model not in TWO_LINK_MODELS:
        raise InputError(f"model must be one of {TWO_LINK_MODELS}, got {spec.model!r}")
    if not (isinstance(spec.elements, int) and spec.elements >= 1):
        raise InputError(f"elements must be an integer >= 1, got {spec.elements!r}")
    sec = Section.tube(spec.d_outer, spec.d_inner, spec.material.nu)
    b = SceneBuilder(gravity=spec.gravity, inertia=spec.inertia)
    l1, l2 = spec.length1, spec.length2
    if spec.model[0] == "R":
        link1 = rigid_tube_link(b, 0.0, l1, sec, spec.material, "link1")
        n1_start, n1_end = link1, link1
    else:
        link1 = b.add_beam((0, 0, 0), (l1, 0, 0), spec.elements, sec, spec.material, name="link1")
        n1_start, n1_end = link1.first, link1.last
    if spec.model[1] == "R":
        link2 = rigid_tube_link(b, l1, l2, sec, spec.material, "link2")
        n2_start, tip_node, tip_off = link2, link2, np.array([l2 / 2, 0, 0])
    else:
        link2 = b.add_beam((l1, 0, 0), (l1 + l2, 0, 0), spec.elements, sec, spec.material, name="link2")
        n2_start, tip_node, tip_off = link2.first, link2.last, np.zeros(3)
    if spec.payload > 0:
        b.add_mass(tip_node, spec.payload, offset=tip_off)
    if spec.drive == "rest-to-rest":
        drive = Drive.rest_to_rest(spec.drive_amplitude, spec.drive_duration)
    elif spec.drive == "constant":
        drive = Drive.constant_velocity(1.0)
        b.set_rotation_about((0, 0, 1.0), (0, 0, 0))
    else:
        raise InputError(f"drive must be 'rest-to-rest' or 'constant', got {spec.drive!r}")
    j1 = b.add_joint("revolute", None, n1_start, position=(0, 0, 0), axis=(0, 0, 1), drive=drive, name="joint1")
    j2 = b.add_joint("revolute", n1_end, n2_start, position=(l1, 0, 0), axis=(0, 0, 1), damping=spec.joint_damping,
                     name="joint2")
    return b, TwoLinkHandles(link1, link2, tip_node, tip_off, j1, j2)


def tip_positions(state, handles: TwoLinkHandles) -> np.ndarray:
    """Tip of link 2 in the inertial frame [m], (B, 3)."""
    pose = state.pose.numpy()[:, handles.tip_node]
    return pose[:, :3, 3] + pose[:, :3, :3] @ handles.tip_offset
