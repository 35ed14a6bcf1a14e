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
                 qdot_init, drive = {type = ..., ...}, stiffness, rest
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

from pathlib import Path

from flexwarp.builder import SceneBuilder
from flexwarp.errors import InputError
from flexwarp.io import actuation_tables, budget, contact_tables, readers, scene_tables
from flexwarp.io.input_files import check_data, one_line, parse_toml, read_input_text
from flexwarp.io.locate import Context, Where
from flexwarp.io.mechanism_checks import check_attached, check_constraints, check_grounded
from flexwarp.io.scene_schema import SCENE, TOP_KEYS
from flexwarp.io.scene_spec import SceneContext, SceneInfo

__all__ = ["load_scene", "read_source"]


def _read_text(p: Path) -> str:
    return read_input_text(p, "scene file")


def _parse_toml(text: str, label: str) -> dict:
    return parse_toml(text, label, lambda: Context(label, text))


def read_source(path_or_text, base_dir=None):
    """(data dict, text or None, label for messages, base folder of relative paths) of a scene given as a path,
    TOML text or an already parsed dict."""
    if isinstance(path_or_text, dict):
        check_data(path_or_text, "<scene>")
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
    `scene_info` (names -> nodes). Sizes are checked before anything is built (flexwarp.io.budget)."""
    try:
        return _load_scene(path_or_text, base_dir, check)
    except InputError as e:
        if "\n" in str(e):  # a message that embeds a multi-line repr (an array) is put on one line
            raise InputError(one_line(e)) from None
        raise


def _load_scene(path_or_text, base_dir, check):
    data, text, label, base = read_source(path_or_text, base_dir)
    ctx = Context(label, text)
    readers.check_keys(ctx, Where(""), data, TOP_KEYS)
    scene = SCENE.read(ctx, Where("scene"), data.get("scene", {}))
    _precount(ctx, data)
    name = scene.get("name", Path(label).stem if label != "<scene>" else "scene")
    b = SceneBuilder(gravity=scene["gravity"], inertia=scene["inertia"])
    sc = SceneContext(ctx, data, b, SceneInfo(name=name, source=label), base)
    _named_tables(sc)
    for table, read in (("scene", scene_tables.read_urdf), ("body", scene_tables.read_bodies),
                        ("beam", scene_tables.read_beams), ("mass", scene_tables.read_masses),
                        ("joint", scene_tables.read_joints), ("load", scene_tables.read_loads),
                        ("contact", contact_tables.read_contacts),  # contact with the world (issue 13)
                        ("tendon", actuation_tables.read_tendons),  # [[tendon]], [[rest_strain]] (issue 13)
                        ("rest_strain", actuation_tables.read_rest_strains),
                        ("follower_moment", actuation_tables.read_follower_moments),
                        ("initial", scene_tables.read_initial)):
        _guarded(ctx, table, read, *((sc, scene) if table == "scene" else (sc,)))
    record = _guarded(ctx, "record", scene_tables.read_record, sc)
    solver = _guarded(ctx, "solver", scene_tables.read_solver, sc)
    budget.check_steps(solver.t_end, solver.dt, f"{ctx.prefix(Where('solver') / 'dt')}solver.dt")
    if not b.node_pose:
        raise ctx.fail(None, "the scene has no bodies, beams or URDF links: expected at least one [[body]] or [[beam]]")
    check_attached(sc)
    check_grounded(sc)
    b.scene_info = sc.info
    counts = budget.Counts.of_builder(b)
    ctx.wrap(Where(""), budget.check_model, counts, 1, "cpu", f"the scene ({counts.text()})")
    if check:
        check_constraints(b, ctx)
    return b, record, solver


def _guarded(ctx, table, fn, *args):
    """fn(*args), an arithmetic overflow of finite input values refused as an InputError naming the table."""
    try:
        return fn(*args)
    except (ArithmeticError, ValueError) as e:
        if isinstance(e, InputError):
            raise
        raise ctx.fail(Where(table), f"the values give a non-finite result ({type(e).__name__}: {one_line(e)[:80]}); "
                                     "expected values of physical size") from None


def _precount(ctx, data):
    """Nodes and joint constraint rows the tables ask for, refused (flexwarp.io.budget) before anything is built."""
    nodes = rows = 0
    for key, per in (("body", 1), ("beam", None), ("joint", 6)):
        items = data.get(key, [])
        if not isinstance(items, list):
            continue
        for i, it in enumerate(items):
            ne = it.get("elements", 1) if isinstance(it, dict) else 1
            ne = ne if isinstance(ne, int) and not isinstance(ne, bool) and 0 < ne <= 10**9 else 1
            if per == 6:
                rows += 6
            else:
                nodes += per or ne + 1
            try:
                budget.check_counts(budget.Counts(nodes, 0, rows // 6, 0), "the scene")
            except InputError as e:
                raise ctx.fail(Where(key, i), f"{e} (counted up to this table)") from None
