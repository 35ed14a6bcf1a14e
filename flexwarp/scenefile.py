"""Declarative TOML scene files (issue 8): ``flexwarp run SCENE.toml --out run.npz`` and ``flexwarp plot run.npz``.

A scene file describes one manipulator instance; ``run`` simulates ``--batch`` copies of it and records the poses
of chosen frames. The format (every field with its unit) is documented in docs/scene_format.md; in short::

    [scene]      gravity = [0, 0, -9.81], inertia = "lumped" | "consistent", urdf = "arm.urdf" (optional)
    [sections.NAME] / [materials.NAME]   named sections and materials
    [[body]]     name, mass, inertia, position, rotation (rotation vector or 3x3), free
    [[beam]]     name, start, end, elements, section, material, normal, start_at, end_at
    [[mass]]     at, mass, inertia, offset                    (payloads on a node)
    [[joint]]    name, type, parent ("ground" or a node), child, position, axis, pitch, damping, q_init,
                 qdot_init, drive = {type = ..., ...}
    [[load]]     at, force, moment
    [initial]    omega, point, [[initial.velocity]] at, linear, angular
    [record]     frames = ["link2.end", ...], every
    [solver]     dt, t_end, rho_inf, max_iter, atol, rtol, linear_solver
    [flexible.LINK] / [urdf_joints.JOINT]   URDF links made flexible, drives of URDF joints

Node references: a body name ("crank"), a beam node ("link1.start", "link1.end", "link1.node3"), a URDF link
name, or "ground" (joint parents only).

Every error is an :class:`flexwarp.errors.InputError` whose message names the file and line (where known), the
field (``joint[2].axis``, 0-based index of the table in the file), the value and what was expected.
"""
from __future__ import annotations

import argparse
import difflib
import hashlib
import json
import math
import os
import re
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexwarp import se3np
from flexwarp.builder import Drive, SceneBuilder, beam_frame
from flexwarp.errors import InputError
from flexwarp.kernels.codes import INERTIA_LABELS as INERTIA_MODES, JOINT_LABELS as JOINT_TYPES
from flexwarp.sections import MATERIALS, Material, Section

__all__ = ["RecordSpec", "SolverSpec", "RunResult", "load_scene", "run_scene", "save_checkpoint",
           "load_checkpoint", "check_constraints", "plot_run", "animate_run", "main_run", "main_plot"]

MAX_ELEMENTS = 10000  # per beam: a guard against typos that would allocate gigabytes
MAX_RECORD_BYTES = 4 * 2**30  # recording arrays of one run
JOINT_NCOORD = {"rigid": 0, "revolute": 1, "prismatic": 1, "screw": 1, "cylindrical": 2, "planar": 3, "spherical": 3}
DRIVE_FIELDS = {  # type -> (required, optional) keys
    "rest_to_rest": (("amplitude", "duration"), ("q0",)),
    "constant_velocity": (("rate",), ("q0",)),
    "sine": (("amplitude", "rate"), ("q0", "phase")),
    "spinup": (("rate", "duration"), ("q0",)),
    "target": ((), ("q0",)),
}
TOP_KEYS = ("scene", "sections", "materials", "body", "beam", "mass", "joint", "load", "initial", "record", "solver",
            "flexible", "urdf_joints")
SCENE_KEYS = ("name", "description", "gravity", "inertia", "urdf")
BODY_KEYS = ("name", "mass", "inertia", "position", "rotation", "free")
BEAM_KEYS = ("name", "start", "end", "elements", "section", "material", "normal", "start_at", "end_at")
MASS_KEYS = ("name", "at", "mass", "inertia", "offset")
JOINT_KEYS = ("name", "type", "parent", "child", "position", "axis", "pitch", "damping", "drive", "q_init", "qdot_init")
LOAD_KEYS = ("name", "at", "force", "moment")
INITIAL_KEYS = ("omega", "point", "velocity")
VELOCITY_KEYS = ("at", "linear", "angular")
RECORD_KEYS = ("frames", "every")
SOLVER_KEYS = ("dt", "t_end", "rho_inf", "max_iter", "atol", "rtol", "linear_solver")
FLEXIBLE_KEYS = ("section", "material", "elements", "end", "normal")
URDF_JOINT_KEYS = ("drive", "damping", "q_init")
SECTION_FIELDS = {"tube": ("d_outer", "d_inner"), "circle": ("d",), "rectangle": ("width", "height"),
                  "user": ("stiffness", "mass")}
MATERIAL_KEYS = ("E", "nu", "rho", "G")



from flexwarp.io.locate import Context, Locator, Where, show as _show  # noqa: E402,F401
from flexwarp.io.readers import (  # noqa: E402,F401
    _array_of_tables, _bool, _check_keys, _inertia, _integer, _is_num, _matrix, _name, _number, _rotation, _string,
    _table, _vector,
)



