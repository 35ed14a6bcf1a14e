"""Declarative TOML scene files (issue 8): ``load_scene(path_or_text) -> (builder, record_spec, solver_spec)``.

A scene file describes one manipulator instance; ``flexwarp run`` simulates ``--batch`` copies of it and records
the poses of chosen frames. Every table and key is declared in flexwarp.io.scene_schema and documented (generated
from it) in docs/scene_format.md; in short::

    [scene]      gravity, inertia = "lumped" | "consistent", urdf = "arm.urdf" (optional)
    [sections.NAME] / [materials.NAME]   named sections and materials
    [[body]]     name, mass, inertia, position, rotation (rotation vector or 3x3), free
    [[beam]]     name, start, end, elements, section, material, normal, start_at, end_at
    [[mass]]     at, mass, inertia, offset                    (payloads on a node)
    [[joint]]    name, type, parent ("ground" or a node), child, position, axis, pitch, damping, q_init,
                 qdot_init, drive = {type = ..., ...}
    [[load]]     at, force, moment
    [ground] / [[obstacle]] / [[contact]]   contact with the world (flexwarp.io.contact_tables)
    [[tendon]]   name, beam, offset | offsets | helix = {radius, turns, phase}, end, tension
    [[rest_strain]], [[follower_moment]]  name, beam, components, elements, per_element, initial
    [initial]    omega, point, [[initial.velocity]] at, linear, angular
    [record]     frames = ["link2.end", ...], every
    [solver]     dt, t_end, and flexwarp.solver.SolverOptions' fields
    [flexible.LINK] / [urdf_joints.JOINT]   URDF links made flexible, drives of URDF joints

Node references: a body name ("crank"), a beam node ("link1.start", "link1.end", "link1.node3"), a URDF link
name, or "ground" (joint parents only).

Every error is an :class:`flexwarp.errors.InputError` whose message names the file and line (where known), the
field (``joint[2].axis``, 0-based index of the table in the file), the value and what was expected.
"""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.io import actuation_tables, contact_tables, readers, scene_tables
from flexwarp.io.locate import Context, Where
from flexwarp.io.mechanism_checks import check_attached, check_constraints, check_grounded
from flexwarp.io.scene_schema import SCENE, TOP_KEYS
from flexwarp.io.scene_spec import SceneContext, SceneInfo

__all__ = ["load_scene", "read_source"]


def _read_text(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"scene file {str(p)!r} does not exist") from None
    except IsADirectoryError:
        raise InputError(f"scene file {str(p)!r} is a directory, expected a .toml file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"scene file {str(p)!r} cannot be read: {e}") from None


def _parse_toml(text: str, label: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            msg = msg[: m.start()].strip()
            raise InputError(f"{label}:{m.group(1)}: invalid TOML (column {m.group(2)}): {msg}") from None
        raise InputError(f"{label}: invalid TOML: {msg}") from None


def read_source(path_or_text, base_dir=None):
    """(data dict, text or None, label for messages, base folder of relative paths) of a scene given as a path,
    TOML text or an already parsed dict."""
    if isinstance(path_or_text, dict):
        return path_or_text, None, "<scene>", Path(base_dir or ".")
    is_path = isinstance(path_or_text, Path) or (isinstance(path_or_text, str) and "\n" not in path_or_text
                                                 and "=" not in path_or_text)
    if is_path:
        p = Path(path_or_text)
        text = _read_text(p)
        label, base = str(p), Path(base_dir) if base_dir else p.resolve().parent
    elif isinstance(path_or_text, str):
        text, label, base = path_or_text, "<scene>", Path(base_dir or ".")
    else:
        raise InputError(f"load_scene: expected a path, TOML text or a dict, got {type(path_or_text).__name__}")
    return _parse_toml(text, label), text, label, base


def _named_tables(sc):
    """[sections.NAME] and [materials.NAME]: read where a beam names them."""
    ctx, data = sc.ctx, sc.data
    sc.sections = readers.read_table(ctx, Where("sections"), data.get("sections", {}))
    sc.materials = readers.read_table(ctx, Where("materials"), data.get("materials", {}))
    for nm in sc.materials:
        readers.read_name(ctx, Where("materials") / nm, nm)
    for nm in sc.sections:
        readers.read_name(ctx, Where("sections") / nm, nm)


def load_scene(path_or_text, base_dir=None, check=True):
    """Reads a TOML scene (a path, TOML text, or an already parsed dict) into (builder, record_spec, solver_spec).

    check: also build the model once and reject an over-constrained loop (rank-deficient constraint Jacobian at the
    initial configuration, see flexwarp.io.mechanism_checks.check_constraints). The returned builder carries
    `scene_info` (names -> nodes)."""
    data, text, label, base = read_source(path_or_text, base_dir)
    ctx = Context(label, text)
    readers.check_keys(ctx, Where(""), data, TOP_KEYS)
    scene = SCENE.read(ctx, Where("scene"), data.get("scene", {}))
    name = scene.get("name", Path(label).stem if label != "<scene>" else "scene")
    b = SceneBuilder(gravity=scene["gravity"], inertia=scene["inertia"])
    sc = SceneContext(ctx, data, b, SceneInfo(name=name, source=label), base)
    _named_tables(sc)
    scene_tables.read_urdf(sc, scene)
    scene_tables.read_bodies(sc)
    scene_tables.read_beams(sc)
    scene_tables.read_masses(sc)
    scene_tables.read_joints(sc)
    scene_tables.read_loads(sc)
    contact_tables.read_contacts(sc)  # contact with the world (issue 13)
    actuation_tables.read_tendons(sc)  # [[tendon]], [[rest_strain]] (issue 13)
    actuation_tables.read_rest_strains(sc)
    actuation_tables.read_follower_moments(sc)
    scene_tables.read_initial(sc)
    record = scene_tables.read_record(sc)
    solver = scene_tables.read_solver(sc)
    if not b.node_pose:
        raise ctx.fail(None, "the scene has no bodies, beams or URDF links: expected at least one [[body]] or [[beam]]")
    check_attached(sc)
    check_grounded(sc)
    b.scene_info = sc.info
    if check:
        check_constraints(b, ctx)
    return b, record, solver
