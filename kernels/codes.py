"""Integer codes shared by the kernels and the Python layer: one source of truth (mujoco_warp style).

Kernels use them as compile-time constants through ``wp.static(JointType.SPHERICAL.value)``; the Python layer
uses the enums and the tables below. Nothing here imports Warp, so any module may import it.
"""
from __future__ import annotations

from enum import IntEnum


class JointType(IntEnum):
    """Low pairs (formulation Sec. 4.1). The joint axis is the local z of the joint frame."""

    RIGID = 0
    REVOLUTE = 1
    PRISMATIC = 2
    SCREW = 3
    CYLINDRICAL = 4
    PLANAR = 5
    SPHERICAL = 6

    @property
    def label(self) -> str:
        return self.name.lower()

    @property
    def ncoord(self) -> int:
        """Joint coordinates k (columns of the axis matrix A)."""
        return JOINT_NCOORD[self]

    @classmethod
    def from_label(cls, label: str) -> "JointType":
        return cls[label.upper()]


JOINT_NCOORD = {
    JointType.RIGID: 0, JointType.REVOLUTE: 1, JointType.PRISMATIC: 1, JointType.SCREW: 1,
    JointType.CYLINDRICAL: 2, JointType.PLANAR: 3, JointType.SPHERICAL: 3,
}
"""Coordinates k of each joint type: the one table of them."""

JOINT_LABELS = tuple(j.label for j in JointType)
"""Joint type names in code order ("rigid", "revolute", ...)."""

CHARTED_JOINTS = (JointType.PLANAR, JointType.SPHERICAL)
"""Joints whose exponential coordinates are re-charted past pi (formulation Sec. 4.2)."""


class DriveKind(IntEnum):
    """How a joint coordinate moves: free (passive) or prescribed q(t) (formulation Sec. 4.4)."""

    PASSIVE = 0
    REST_TO_REST = 1
    CONSTANT_VELOCITY = 2
    SINE = 3
    SPINUP = 4
    TARGET = 5

    @property
    def label(self) -> str:
        return self.name.lower()

    @classmethod
    def from_label(cls, label: str) -> "DriveKind":
        return cls[label.upper()]


DRIVE_LABELS = tuple(d.label for d in DriveKind if d != DriveKind.PASSIVE)
"""Names of the prescribed drive kinds ("rest_to_rest", "constant_velocity", "sine", "spinup", "target")."""


class Status(IntEnum):
    """Per-instance solver status (State.status)."""

    OK = 0
    NOT_CONVERGED = 1
    NONFINITE = 2
    SINGULAR = 3

    @property
    def text(self) -> str:
        return STATUS_TEXT[self]


STATUS_TEXT = {
    Status.OK: "ok",
    Status.NOT_CONVERGED: "newton did not converge",
    Status.NONFINITE: "non-finite state",
    Status.SINGULAR: "singular iteration matrix",
}


def status_text(code) -> str:
    """Text of a status code; codes outside the enum are shown as numbers."""
    try:
        return STATUS_TEXT[Status(int(code))]
    except ValueError:
        return f"status {int(code)}"


class InertiaMode(IntEnum):
    """Beam inertia: lumped node masses or the configuration-dependent consistent mass (Sec. 2.4)."""

    LUMPED = 0
    CONSISTENT = 1

    @property
    def label(self) -> str:
        return self.name.lower()


INERTIA_LABELS = tuple(m.label for m in InertiaMode)


# ---- contact (issue 13) ----
class ShapeKind(IntEnum):
    """Static obstacle shapes of contact (formulation Sec. 13.1); sizes follow MuJoCo's half-size convention."""

    PLANE = 0  # origin on the plane, normal = local z
    SPHERE = 1  # size (radius, -, -)
    CAPSULE = 2  # size (radius, half length, -), axis = local z
    BOX = 3  # size (half extents x, y, z)

    @property
    def label(self) -> str:
        return self.name.lower()

    @classmethod
    def from_label(cls, label: str) -> "ShapeKind":
        return cls[label.upper()]


SHAPE_LABELS = tuple(s.label for s in ShapeKind)
"""Obstacle shape names in code order ("plane", "sphere", "capsule", "box")."""