# ---------------------------------------------------------------------------------------------------------------
# materials and sections
# ---------------------------------------------------------------------------------------------------------------
def parse_material(ctx, where, v, named=None) -> Material:
    """A material name (MATERIALS or [materials.NAME]) or a table {E [Pa], nu [-], rho [kg/m^3], G [Pa]}."""
    named = named or {}
    if isinstance(v, str):
        if v in named:
            return parse_material(ctx, Where(f"materials.{v}"), named[v], None)
        if v in MATERIALS:
            return MATERIALS[v]
        choices = sorted(set(MATERIALS) | set(named))
        close = difflib.get_close_matches(v, choices, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ctx.expected(where, f"a material name from {choices} or a table {{E, nu, rho}}{hint}", v)
    if not isinstance(v, dict):
        raise ctx.expected(where, "a material name or a table {E, nu, rho}", v)
    _check_keys(ctx, where, v, MATERIAL_KEYS, ("E", "nu", "rho"))
    e = _number(ctx, where / "E", v["E"], positive=True, unit="Pa")
    nu = _number(ctx, where / "nu", v["nu"], unit="-")
    if not -1.0 < nu < 0.5:
        raise ctx.expected(where / "nu", "a Poisson's ratio in (-1, 0.5)", v["nu"])
    rho = _number(ctx, where / "rho", v["rho"], positive=True, unit="kg/m^3")
    g = _number(ctx, where / "G", v["G"], positive=True, unit="Pa") if "G" in v else None
    return ctx.wrap(where, Material, e, nu, rho, g)


def _sym6(ctx, where, v, what):
    if isinstance(v, list) and len(v) == 6 and all(_is_num(x) for x in v):
        a = np.diag(np.array(v, dtype=np.float64))
    else:
        a = _matrix(ctx, where, v, 6, f"6 diagonal values or a 6x6 matrix {what}")
    if not np.all(np.isfinite(a)):
        raise ctx.expected(where, f"finite values {what}", v)
    if np.abs(a - a.T).max() > 1e-9 * max(1.0, np.abs(a).max()) or np.linalg.eigvalsh(0.5 * (a + a.T)).min() <= 0:
        raise ctx.expected(where, f"a symmetric positive definite matrix (positive diagonal) {what}", v)
    return a


def parse_section(ctx, where, v, nu, named=None) -> Section:
    """A section name ([sections.NAME]) or a table {type = tube | circle | rectangle | user, ...} [m]."""
    named = named or {}
    if isinstance(v, str):
        if v in named:
            return parse_section(ctx, Where(f"sections.{v}"), named[v], nu, None)
        if not named:
            raise ctx.expected(where, "a section table {type = \"tube\" | \"circle\" | \"rectangle\" | \"user\", ...} "
                                      "(no [sections.NAME] tables are defined)", v)
        close = difflib.get_close_matches(v, list(named), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ctx.expected(where, f"a section table or the name of a [sections.NAME] table {sorted(named)}{hint}", v)
    if not isinstance(v, dict):
        raise ctx.expected(where, "a section table {type = \"tube\", d_outer, d_inner} or a section name", v)
    if "type" not in v:
        raise ctx.fail(where, f"missing required key 'type' (one of {list(SECTION_FIELDS)})")
    kind = _string(ctx, where / "type", v["type"], tuple(SECTION_FIELDS))
    need = SECTION_FIELDS[kind]
    _check_keys(ctx, where, v, ("type",) + need, ("type",) + need)
    if kind == "user":
        k = _sym6(ctx, where / "stiffness", v["stiffness"], "[N, N m^2]")
        m = _sym6(ctx, where / "mass", v["mass"], "[kg/m, kg m]")
        return ctx.wrap(where, Section.user, k, m)
    vals = {f: _number(ctx, where / f, v[f], positive=f != "d_inner", nonneg=f == "d_inner", unit="m") for f in need}
    if kind == "tube":
        if vals["d_inner"] >= vals["d_outer"]:
            raise ctx.expected(where / "d_inner", f"d_inner < d_outer = {v['d_outer']!r} [m]", v["d_inner"])
        return ctx.wrap(where, Section.tube, vals["d_outer"], vals["d_inner"], nu)
    if kind == "circle":
        return ctx.wrap(where, Section.circle, vals["d"], nu)
    return ctx.wrap(where, Section.rectangle, vals["width"], vals["height"], nu)


def parse_section_material(ctx, where, item, named_sections, named_materials):
    """(Section, Material | None) of a beam-like table with keys section and material."""
    if "section" not in item:
        raise ctx.fail(where, "missing required key 'section'")
    sec_v = item["section"]
    is_user = isinstance(sec_v, dict) and sec_v.get("type") == "user" or (
        isinstance(sec_v, str) and isinstance(named_sections.get(sec_v), dict) and named_sections[sec_v].get("type") == "user")
    mat = None
    if "material" in item:
        mat = parse_material(ctx, where / "material", item["material"], named_materials)
    elif not is_user:
        raise ctx.fail(where, "missing required key 'material' (a name from "
                              f"{sorted(MATERIALS)} or a table {{E, nu, rho}})")
    sec = parse_section(ctx, where / "section", sec_v, mat.nu if mat is not None else 0.3, named_sections)
    return sec, mat


def _drive_one(ctx, where, d) -> Drive:
    if not isinstance(d, dict):
        raise ctx.expected(where, "a drive table {type = \"rest_to_rest\", amplitude, duration}", d)
    if "type" not in d:
        raise ctx.fail(where, f"missing required key 'type' (one of {list(DRIVE_FIELDS)})")
    kind = d["type"]
    if isinstance(kind, str):
        kind = kind.replace("-", "_")
    kind = _string(ctx, where / "type", kind, tuple(DRIVE_FIELDS))
    req, opt = DRIVE_FIELDS[kind]
    _check_keys(ctx, where, d, ("type",) + req + opt, req)
    units = {"amplitude": "rad or m", "duration": "s", "rate": "rad/s or m/s", "q0": "rad or m", "phase": "rad"}
    if kind == "sine":
        units["rate"] = "rad/s (angular frequency)"
    val = {k: _number(ctx, where / k, d[k], positive=k == "duration", unit=units[k]) for k in req + opt if k in d}
    q0 = val.get("q0", 0.0)
    if kind == "rest_to_rest":
        return Drive.rest_to_rest(val["amplitude"], val["duration"], q0)
    if kind == "constant_velocity":
        return Drive.constant_velocity(val["rate"], q0)
    if kind == "sine":
        return Drive.sine(val["amplitude"], val["rate"], val.get("phase", 0.0), q0)
    if kind == "spinup":
        return Drive.spinup(val["rate"], val["duration"], q0)
    return Drive.target(q0)


def parse_drive(ctx, where, v, ncoord, kind):
    if ncoord == 0:
        raise ctx.expected(where, "no drive: a rigid joint has no coordinate to drive", v)
    if isinstance(v, list):
        if len(v) != ncoord:
            raise ctx.expected(where, f"one drive table or a list of {ncoord} for a {kind} joint", v)
        drives = [_drive_one(ctx, where / i, d) for i, d in enumerate(v)]
        if len({d.kind for d in drives}) != 1:
            raise ctx.expected(where, "drives of one type for all coordinates", [d.kind for d in drives])
        return drives
    return _drive_one(ctx, where, v)


def _coords(ctx, where, v, k, unit, nonneg=False):
    """A number (all coordinates) or a list of k numbers."""
    if isinstance(v, list):
        if len(v) != k:
            raise ctx.expected(where, f"a number or a list of {k} numbers [{unit}]", v)
        return np.array([_number(ctx, where / i, x, nonneg=nonneg, unit=unit) for i, x in enumerate(v)])
    return np.full(k, _number(ctx, where, v, nonneg=nonneg, unit=unit))


# ---------------------------------------------------------------------------------------------------------------
# specs
# ---------------------------------------------------------------------------------------------------------------
@dataclass
class RecordSpec:
    """Frames recorded by run_scene: names (as in the file), node indices, and the recording interval in steps."""

    frames: list
    nodes: list
    every: int = 1


@dataclass
class SolverSpec:
    """[solver] table: dt [s], t_end [s], rho_inf [-], max_iter, atol [m, rad], rtol [-], linear_solver."""

    dt: float = 1e-2
    t_end: float = 1.0
    rho_inf: float = 0.5
    max_iter: int = 25
    atol: float = 1e-10
    rtol: float = 1e-8
    linear_solver: str = "auto"

    def options(self):
        from flexwarp.solver import SolverOptions

        return SolverOptions(dt=self.dt, rho_inf=self.rho_inf, max_iter=self.max_iter, atol=self.atol, rtol=self.rtol,
                             linear_solver=self.linear_solver)


@dataclass
class SceneInfo:
    """What load_scene learned besides the builder (kept on the builder as `scene_info`)."""

    name: str = "scene"
    refs: dict = field(default_factory=dict)  # name -> ("body", node) | ("beam", Beam) | ("node", node) | ("ground",)
    joint_where: list = field(default_factory=list)  # per builder joint: (label for messages)
    source: str = "<scene>"


# ---------------------------------------------------------------------------------------------------------------
# the loader
# ---------------------------------------------------------------------------------------------------------------
def _read_source(path_or_text, base_dir):
    """-> (data dict, text or None, label, base_dir)."""
    if isinstance(path_or_text, dict):
        return path_or_text, None, "<scene>", Path(base_dir or ".")
    if isinstance(path_or_text, Path) or (isinstance(path_or_text, str) and "\n" not in path_or_text
                                          and "=" not in path_or_text):
        p = Path(path_or_text)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise InputError(f"scene file {str(p)!r} does not exist") from None
        except IsADirectoryError:
            raise InputError(f"scene file {str(p)!r} is a directory, expected a .toml file") from None
        except (OSError, UnicodeDecodeError) as e:
            raise InputError(f"scene file {str(p)!r} cannot be read: {e}") from None
        label, base = str(p), Path(base_dir) if base_dir else p.resolve().parent
    elif isinstance(path_or_text, str):
        text, label, base = path_or_text, "<scene>", Path(base_dir or ".")
    else:
        raise InputError(f"load_scene: expected a path, TOML text or a dict, got {type(path_or_text).__name__}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            msg = msg[: m.start()].strip()
            raise InputError(f"{label}:{m.group(1)}: invalid TOML (column {m.group(2)}): {msg}") from None
        raise InputError(f"{label}: invalid TOML: {msg}") from None
    return data, text, label, base


def load_scene(path_or_text, base_dir=None, check=True):
    """Reads a TOML scene (a path, TOML text, or an already parsed dict) into (builder, record_spec, solver_spec).

    check: also build the model once and reject an over-constrained loop (rank-deficient constraint Jacobian at the
    initial configuration, see check_constraints). The returned builder carries `scene_info` (names -> nodes)."""
    data, text, label, base = _read_source(path_or_text, base_dir)
    ctx = Context(label, text)
    top = Where("")
    _check_keys(ctx, top, data, TOP_KEYS)
    scene = _table(ctx, Where("scene"), data.get("scene", {}))
    _check_keys(ctx, Where("scene"), scene, SCENE_KEYS)
    sname = _string(ctx, Where("scene") / "name", scene["name"]) if "name" in scene else (
        Path(label).stem if label != "<scene>" else "scene")
    if "description" in scene:
        _string(ctx, Where("scene") / "description", scene["description"])
    gravity = _vector(ctx, Where("scene") / "gravity", scene["gravity"], 3, "m/s^2") if "gravity" in scene else (0, 0, -9.81)
    inertia = _string(ctx, Where("scene") / "inertia", scene.get("inertia", "lumped"), INERTIA_MODES)
    b = SceneBuilder(gravity=gravity, inertia=inertia)
    info = SceneInfo(name=sname, source=label)
    refs = info.refs
    refs["ground"] = ("ground",)
    owner_where = {}  # name -> Where of its defining table
    sections = _table(ctx, Where("sections"), data.get("sections", {}))
    materials = _table(ctx, Where("materials"), data.get("materials", {}))
    for nm in materials:
        _name(ctx, Where("materials") / nm, nm)
    for nm in sections:
        _name(ctx, Where("sections") / nm, nm)
    attached = set()  # nodes touched by a joint or an element
    free_nodes = set()
    joint_label = info.joint_where

    def define(where, name, ref):
        if name in refs:
            prev = owner_where.get(name)
            raise ctx.fail(where / "name", f"duplicate name {name!r} (already used by {prev}); names must be unique")
        refs[name] = ref
        owner_where[name] = where

    # ---- URDF ----
    flexible = _table(ctx, Where("flexible"), data.get("flexible", {}))
    urdf_joints = _table(ctx, Where("urdf_joints"), data.get("urdf_joints", {}))
    if "urdf" in scene:
        upath = _string(ctx, Where("scene") / "urdf", scene["urdf"])
        upath = Path(upath) if os.path.isabs(upath) else base / upath
        flex = {}
        for link, spec in flexible.items():
            w = Where(f"flexible.{link}")
            _table(ctx, w, spec)
            _check_keys(ctx, w, spec, FLEXIBLE_KEYS, ("section", "elements"))
            sec, mat = parse_section_material(ctx, w, spec, sections, materials)
            f = dict(section=sec, material=mat, elements=_integer(ctx, w / "elements", spec["elements"], 1, MAX_ELEMENTS))
            if "end" in spec:
                f["end"] = _vector(ctx, w / "end", spec["end"], 3, "m")
            if "normal" in spec:
                f["normal"] = _vector(ctx, w / "normal", spec["normal"], 3, nonzero=True)
            flex[link] = f
        drives, damping, q_init = {}, {}, {}
        for jn, spec in urdf_joints.items():
            w = Where(f"urdf_joints.{jn}")
            _table(ctx, w, spec)
            _check_keys(ctx, w, spec, URDF_JOINT_KEYS)
            if "drive" in spec:
                drives[jn] = (w / "drive", spec["drive"])
            if "damping" in spec:
                damping[jn] = _number(ctx, w / "damping", spec["damping"], nonneg=True, unit="N m s/rad or N s/m")
            if "q_init" in spec:
                q_init[jn] = (w / "q_init", spec["q_init"])
        from flexwarp.urdf import load_urdf

        try:
            _, uinfo = load_urdf(upath, flexible=flex, builder=b, drives=drives, damping=damping, q_init=q_init,
                                 ctx=ctx)
        except InputError as e:
            if str(e).startswith(ctx.label + ":"):
                raise
            raise InputError(f"{ctx.prefix(Where('scene') / 'urdf')}scene.urdf: {e}") from None
        for nm, ref in uinfo["refs"].items():
            define(Where("scene") / "urdf", nm, ref)
        joint_label.extend(f"URDF joint {jn!r}" for jn in uinfo["joint_names"])
        attached.update(uinfo["attached"])
    elif flexible or urdf_joints:
        which = "flexible" if flexible else "urdf_joints"
        raise ctx.fail(Where(which), "needs scene.urdf (the URDF file whose links/joints it names)")

    # ---- bodies ----
    bodies = _array_of_tables(ctx, data, "body")
    for i, it in enumerate(bodies):
        w = Where("body", i)
        _check_keys(ctx, w, it, BODY_KEYS, ("name", "mass", "inertia"))
        name = _name(ctx, w / "name", it["name"])
        m = _number(ctx, w / "mass", it["mass"], positive=True, unit="kg")
        j = _inertia(ctx, w / "inertia", it["inertia"], positive=True)
        pos = _vector(ctx, w / "position", it["position"], 3, "m") if "position" in it else np.zeros(3)
        rot = _rotation(ctx, w / "rotation", it["rotation"]) if "rotation" in it else np.eye(3)
        node = ctx.wrap(w, b.add_body, m, j, pos, rot, name=name)
        define(w, name, ("body", node))
        if "free" in it and _bool(ctx, w / "free", it["free"]):
            free_nodes.add(node)

    def node_ref(where, ref, allow_ground=False, allow_beam=False):
        """-> node index (None = ground; a Beam if allow_beam and the name is a whole beam)."""
        if not isinstance(ref, str):
            raise ctx.expected(where, "a name (body, 'beam.start', 'beam.end', 'beam.node<k>'"
                                      + (" or 'ground'" if allow_ground else "") + ")", ref)
        base_name, _, part = ref.partition(".")
        r = refs.get(base_name)
        if r is None:
            choices = [k for k in refs if allow_ground or k != "ground"]
            close = difflib.get_close_matches(base_name, choices, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            all_beams = data.get("beam", [])
            later = isinstance(all_beams, list) and any(isinstance(x, dict) and x.get("name") == base_name
                                                        for x in all_beams)
            why = " (it is a beam defined later in the file: define it first)" if later else ""
            raise ctx.expected(where, f"the name of a defined body or beam{why}; known: {', '.join(choices)}{hint}", ref)
        if r[0] == "ground":
            if part or not allow_ground:
                raise ctx.expected(where, "a body or beam node ('ground' is allowed only as a joint parent)", ref)
            return None
        if r[0] in ("body", "node"):
            if part:
                raise ctx.expected(where, f"{base_name!r} alone ({base_name!r} is a body: it has a single node)", ref)
            return r[1]
        beam = r[1]
        if not part:
            if allow_beam:
                return beam
            raise ctx.expected(where, f"a node of beam {base_name!r}: '{base_name}.start', '{base_name}.end' or "
                                      f"'{base_name}.node<k>' (k = 0..{len(beam.nodes) - 1})", ref)
        if part == "start":
            return beam.first
        if part == "end":
            return beam.last
        m = re.fullmatch(r"node(\d+)", part)
        if m and int(m.group(1)) < len(beam.nodes):
            return beam.nodes[int(m.group(1))]
        raise ctx.expected(where, f"'{base_name}.start', '{base_name}.end' or '{base_name}.node<k>' with "
                                  f"k = 0..{len(beam.nodes) - 1}", ref)

    # ---- beams ----
    beams = _array_of_tables(ctx, data, "beam")
    for i, it in enumerate(beams):
        w = Where("beam", i)
        _check_keys(ctx, w, it, BEAM_KEYS, ("name", "elements"))
        name = _name(ctx, w / "name", it["name"])
        if name in refs:
            raise ctx.fail(w / "name", f"duplicate name {name!r} (already used by {owner_where.get(name)}); "
                                       "names must be unique")
        ne = _integer(ctx, w / "elements", it["elements"], 1, MAX_ELEMENTS)
        sec, mat = parse_section_material(ctx, w, it, sections, materials)
        normal = _vector(ctx, w / "normal", it["normal"], 3, nonzero=True) if "normal" in it else None
        ends = {}
        for end in ("start", "end"):
            at = None
            if f"{end}_at" in it:
                at = node_ref(w / f"{end}_at", it[f"{end}_at"])
            if end in it:
                p = _vector(ctx, w / end, it[end], 3, "m")
            elif at is not None:
                p = b.node_pose[at][:3, 3].copy()
            else:
                raise ctx.fail(w, f"missing required key {end!r} (a point [m]) or {end}_at (a node name)")
            ends[end] = (p, at)
        (p0, a0), (p1, a1) = ends["start"], ends["end"]
        if np.linalg.norm(p1 - p0) <= 1e-12 * max(1.0, np.linalg.norm(p0)):
            raise ctx.expected(w / "end", f"a point different from start {p0.tolist()} (the beam length must be > 0) [m]",
                               p1.tolist())
        if a0 is not None and a0 == a1:
            raise ctx.expected(w / "end_at", "a node other than start_at", it.get("end_at"))
        rot = ctx.wrap(w / "normal", beam_frame, p1 - p0, normal)
        poses = [se3np.make(rot, p0 + (p1 - p0) * k / ne) for k in range(ne + 1)]

        def shared(at, pose):
            if at is None:
                return False
            h = b.node_pose[at]
            return np.linalg.norm(h[:3, 3] - pose[:3, 3]) < 1e-12 * max(1.0, np.linalg.norm(pose[:3, 3])) and \
                np.abs(h[:3, :3] - pose[:3, :3]).max() < 1e-9
        s_node = a0 if shared(a0, poses[0]) else None
        e_node = a1 if shared(a1, poses[-1]) else None
        if ne == 1 and s_node is not None and e_node is not None and any(
                set(e.nodes) == {s_node, e_node} for e in b.elements):
            raise ctx.fail(w, "duplicates an existing beam element between the same two nodes")
        beam = ctx.wrap(w, b.add_beam_from_poses, poses, sec, mat, s_node, e_node, name)
        define(w, name, ("beam", beam))
        attached.update(beam.nodes)
        for end, at, own, node in (("start", a0, s_node, beam.first), ("end", a1, e_node, beam.last)):
            if at is not None and own is None:  # weld the beam end to the named node
                ctx.wrap(w / f"{end}_at", b.add_joint, "rigid", at, node, frame=se3np.make(np.eye(3), b.node_pose[node][:3, 3]),
                         name=f"{name}.{end}_weld")
                joint_label.append(f"{w}.{end}_at (weld to {it[f'{end}_at']!r})")
                attached.update([at, node])

    # ---- masses ----
    for i, it in enumerate(_array_of_tables(ctx, data, "mass")):
        w = Where("mass", i)
        _check_keys(ctx, w, it, MASS_KEYS, ("at", "mass"))
        if "name" in it:
            _string(ctx, w / "name", it["name"])
        node = node_ref(w / "at", it["at"])
        m = _number(ctx, w / "mass", it["mass"], positive=True, unit="kg")
        j = _inertia(ctx, w / "inertia", it["inertia"], positive=False) if "inertia" in it else None
        off = _vector(ctx, w / "offset", it["offset"], 3, "m") if "offset" in it else np.zeros(3)
        ctx.wrap(w, b.add_mass, node, m, j, off)

    # ---- joints ----
    joint_names = {j.name for j in b.joints}
    for i, it in enumerate(_array_of_tables(ctx, data, "joint")):
        w = Where("joint", i)
        _check_keys(ctx, w, it, JOINT_KEYS, ("type", "parent", "child"))
        kind = _string(ctx, w / "type", it["type"], JOINT_TYPES)
        k = JOINT_NCOORD[kind]
        name = _name(ctx, w / "name", it["name"]) if "name" in it else f"joint{i}"
        if name in joint_names:
            raise ctx.fail(w / "name", f"duplicate joint name {name!r}")
        joint_names.add(name)
        parent = node_ref(w / "parent", it["parent"], allow_ground=True)
        child = node_ref(w / "child", it["child"])
        if parent == child:
            raise ctx.expected(w / "child", f"a node other than the parent {it['parent']!r}", it["child"])
        pos = _vector(ctx, w / "position", it["position"], 3, "m") if "position" in it else b.node_pose[child][:3, 3].copy()
        axis = _vector(ctx, w / "axis", it["axis"], 3, nonzero=True) if "axis" in it else np.array([0.0, 0, 1])
        pitch = _number(ctx, w / "pitch", it["pitch"], unit="m/rad") if "pitch" in it else 0.0
        if "pitch" in it and kind != "screw":
            raise ctx.expected(w / "pitch", "no pitch: only a screw joint has one", it["pitch"])
        if kind == "rigid":
            for key in ("damping", "q_init", "qdot_init", "drive"):
                if key in it:
                    raise ctx.expected(w / key, f"no {key}: a rigid joint has no coordinate", it[key])
        damping = _coords(ctx, w / "damping", it["damping"], k, "N m s/rad or N s/m", nonneg=True) if "damping" in it else 0.0
        drive = parse_drive(ctx, w / "drive", it["drive"], k, kind) if "drive" in it else None
        q_init = _coords(ctx, w / "q_init", it["q_init"], k, "rad or m") if "q_init" in it else None
        if drive is not None and "q_init" in it:
            raise ctx.expected(w / "q_init", "no q_init on a driven joint (use drive.q0)", it["q_init"])
        qdot = _coords(ctx, w / "qdot_init", it["qdot_init"], k, "rad/s or m/s") if "qdot_init" in it else None
        if drive is not None and qdot is not None:
            raise ctx.expected(w / "qdot_init", "no qdot_init on a driven joint (the drive sets it)", it["qdot_init"])
        if isinstance(damping, np.ndarray) and k > 0 and np.all(damping == damping[0]):
            damping = float(damping[0])
        elif isinstance(damping, np.ndarray) and k == 0:
            damping = 0.0
        jid = ctx.wrap(w, b.add_joint, kind, parent, child, position=pos, axis=axis, pitch=pitch, drive=drive,
                       damping=damping, q_init=q_init, name=name)
        if not np.isscalar(damping):  # per-coordinate damping
            b.joints[jid].damping[:k] = damping
        if qdot is not None:
            b.joints[jid].qd0[:k] = qdot
        joint_label.append(f"{w} {name!r}")
        attached.update([child] + ([parent] if parent is not None else []))

    # ---- loads ----
    for i, it in enumerate(_array_of_tables(ctx, data, "load")):
        w = Where("load", i)
        _check_keys(ctx, w, it, LOAD_KEYS, ("at",))
        if "name" in it:
            _string(ctx, w / "name", it["name"])
        node = node_ref(w / "at", it["at"])
        f = _vector(ctx, w / "force", it["force"], 3, "N") if "force" in it else np.zeros(3)
        mo = _vector(ctx, w / "moment", it["moment"], 3, "N m") if "moment" in it else np.zeros(3)
        if "force" not in it and "moment" not in it:
            raise ctx.fail(w, "missing 'force' [N] or 'moment' [N m]")
        ctx.wrap(w, b.add_load, node, f, mo)

    # ---- initial velocities ----
    init = _table(ctx, Where("initial"), data.get("initial", {}))
    _check_keys(ctx, Where("initial"), init, INITIAL_KEYS)
    if "omega" in init or "point" in init:
        om = _vector(ctx, Where("initial") / "omega", init.get("omega", [0, 0, 0]), 3, "rad/s")
        pt = _vector(ctx, Where("initial") / "point", init["point"], 3, "m") if "point" in init else np.zeros(3)
        b.set_rotation_about(om, pt)
    vel = init.get("velocity", [])
    if not isinstance(vel, list):
        raise ctx.expected(Where("initial") / "velocity", "an array of tables [[initial.velocity]]", vel)
    for i, it in enumerate(vel):
        w = Where("initial.velocity", i)
        _table(ctx, w, it)
        _check_keys(ctx, w, it, VELOCITY_KEYS, ("at",))
        tgt = node_ref(w / "at", it["at"], allow_beam=True)
        lin = _vector(ctx, w / "linear", it["linear"], 3, "m/s") if "linear" in it else np.zeros(3)
        ang = _vector(ctx, w / "angular", it["angular"], 3, "rad/s") if "angular" in it else np.zeros(3)
        for n in (tgt.nodes if hasattr(tgt, "nodes") else [tgt]):
            r = b.node_pose[n][:3, :3]
            b.set_velocity(n, np.concatenate([r.T @ lin, r.T @ ang]))

    # ---- record ----
    rec = _table(ctx, Where("record"), data.get("record", {}))
    _check_keys(ctx, Where("record"), rec, RECORD_KEYS)
    every = _integer(ctx, Where("record") / "every", rec["every"], 1) if "every" in rec else 1
    if "frames" in rec:
        fr = rec["frames"]
        if not (isinstance(fr, list) and fr):
            raise ctx.expected(Where("record") / "frames", "a non-empty list of frame names", fr)
        frames = [str(x) if isinstance(x, str) else x for x in fr]
        nodes = [node_ref(Where("record") / "frames" / i, x) for i, x in enumerate(frames)]
    else:
        frames, nodes = [], []
        for nm, r in refs.items():
            if r[0] in ("body", "node"):
                frames.append(nm)
                nodes.append(r[1])
            elif r[0] == "beam":
                frames.append(f"{nm}.end")
                nodes.append(r[1].last)
        if not frames:
            frames, nodes = [b.node_names[0]] if b.node_pose else [], [0] if b.node_pose else []

    # ---- solver ----
    sol = _table(ctx, Where("solver"), data.get("solver", {}))
    _check_keys(ctx, Where("solver"), sol, SOLVER_KEYS)
    ws = Where("solver")
    spec = SolverSpec()
    if "dt" in sol:
        spec.dt = _number(ctx, ws / "dt", sol["dt"], positive=True, unit="s")
    if "t_end" in sol:
        spec.t_end = _number(ctx, ws / "t_end", sol["t_end"], nonneg=True, unit="s")
    if "rho_inf" in sol:
        spec.rho_inf = _number(ctx, ws / "rho_inf", sol["rho_inf"])
        if not 0 <= spec.rho_inf <= 1:
            raise ctx.expected(ws / "rho_inf", "a spectral radius in [0, 1]", sol["rho_inf"])
    if "max_iter" in sol:
        spec.max_iter = _integer(ctx, ws / "max_iter", sol["max_iter"], 1, 1000)
    if "atol" in sol:
        spec.atol = _number(ctx, ws / "atol", sol["atol"], positive=True, unit="m, rad")
    if "rtol" in sol:
        spec.rtol = _number(ctx, ws / "rtol", sol["rtol"], positive=True)
    if "linear_solver" in sol:
        spec.linear_solver = _string(ctx, ws / "linear_solver", sol["linear_solver"], ("auto", "structured", "dense"))

    # ---- whole-scene checks ----
    if not b.node_pose:
        raise ctx.fail(None, "the scene has no bodies, beams or URDF links: expected at least one [[body]] or [[beam]]")
    for nm, r in refs.items():
        if r[0] == "body" and r[1] not in attached and r[1] not in free_nodes:
            raise ctx.fail(owner_where.get(nm), f"body {nm!r} is attached to nothing: no [[joint]] names it and no "
                                                "beam starts or ends at it; expected a joint (or free = true for a "
                                                "free-flying body)")
    _check_grounded(ctx, b, refs, owner_where, free_nodes)
    b.scene_info = info
    if check:
        check_constraints(b, ctx)
    return b, RecordSpec(frames, nodes, every), spec


def _check_grounded(ctx, b, refs, owner_where, free_nodes):
    """Every node must reach ground (or a free body) through beam elements and joints."""
    nn = len(b.node_pose)
    parent = list(range(nn + 1))  # union-find; index nn = ground

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def union(x, y):
        parent[find(x)] = find(y)

    for e in b.elements:
        union(*e.nodes)
    for j in b.joints:
        union(nn if j.parent < 0 else j.parent, j.child)
    held = {find(nn)} | {find(n) for n in free_nodes}
    for nm, r in refs.items():
        nodes = [r[1]] if r[0] in ("body", "node") else (r[1].nodes if r[0] == "beam" else [])
        if nodes and find(nodes[0]) not in held:
            group = sorted({k for k, rr in refs.items() if rr[0] != "ground" and
                            find(rr[1] if rr[0] in ("body", "node") else rr[1].first) == find(nodes[0])})
            kind = "body" if r[0] in ("body", "node") else "beam"
            raise ctx.fail(owner_where.get(nm), f"{kind} {nm!r} is attached to nothing that reaches ground (its "
                                                f"group: {', '.join(group)}); expected a chain of joints to 'ground' "
                                                "(or free = true on a body of the group)")


def constraint_jacobian(builder, reduced=False):
    """B = dPhi/d(nodes, passive coordinates) (nc x nq) at the builder's initial configuration, from the assembled
    iteration-matrix blocks of a one-instance model on the CPU. reduced: only the columns of nodes that joints
    touch and of the joint coordinates (the others are zero), returned as (B_reduced, column indices)."""
    from flexwarp.solver import Workspace, assemble

    model, state = builder.finalize(batch=1, device="cpu")
    ws = Workspace(model)
    ws.active.fill_(1)
    assemble(model, ws, state, state.pose, ws.identity_tan, state.q, state.v, state.vdot, state.lam, 1.0, 1.0, 0.0, 0.0)
    nn, njc, nj = model.n_node, model.n_jcoord, model.n_joint
    cpl_row = ws.cpl_row.numpy()  # (nn, nz, 1, 6): row k of B_node for border row njc + 6 j + k
    border = ws.border.numpy()  # (nz, nz, 1)
    jp = [j.parent for j in builder.joints]
    jc = [j.child for j in builder.joints]
    used = sorted({n for n in jp + jc if n >= 0}) if reduced else list(range(nn))
    slot = {n: i for i, n in enumerate(used)}
    bmat = np.zeros((6 * nj, 6 * len(used) + njc))
    for j in range(nj):
        rows = slice(6 * j, 6 * j + 6)
        for n in (jp[j], jc[j]):
            if n >= 0:
                bmat[rows, 6 * slot[n] : 6 * slot[n] + 6] = cpl_row[n, njc + 6 * j : njc + 6 * j + 6, 0]
        if njc:
            bmat[rows, 6 * len(used) :] = border[njc + 6 * j : njc + 6 * j + 6, :njc, 0]
    if not reduced:
        return bmat
    cols = np.concatenate([np.arange(6 * n, 6 * n + 6) for n in used] + [6 * nn + np.arange(njc)]).astype(int)
    return bmat, cols


def check_constraints(builder, ctx=None, rtol=1e-9):
    """Rejects an over-constrained mechanism: the constraint Jacobian B must have full row rank at the initial
    configuration (else the iteration matrix is singular). The message names the joints in the redundancy
    (those with a non-zero weight in a left null vector of B)."""
    if not builder.joints:
        return
    bmat, _ = constraint_jacobian(builder, reduced=True)
    if not np.all(np.isfinite(bmat)):
        raise (ctx or Context()).fail(Where("joint"), "constraint Jacobian is not finite at the initial configuration")
    u, s, _ = np.linalg.svd(bmat, full_matrices=True)
    smax = s.max() if s.size else 0.0
    rank = int(np.sum(s > rtol * max(smax, 1e-300)))
    nc = bmat.shape[0]
    if rank == nc:
        return
    null = u[:, rank:]
    labels = getattr(getattr(builder, "scene_info", None), "joint_where", [])
    involved = []
    for j in range(nc // 6):
        if np.linalg.norm(null[6 * j : 6 * j + 6]) > 1e-6:
            involved.append(labels[j] if j < len(labels) else f"joint {builder.joints[j].name!r}")
    ctx = ctx or Context()
    raise ctx.fail(None, f"over-constrained: the constraint Jacobian at the initial configuration has rank {rank} < "
                         f"{nc} rows ({nc - rank} redundant constraint(s)) among {', '.join(involved)}; expected "
                         "independent joints (e.g. make a link of the loop flexible, or replace a revolute joint of a "
                         "closed loop by a spherical or cylindrical one)")


# ---------------------------------------------------------------------------------------------------------------
# running, recording, checkpoints
# ---------------------------------------------------------------------------------------------------------------
CHECKPOINT_FORMAT = "flexwarp-checkpoint-1"


def scene_fingerprint(builder) -> str:
    """SHA-256 of the instance's topology, parameters and initial state (what a checkpoint must match)."""
    h = hashlib.sha256()
    h.update(json.dumps(builder.topology(), sort_keys=True, default=str).encode())
    for dct in (builder.instance_arrays(), builder.initial_state_arrays()):
        for k in sorted(dct):
            h.update(k.encode())
            h.update(np.ascontiguousarray(dct[k], dtype=np.float64).tobytes())
    return h.hexdigest()


@dataclass
class RunResult:
    """Recorded run: t (T,) [s], step (T,), positions (B, T, F, 3) [m], rotations (B, T, F, 3, 3), status (B,),
    fail_time (B,) [s], newton_iters (B, T), frames (F,) names, pose0 (T, nn, 4, 4) node poses of instance 0 (for
    the animation), topology for drawing, wall time of the stepping loop [s] and the steps taken in this call."""

    t: np.ndarray
    step: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    status: np.ndarray
    fail_time: np.ndarray
    newton_iters: np.ndarray
    frames: list
    pose0: np.ndarray
    drawing: dict
    name: str = "scene"
    dt: float = 0.0
    wall_s: float = 0.0
    steps_run: int = 0
    batch: int = 1
    final_state: dict | None = None  # State.to_numpy() at the end

    @property
    def failed(self):
        return [(int(i), int(self.status[i]), float(self.fail_time[i])) for i in np.flatnonzero(self.status != 0)]

    def save(self, path):
        data = dict(t=self.t, step=self.step, positions=self.positions, rotations=self.rotations, status=self.status,
                    fail_time=self.fail_time, newton_iters=self.newton_iters, frames=np.array(self.frames, dtype=str),
                    pose0=self.pose0, name=np.array(self.name), dt=np.array(self.dt), wall_s=np.array(self.wall_s),
                    batch=np.array(self.batch), **{f"draw_{k}": v for k, v in self.drawing.items()})
        _atomic_savez(path, data, "--out")

    def summary(self) -> str:
        n = self.steps_run
        rate = n * self.batch / self.wall_s if self.wall_s > 0 else float("inf")
        return (f"{self.name}: {n} steps x {self.batch} instances in {self.wall_s:.3f} s ({rate:.0f} instance-steps/s), "
                f"failed to converge: {len(self.failed)}")


def _atomic_savez(path, data, what):
    path = str(path)
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        d = os.path.dirname(os.path.abspath(path))
        os.makedirs(d, exist_ok=True)
        with open(tmp, "wb") as f:
            np.savez(f, **data)
        os.replace(tmp, path)
    except OSError as e:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise InputError(f"{what}: cannot write {path!r}: {e.strerror or e}") from None


def _drawing(builder) -> dict:
    nj = len(builder.joints)
    return dict(
        elem_node=np.array([e.nodes for e in builder.elements], dtype=np.int64).reshape(-1, 2),
        joint_parent=np.array([j.parent for j in builder.joints], dtype=np.int64),
        joint_child=np.array([j.child for j in builder.joints], dtype=np.int64),
        joint_frame_parent=np.array([j.ca for j in builder.joints]).reshape(nj, 4, 4),
        joint_frame_child=np.array([j.cb for j in builder.joints]).reshape(nj, 4, 4),
        joint_type=np.array([j.kind for j in builder.joints], dtype=str),
        node_names=np.array(builder.node_names, dtype=str),
    )


def save_checkpoint(path, state, step, solver: SolverSpec, builder, batch, device, rec=None, every=1):
    """Writes the full State (State.to_numpy()), the step index, time, solver settings, the scene fingerprint and
    the recording so far to an .npz (atomically)."""
    data = {f"state_{k}": v for k, v in state.to_numpy().items()}
    data.update(format=np.array(CHECKPOINT_FORMAT), step=np.array(step), time=np.array(step * solver.dt),
                fingerprint=np.array(scene_fingerprint(builder)), batch=np.array(batch), device=np.array(str(device)),
                solver=np.array(json.dumps(solver.__dict__, sort_keys=True)), every=np.array(every))
    if rec is not None:
        data.update({f"rec_{k}": v for k, v in rec.items()})
    _atomic_savez(path, data, "--checkpoint")


def _read_npz(path, missing: str, unreadable: str) -> dict:
    """All arrays of an .npz file; a missing or unreadable file is an InputError ("<missing> does not exist",
    "<unreadable> (<reason>)")."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputError(f"{missing} does not exist") from None
    except (OSError, ValueError, EOFError) as e:
        raise InputError(f"{unreadable} ({e})") from None


def load_checkpoint(path) -> dict:
    data = _read_npz(path, f"--resume: checkpoint {str(path)!r}", f"--resume: {str(path)!r} is not a readable .npz checkpoint")
    if str(data.get("format", "")) != CHECKPOINT_FORMAT:
        raise InputError(f"--resume: {str(path)!r} is not a flexwarp checkpoint (format {str(data.get('format'))!r}, "
                         f"expected {CHECKPOINT_FORMAT!r})")
    data["solver"] = json.loads(str(data["solver"]))
    data["state"] = {k[6:]: v for k, v in data.items() if k.startswith("state_")}
    data["rec"] = {k[4:]: v for k, v in data.items() if k.startswith("rec_")}
    return data


def run_scene(scene, batch=1, device="cpu", dt=None, t_end=None, progress=False, checkpoint=None,
              checkpoint_every=0, resume=None, base_dir=None) -> RunResult:
    """Simulates `batch` copies of a scene and records its frames.

    scene: (builder, record_spec, solver_spec) from load_scene, or anything load_scene reads. dt, t_end override
    [solver]. checkpoint: path written at the end (and every `checkpoint_every` steps); resume: a checkpoint path
    to continue from (same scene, batch and solver settings; the result matches the uninterrupted run bit for bit
    and holds the whole recording from t = 0)."""
    import warp as wp

    from flexwarp.solver import GeneralizedAlpha

    builder, rec_spec, spec = scene if isinstance(scene, tuple) else load_scene(scene, base_dir=base_dir)
    spec = SolverSpec(**spec.__dict__)
    if dt is not None:
        if not (_is_num(dt) and math.isfinite(dt) and dt > 0):
            raise InputError(f"--dt: expected a positive number [s], got {dt!r}")
        spec.dt = float(dt)
    if t_end is not None:
        if not (_is_num(t_end) and math.isfinite(t_end) and t_end >= 0):
            raise InputError(f"--t-end: expected a number >= 0 [s], got {t_end!r}")
        spec.t_end = float(t_end)
    ck = None
    if resume is not None:
        ck = load_checkpoint(resume)
        if batch is None:
            batch = int(ck["batch"])
        if int(ck["batch"]) != batch:
            raise InputError(f"--batch: expected the checkpoint's batch {int(ck['batch'])}, got {batch}")
        if str(ck["fingerprint"]) != scene_fingerprint(builder):
            raise InputError(f"--resume: checkpoint {str(resume)!r} was written for a different scene (parameters, "
                             "topology or initial state differ)")
        for k, v in ck["solver"].items():
            if k == "t_end":
                continue
            mine = getattr(spec, k)
            if mine != v:
                flag = "--dt" if k == "dt" else f"solver.{k}"
                raise InputError(f"{flag}: expected the checkpoint's {k} = {v!r} (a resumed run keeps the solver "
                                 f"settings), got {mine!r}")
    batch = 1 if batch is None else batch
    if not (isinstance(batch, int) and not isinstance(batch, bool) and batch >= 1):
        raise InputError(f"--batch: expected an integer >= 1, got {batch!r}")
    n_steps = int(round(spec.t_end / spec.dt))
    n_rec = n_steps // rec_spec.every + 2
    need = n_rec * (batch * (len(rec_spec.nodes) * 12 + 1) + 16 * len(builder.node_pose)) * 8
    if need > MAX_RECORD_BYTES:
        raise InputError(f"record: {n_steps} steps recorded every {rec_spec.every} for {batch} instance(s) need "
                         f"{need / 2**30:.1f} GiB; expected at most {MAX_RECORD_BYTES / 2**30:.0f} GiB (raise "
                         "[record] every, or shorten t_end)")
    model, state = builder.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, spec.options())
    every = rec_spec.every
    nodes = np.array(rec_spec.nodes, dtype=np.int64)
    rec_steps = sorted(set(range(0, n_steps + 1, every)) | {n_steps})
    slot = {s: i for i, s in enumerate(rec_steps)}
    nt, nf = len(rec_steps), len(nodes)
    pos = np.full((batch, nt, nf, 3), np.nan)
    rot = np.full((batch, nt, nf, 3, 3), np.nan)
    iters = np.zeros((batch, nt), dtype=np.int32)
    pose0 = np.full((nt, model.n_node, 4, 4), np.nan)

    def record(k):
        i = slot[k]
        p = state.pose.numpy()
        sel = p[:, nodes]
        pos[:, i] = sel[:, :, :3, 3]
        rot[:, i] = sel[:, :, :3, :3]
        iters[:, i] = state.newton_iters.numpy()
        pose0[i] = p[0]

    if ck is not None:
        k0 = int(ck["step"])
        if k0 > n_steps:
            raise InputError(f"--t-end: expected a time >= the checkpoint's {k0 * spec.dt:g} s, got {spec.t_end:g}")
        try:
            state.from_numpy(ck["state"])
        except (KeyError, ValueError) as e:
            raise InputError(f"--resume: checkpoint state does not fit this scene ({e})") from None
        r = ck["rec"]
        if r:
            for j, s in enumerate(r["step"].tolist()):
                if s in slot and s <= k0:
                    i = slot[s]
                    pos[:, i], rot[:, i], iters[:, i], pose0[i] = r["positions"][:, j], r["rotations"][:, j], \
                        r["newton_iters"][:, j], r["pose0"][j]
        if k0 in slot and np.isnan(pos[0, slot[k0], 0, 0] if nf else 0.0):
            record(k0)
    else:
        k0 = 0
        sim.initialize(state)
        record(0)
    bar = None
    if progress and n_steps > k0:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, initial=k0, unit="step", desc=getattr(getattr(builder, "scene_info", None), "name",
                                                                         "run"), delay=1.0, file=sys.stderr, leave=False)

    def rec_so_far(k):
        done = [s for s in rec_steps if s <= k]
        n = len(done)
        return dict(step=np.array(done), positions=pos[:, :n], rotations=rot[:, :n], newton_iters=iters[:, :n],
                    pose0=pose0[:n])

    t0 = time.perf_counter()
    try:
        for k in range(k0, n_steps):
            sim.step(state)
            if k + 1 in slot:
                record(k + 1)
            if bar is not None:
                bar.update()
            if checkpoint and checkpoint_every and (k + 1) % checkpoint_every == 0 and k + 1 < n_steps:
                save_checkpoint(checkpoint, state, k + 1, spec, builder, batch, device, rec_so_far(k + 1), every)
    finally:
        wp.synchronize()
        wall = time.perf_counter() - t0
        if bar is not None:
            bar.close()
    if checkpoint:
        save_checkpoint(checkpoint, state, n_steps, spec, builder, batch, device, rec_so_far(n_steps), every)
    steps = np.array(rec_steps)
    return RunResult(t=steps * spec.dt, step=steps, positions=pos, rotations=rot, status=state.status.numpy().copy(),
                     fail_time=state.fail_time.numpy().copy(), newton_iters=iters, frames=list(rec_spec.frames),
                     pose0=pose0, drawing=_drawing(builder),
                     name=getattr(getattr(builder, "scene_info", None), "name", "scene"), dt=spec.dt, wall_s=wall,
                     steps_run=n_steps - k0, batch=batch, final_state=state.to_numpy())


# ---------------------------------------------------------------------------------------------------------------
# plots
# ---------------------------------------------------------------------------------------------------------------
def _load_run(path) -> dict:
    data = _read_npz(path, f"run file {str(path)!r}", f"run file {str(path)!r} is not a readable .npz")
    for k in ("t", "positions", "frames", "pose0"):
        if k not in data:
            raise InputError(f"run file {str(path)!r} has no {k!r}: expected the output of `flexwarp run --out`")
    return data


def plot_run(data: dict, out, instance=0):
    """x, y, z of every recorded frame against t (instance `instance` bold, the others faint) and the paths in
    the plane of largest motion."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, p, frames = data["t"], data["positions"], [str(f) for f in data["frames"]]
    nb = p.shape[0]
    if not 0 <= instance < nb:
        raise InputError(f"--instance: expected 0..{nb - 1}, got {instance}")
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for c, lab in enumerate("xyz"):
        ax = axes.flat[c]
        for f, name in enumerate(frames):
            col = colors[f % len(colors)]
            for i in range(min(nb, 32)):
                if i != instance:
                    ax.plot(t, p[i, :, f, c], color=col, alpha=0.2, lw=0.7)
            ax.plot(t, p[instance, :, f, c], color=col, lw=1.6, label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    a, bax = _plane(p[instance].reshape(-1, 3))
    ax = axes.flat[3]
    for f, name in enumerate(frames):
        ax.plot(p[instance, :, f, a], p[instance, :, f, bax], color=colors[f % len(colors)], label=name)
    ax.set_xlabel(f"{'xyz'[a]} [m]")
    ax.set_ylabel(f"{'xyz'[bax]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.set_title("paths")
    name = str(data.get("name", "run"))
    fig.suptitle(f"{name}: recorded frames (instance {instance} of {nb})")
    fig.tight_layout()
    _savefig(fig, out)
    plt.close(fig)


def _savefig(fig, out):
    try:
        d = os.path.dirname(os.path.abspath(str(out)))
        os.makedirs(d, exist_ok=True)
        fig.savefig(out, dpi=110)
    except (OSError, ValueError) as e:
        raise InputError(f"--out: cannot write {str(out)!r}: {e}") from None


def _plane(pts):
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return 0, 1
    ext = pts.max(0) - pts.min(0)
    a, b = sorted(np.argsort(-ext)[:2])
    return int(a), int(b)


def _segments(pose, d):
    """Line segments of the mechanism at node poses (nn, 4, 4): beam elements, and node -> joint point lines."""
    segs, anchors = [], []
    for a, b in d["draw_elem_node"]:
        segs.append((pose[a, :3, 3], pose[b, :3, 3]))
    for j in range(len(d["draw_joint_parent"])):
        pa, pc = d["draw_joint_parent"][j], d["draw_joint_child"][j]
        hp = np.eye(4) if pa < 0 else pose[pa]
        jp = (hp @ d["draw_joint_frame_parent"][j])[:3, 3]
        jc = (pose[pc] @ d["draw_joint_frame_child"][j])[:3, 3]
        if pa >= 0:
            segs.append((pose[pa, :3, 3], jp))
        else:
            anchors.append(jp)
        segs.append((pose[pc, :3, 3], jc))
        if np.linalg.norm(jp - jc) > 1e-9:
            segs.append((jp, jc))
    return segs, anchors


def animate_run(data: dict, out, fps=20, max_frames=120):
    """GIF of instance 0: beams, rigid links (centre of mass to joints), ground anchors and the recorded frames'
    traces, projected on the plane of largest motion (matplotlib, PillowWriter)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.collections import LineCollection

    pose0, t, p = data["pose0"], data["t"], data["positions"]
    ok = np.all(np.isfinite(pose0.reshape(len(pose0), -1)), axis=1)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        raise InputError("--animate: the run file holds no finite poses to draw")
    if len(idx) > max_frames:
        idx = idx[np.linspace(0, len(idx) - 1, max_frames).round().astype(int)]
    all_pts = np.concatenate([pose0[idx, :, :3, 3].reshape(-1, 3), p[0][idx].reshape(-1, 3)])
    a, b = _plane(all_pts)
    lo, hi = np.nanmin(all_pts, 0), np.nanmax(all_pts, 0)
    pad = 0.08 * max(hi[a] - lo[a], hi[b] - lo[b], 1e-3)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.set_xlim(lo[a] - pad, hi[a] + pad)
    ax.set_ylim(lo[b] - pad, hi[b] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'xyz'[a]} [m]")
    ax.set_ylabel(f"{'xyz'[b]} [m]")
    ax.grid(alpha=0.3)
    lines = LineCollection([], colors="tab:blue", linewidths=2.2)
    ax.add_collection(lines)
    nodes, = ax.plot([], [], "o", color="tab:blue", ms=3)
    anchors, = ax.plot([], [], "s", color="k", ms=7)
    traces = [ax.plot([], [], lw=0.8, alpha=0.7)[0] for _ in range(p.shape[2])]
    title = ax.set_title("")
    name = str(data.get("name", "run"))

    def draw(k):
        i = idx[k]
        segs, anc = _segments(pose0[i], data)
        lines.set_segments([[(s[0][a], s[0][b]), (s[1][a], s[1][b])] for s in segs])
        nodes.set_data(pose0[i, :, :3, 3][:, a], pose0[i, :, :3, 3][:, b])
        if anc:
            anc = np.array(anc)
            anchors.set_data(anc[:, a], anc[:, b])
        for f, tr in enumerate(traces):
            tr.set_data(p[0, : i + 1, f, a], p[0, : i + 1, f, b])
        title.set_text(f"{name}   t = {t[i]:.3f} s")
        return [lines, nodes, anchors, title, *traces]

    anim = FuncAnimation(fig, draw, frames=len(idx), blit=False)
    try:
        d = os.path.dirname(os.path.abspath(str(out)))
        os.makedirs(d, exist_ok=True)
        anim.save(out, writer=PillowWriter(fps=fps))
    except (OSError, ValueError) as e:
        raise InputError(f"--animate: cannot write {str(out)!r}: {e}") from None
    finally:
        plt.close(fig)
    return len(idx)


# ---------------------------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise InputError(f"{self.prog}: {message}")


def _guard(fn, argv):
    """Runs a command: InputError goes to the CLI (one line, exit 2); anything else becomes one line too (exit 1;
    FLEXWARP_DEBUG=1 shows the traceback)."""
    try:
        return fn(argv)
    except (InputError, SystemExit, KeyboardInterrupt):
        raise
    except Exception as e:  # noqa: BLE001 - the user gets one line, never a traceback
        if os.environ.get("FLEXWARP_DEBUG"):
            raise
        print(f"flexwarp: internal error: {type(e).__name__}: {e} (FLEXWARP_DEBUG=1 shows the traceback)",
              file=sys.stderr)
        return 1


def _positive_float(flag):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"expected a positive number, got {s!r}")
        return v
    return conv


def _nonneg_float(s):
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {s!r}")
    return v


def _pos_int(s):
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {s!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {s!r}")
    return v


def _run(argv):
    p = _Parser(prog="flexwarp run", description="Simulate a TOML scene file and record its frames")
    p.add_argument("scene", help="scene file (.toml), see docs/scene_format.md")
    p.add_argument("--out", help="output .npz: t (T,), positions (B,T,F,3) [m], rotations (B,T,F,3,3), status (B,)")
    p.add_argument("--batch", type=_pos_int, default=None, help="instances (default 1, or the checkpoint's)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dt", type=_positive_float("--dt"), help="time step [s] (overrides [solver] dt)")
    p.add_argument("--t-end", type=_nonneg_float, help="end time [s] (overrides [solver] t_end)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--checkpoint", help="write the full state here at the end (and every --checkpoint-every steps)")
    p.add_argument("--checkpoint-every", type=_pos_int, default=0, help="steps between checkpoints")
    p.add_argument("--resume", help="continue from a checkpoint (same scene, batch and solver settings)")
    a = p.parse_args(argv)
    from flexwarp.cli.two_link import check_device

    check_device(a.device)
    scene = load_scene(a.scene)
    try:
        res = run_scene(scene, batch=a.batch, device=a.device, dt=a.dt, t_end=a.t_end, progress=not a.quiet,
                        checkpoint=a.checkpoint, checkpoint_every=a.checkpoint_every, resume=a.resume)
    except KeyboardInterrupt:
        print("flexwarp run: interrupted", file=sys.stderr)
        return 130
    if a.out:
        res.save(a.out)
    from flexwarp.kernels.codes import STATUS_TEXT as STATUS_NAMES

    print(res.summary())
    for i, st, tf in res.failed:
        print(f"  instance {i}: {STATUS_NAMES.get(st, st)} at t = {tf:.6g} s")
    if a.out:
        print(f"wrote {a.out}: positions {res.positions.shape}, rotations {res.rotations.shape}")
    return 3 if res.failed else 0


def _plot(argv):
    p = _Parser(prog="flexwarp plot", description="Trajectory plots and an animation of a `flexwarp run` output")
    p.add_argument("run", help="run file (.npz) written by `flexwarp run --out`")
    p.add_argument("--out", required=True, help="PNG of the recorded frames' x, y, z against t and their paths")
    p.add_argument("--animate", help="GIF of the mechanism (instance 0)")
    p.add_argument("--instance", type=int, default=0, help="instance drawn bold")
    p.add_argument("--fps", type=_pos_int, default=20)
    p.add_argument("--max-frames", type=_pos_int, default=120, help="frames of the GIF (subsampled)")
    p.add_argument("--usd", help="USDA file of every node's motion (instance 0) for 3D viewers")
    a = p.parse_args(argv)
    data = _load_run(a.run)
    plot_run(data, a.out, a.instance)
    msg = f"wrote {a.out}"
    if a.usd:
        from flexwarp.usd import export_usda

        export_usda(a.usd, data["t"], data["pose0"], data["draw_node_names"])
        msg += f" and {a.usd}"
    if a.animate:
        n = animate_run(data, a.animate, fps=a.fps, max_frames=a.max_frames)
        msg += f" and {a.animate} ({n} frames)"
    print(msg)
    return 0


def main_run(argv) -> int:
    """`flexwarp run SCENE.toml --out run.npz [--batch N] [--device D] [--dt H] [--t-end T] [--quiet]
    [--checkpoint FILE [--checkpoint-every N]] [--resume FILE]`."""
    return _guard(_run, argv)


def main_plot(argv) -> int:
    """`flexwarp plot run.npz --out tip.png [--animate anim.gif]`."""
    return _guard(_plot, argv)
