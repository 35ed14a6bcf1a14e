"""Scene-file tables of contact with the world (issue 13; formulation Sec. 13): [ground], [[obstacle]] and
[[contact]], declared once here (the law's fields are flexwarp.contact.LAW_FIELDS) and read into the builder."""
from __future__ import annotations

import dataclasses
import difflib

import numpy as np

from flexwarp.contact import LAW_FIELDS, ON_CHOICES, RADIUS, SAMPLES, plane_rotation
from flexwarp.io import readers
from flexwarp.io.locate import Where
from flexwarp.io.schema import OPTIONAL, REQUIRED, Field, Table
from flexwarp.kernels.codes import SHAPE_LABELS

POSITIVE_M = dict(low=0.0, low_open=True)

GROUND = Table("ground", (
    Field("point", "vec3", "m", [0.0, 0.0, 0.0], doc="a point of the plane"),
    Field("normal", "direction", "-", [0.0, 0.0, 1.0], doc="outward normal (the side the scene stays on)"),
), doc="A ground plane: an obstacle named `ground` that `[[contact]]` tables name.")

OBSTACLE = Table("obstacle", (
    Field("name", "name", "", REQUIRED, doc="unique among obstacles (`ground` is the `[ground]` table's)"),
    Field("type", "choice", "", REQUIRED, choices=SHAPE_LABELS, doc="shape"),
    Field("position", "vec3", "m", [0.0, 0.0, 0.0], doc="centre (a plane: a point of it)"),
    Field("rotation", "rotation", "rad", OPTIONAL, doc="obstacle frame to world; its local z is a plane's normal and a "
                                                       "capsule's axis (default: identity)"),
    Field("normal", "direction", "-", OPTIONAL, doc="`plane` only: outward normal, instead of `rotation`"),
    Field("radius", "float", "m", OPTIONAL, **POSITIVE_M, doc="`sphere` and `capsule`: radius"),
    Field("half_length", "float", "m", OPTIONAL, **POSITIVE_M, doc="`capsule`: half the length of its axis segment"),
    Field("half_extents", "vec3", "m", OPTIONAL, doc="`box`: half sizes along local x, y, z, each > 0"),
), doc="A static obstacle.", array=True)

SIZE_KEYS = {"plane": (), "sphere": ("radius",), "capsule": ("radius", "half_length"), "box": ("half_extents",)}
"""The size keys each obstacle type takes (others are refused)."""

CONTACT = Table("contact", (
    Field("name", "str", doc="label only"),
    Field("at", "node reference", "", REQUIRED, doc="a beam name (its elements or nodes), a body or a beam node"),
    Field("obstacle", "str", "", REQUIRED, doc="an `[[obstacle]]` name, or `ground`"),
    Field("on", "choice", "", "elements", choices=ON_CHOICES,
          doc="beams: line contact along the elements (stiffness per metre) or a sphere at every node"),
    dataclasses.replace(RADIUS, doc="radius of the contact spheres; beams: default the section's outer radius; "
                                    "bodies and nodes: required"),
    Field("offset", "vec3", "m", [0.0, 0.0, 0.0], doc="bodies and nodes: sphere centre in the node frame"),
    Field("end_offset", "vec3", "m", OPTIONAL, doc="bodies and nodes: the other end of a capsule from `offset`"),
    dataclasses.replace(SAMPLES, doc="Gauss points per element (`on = \"elements\"`) or spheres along a capsule "
                                     "(>= 2)"),
    *LAW_FIELDS,
), doc="A contact pair: only declared pairs are checked.", array=True)

TOP_KEYS = ("ground", "obstacle", "contact")
"""Top-level keys these tables add to a scene file."""

DOC_TABLES = {"ground": GROUND, "obstacle": OBSTACLE, "contact": CONTACT}
"""Marker key in docs/scene_format.md -> table."""


def _read_obstacle(sc, i, it, names):
    ctx, w = sc.ctx, Where("obstacle", i)
    f = OBSTACLE.read(ctx, w, it)
    kind, name = f["type"], f["name"]
    if name in names:
        raise ctx.fail(w / "name", f"duplicate obstacle name {name!r}")
    for key in ("radius", "half_length", "half_extents"):
        if key in f and key not in SIZE_KEYS[kind]:
            raise ctx.expected(w / key, f"no {key}: a {kind} takes {list(SIZE_KEYS[kind]) or 'no size'}", it[key])
    for key in SIZE_KEYS[kind]:
        if key not in f:
            raise ctx.fail(w, f"missing required key {key!r} for a {kind} (a positive number [m]"
                              f"{'' if key != 'half_extents' else ' each, 3 of them'})")
    if "half_extents" in f and not np.all(f["half_extents"] > 0):
        raise ctx.expected(w / "half_extents", "3 positive numbers [m]", it["half_extents"])
    if "normal" in f and (kind != "plane" or "rotation" in f):
        raise ctx.expected(w / "normal", "no normal (only a plane without `rotation` takes one)", it["normal"])
    rot = plane_rotation(f["normal"]) if "normal" in f else f.get("rotation")
    size = [f[k] for k in SIZE_KEYS[kind]]
    size = list(f["half_extents"]) if kind == "box" else (size or None)
    names[name] = ctx.wrap(w, sc.b.add_obstacle, kind, f["position"], rot, size, name)


def _obstacle_ref(sc, w, value, names):
    if value in names:
        return names[value]
    close = difflib.get_close_matches(str(value), list(names), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise sc.ctx.expected(w, f"the name of an [[obstacle]] or [ground]; known: {', '.join(names) or 'none'}{hint}",
                          value)


def _read_contact(sc, i, it, names):
    ctx, w = sc.ctx, Where("contact", i)
    f = CONTACT.read(ctx, w, it)
    target = sc.node(w / "at", f["at"], allow_beam=True)
    obstacle = _obstacle_ref(sc, w / "obstacle", f["obstacle"], names)
    is_beam = hasattr(target, "elements")
    for key in ("offset", "end_offset"):
        if key in it and is_beam:
            raise ctx.expected(w / key, f"no {key} on a beam (it sweeps its section)", it[key])
    if "on" in it and not is_beam:
        raise ctx.expected(w / "on", "no `on` on a body or node (only beams have elements)", it["on"])
    if not is_beam and "radius" not in f:
        raise ctx.fail(w, "missing required key 'radius' for a body or node (a number >= 0 [m])")
    law = {fl.name: f[fl.name] for fl in LAW_FIELDS}
    ctx.wrap(w, sc.b.add_contact, target, obstacle, law.pop("stiffness"), **law, on=f["on"], radius=f.get("radius"),
             offset=f["offset"], end_offset=f.get("end_offset"), samples=f["samples"],
             name=f.get("name", f"contact{i}"))


def read_contacts(sc):
    """[ground], [[obstacle]], [[contact]] (after bodies and beams): obstacles first, then the pairs."""
    ctx, data = sc.ctx, sc.data
    names = {}
    if "ground" in data:
        g = GROUND.read(ctx, Where("ground"), data["ground"])
        names["ground"] = ctx.wrap(Where("ground"), sc.b.add_ground, g["point"], g["normal"], "ground")
    for i, it in enumerate(readers.read_array_of_tables(ctx, data, "obstacle")):
        _read_obstacle(sc, i, it, names)
    for i, it in enumerate(readers.read_array_of_tables(ctx, data, "contact")):
        _read_contact(sc, i, it, names)
