"""Joint drives and per-coordinate values from scene-file values; scene joints and URDF joints both read them here
(formulation Sec. 4.4 for the drive laws)."""
from __future__ import annotations

import dataclasses

import numpy as np

from flexwarp.builder import Drive
from flexwarp.io.scene_schema import DRIVE_TYPE, DRIVES
from flexwarp.io.schema import Field
from flexwarp.kernels.codes import DriveKind

_MAKE = {
    DriveKind.REST_TO_REST: lambda v: Drive.rest_to_rest(v["amplitude"], v["duration"], v["q0"]),
    DriveKind.CONSTANT_VELOCITY: lambda v: Drive.constant_velocity(v["rate"], v["q0"]),
    DriveKind.SINE: lambda v: Drive.sine(v["amplitude"], v["rate"], v["phase"], v["q0"]),
    DriveKind.SPINUP: lambda v: Drive.spinup(v["rate"], v["duration"], v["q0"]),
    DriveKind.TARGET: lambda v: Drive.target(v["q0"]),
}


def parse_one_drive(ctx, where, d) -> Drive:
    """A drive table {type = "rest_to_rest" | ..., its keys} (dashes in the type are accepted)."""
    if not isinstance(d, dict):
        raise ctx.expected(where, "a drive table {type = \"rest_to_rest\", amplitude, duration}", d)
    if "type" not in d:
        raise ctx.fail(where, f"missing required key 'type' ({DRIVE_TYPE.expected()})")
    label = d["type"].replace("-", "_") if isinstance(d["type"], str) else d["type"]
    kind = DriveKind.from_label(DRIVE_TYPE.read(ctx, where / "type", label))
    values = DRIVES[kind].read(ctx, where, {**d, "type": label})
    return _MAKE[kind](values)


def parse_drive(ctx, where, v, ncoord, kind):
    """One drive table (every coordinate) or a list of `ncoord` tables of one type, for a joint of `ncoord`
    coordinates and type label `kind`."""
    if ncoord == 0:
        raise ctx.expected(where, "no drive: a rigid joint has no coordinate to drive", v)
    if isinstance(v, list):
        if len(v) != ncoord:
            raise ctx.expected(where, f"one drive table or a list of {ncoord} for a {kind} joint", v)
        drives = [parse_one_drive(ctx, where / i, d) for i, d in enumerate(v)]
        if len({d.kind for d in drives}) != 1:
            raise ctx.expected(where, "drives of one type for all coordinates", [d.kind for d in drives])
        return drives
    return parse_one_drive(ctx, where, v)


def read_declared_coordinates(ctx, where, v, k, field: Field) -> np.ndarray:
    """A number (all k coordinates) or a list of k numbers, each within the bounds of `field` (a "coordinates"
    field of flexwarp.io.scene_schema: damping, q_init, qdot_init)."""
    one = dataclasses.replace(field, type="float")
    if isinstance(v, list):
        if len(v) != k:
            raise ctx.expected(where, f"a number or a list of {k} numbers [{field.unit}]", v)
        return np.array([one.read(ctx, where / i, x) for i, x in enumerate(v)])
    return np.full(k, one.read(ctx, where, v))


def read_coordinates(ctx, where, v, k, unit) -> np.ndarray:
    """Unbounded coordinates (initial values) in `unit`: read_declared_coordinates of a field without bounds."""
    return read_declared_coordinates(ctx, where, v, k, Field("coordinates", "float", unit))
