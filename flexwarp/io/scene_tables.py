"""The reader of each scene-file table: [scene] URDF import with [flexible.LINK] and [urdf_joints.JOINT],
[[body]], [[beam]], [[mass]], [[joint]], [[load]], [initial], [record] and [solver]. Each reads its declared
fields (flexwarp.io.scene_schema) and adds to the builder of a SceneContext."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from flexwarp import se3np
from flexwarp.builder import beam_frame
from flexwarp.errors import InputError
from flexwarp.io import readers
from flexwarp.io import scene_schema as schema
from flexwarp.io.drive_tables import parse_drive, read_declared_coordinates
from flexwarp.io.locate import Where
from flexwarp.io.scene_spec import RecordSpec, SolverSpec
from flexwarp.io.section_tables import parse_section_material
from flexwarp.kernels.codes import JointType
from flexwarp.solver import SolverOptions


# ---- URDF: [scene] urdf, [flexible.LINK], [urdf_joints.JOINT] ----
def _flexible_links(sc, flexible) -> dict:
    flex = {}
    for link, spec in flexible.items():
        w = Where(f"flexible.{link}")
        f = schema.FLEXIBLE.read(sc.ctx, w, spec)
        sec, mat = parse_section_material(sc.ctx, w, spec, sc.sections, sc.materials)
        flex[link] = dict(section=sec, material=mat, elements=f["elements"])
        for key in ("end", "normal"):
            if key in f:
                flex[link][key] = f[key]
    return flex


def _urdf_joint_options(sc, urdf_joints):
    """drives and q_init as (Where, raw value) pairs, parsed by load_urdf once it knows the coordinates."""
    drives, damping, q_init = {}, {}, {}
    for jn, spec in urdf_joints.items():
        w = Where(f"urdf_joints.{jn}")
        f = schema.URDF_JOINT.read(sc.ctx, w, spec)
        if "drive" in f:
            drives[jn] = (w / "drive", f["drive"])
        if "damping" in f:
            damping[jn] = f["damping"]
        if "q_init" in f:
            q_init[jn] = (w / "q_init", f["q_init"])
    return drives, damping, q_init


def read_urdf(sc, scene_fields):
    """Imports [scene] urdf first (its links become names, its joints keep theirs)."""
    from flexwarp.io.urdf import load_urdf

    ctx = sc.ctx
    flexible = readers.read_table(ctx, Where("flexible"), sc.data.get("flexible", {}))
    urdf_joints = readers.read_table(ctx, Where("urdf_joints"), sc.data.get("urdf_joints", {}))
    if "urdf" not in scene_fields:
        if flexible or urdf_joints:
            which = "flexible" if flexible else "urdf_joints"
            raise ctx.fail(Where(which), "needs scene.urdf (the URDF file whose links/joints it names)")
        return
    upath = scene_fields["urdf"]
    upath = Path(upath) if os.path.isabs(upath) else sc.base_dir / upath
    flex = _flexible_links(sc, flexible)
    drives, damping, q_init = _urdf_joint_options(sc, urdf_joints)
    try:
        _, uinfo = load_urdf(upath, flexible=flex, builder=sc.b, drives=drives, damping=damping, q_init=q_init,
                             ctx=ctx)
    except InputError as e:
        if str(e).startswith(ctx.label + ":"):
            raise
        raise InputError(f"{ctx.prefix(Where('scene') / 'urdf')}scene.urdf: {e}") from None
    for nm, ref in uinfo["refs"].items():
        sc.define(Where("scene") / "urdf", nm, ref)
    sc.info.joint_where.extend(f"URDF joint {jn!r}" for jn in uinfo["joint_names"])
    sc.attached.update(uinfo["attached"])


# ---- [[body]] ----
def read_bodies(sc):
    for i, it in enumerate(readers.read_array_of_tables(sc.ctx, sc.data, "body")):
        w = Where("body", i)
        f = schema.BODY.read(sc.ctx, w, it)
        node = sc.ctx.wrap(w, sc.b.add_body, f["mass"], f["inertia"], f["position"], f.get("rotation", np.eye(3)),
                           name=f["name"])
        sc.define(w, f["name"], ("body", node))
        if f["free"]:
            sc.free_nodes.add(node)


# ---- [[beam]] ----
def _beam_end_points(sc, w, it, f):
    """((start point, start_at node or None), (end point, end_at node or None)) of a beam table."""
    ends = {}
    for end in ("start", "end"):
        at = sc.node(w / f"{end}_at", it[f"{end}_at"]) if f"{end}_at" in it else None
        if end in f:
            p = f[end]
        elif at is not None:
            p = sc.b.node_pose[at][:3, 3].copy()
        else:
            raise sc.ctx.fail(w, f"missing required key {end!r} (a point [m]) or {end}_at (a node name)")
        ends[end] = (p, at)
    (p0, a0), (p1, a1) = ends["start"], ends["end"]
    if np.linalg.norm(p1 - p0) <= 1e-12 * max(1.0, np.linalg.norm(p0)):
        raise sc.ctx.expected(w / "end", f"a point different from start {p0.tolist()} (the beam length must be > 0) "
                                         "[m]", p1.tolist())
    if a0 is not None and a0 == a1:
        raise sc.ctx.expected(w / "end_at", "a node other than start_at", it.get("end_at"))
    return ends["start"], ends["end"]


def _shares_frame(b, at, pose) -> bool:
    """Whether node `at` sits at `pose` with the same frame (the beam then starts or ends on it)."""
    if at is None:
        return False
    h = b.node_pose[at]
    return np.linalg.norm(h[:3, 3] - pose[:3, 3]) < 1e-12 * max(1.0, np.linalg.norm(pose[:3, 3])) and \
        np.abs(h[:3, :3] - pose[:3, :3]).max() < 1e-9


def _read_beam(sc, i, it):
    ctx, b, w = sc.ctx, sc.b, Where("beam", i)
    f = schema.BEAM.read(ctx, w, it)
    name = f["name"]
    if name in sc.refs:
        raise ctx.fail(w / "name", f"duplicate name {name!r} (already used by {sc.owner_where.get(name)}); "
                                   "names must be unique")
    ne = f["elements"]
    sec, mat = parse_section_material(ctx, w, it, sc.sections, sc.materials)
    (p0, a0), (p1, a1) = _beam_end_points(sc, w, it, f)
    rot = ctx.wrap(w / "normal", beam_frame, p1 - p0, f.get("normal"))
    poses = [se3np.make(rot, p0 + (p1 - p0) * k / ne) for k in range(ne + 1)]
    s_node = a0 if _shares_frame(b, a0, poses[0]) else None
    e_node = a1 if _shares_frame(b, a1, poses[-1]) else None
    if ne == 1 and s_node is not None and e_node is not None and any(
            set(e.nodes) == {s_node, e_node} for e in b.elements):
        raise ctx.fail(w, "duplicates an existing beam element between the same two nodes")
    beam = ctx.wrap(w, b.add_beam_from_poses, poses, sec, mat, s_node, e_node, name)
    sc.define(w, name, ("beam", beam))
    sc.attached.update(beam.nodes)
    if f["free"]:
        sc.free_nodes.add(beam.first)
    for end, at, own, node in (("start", a0, s_node, beam.first), ("end", a1, e_node, beam.last)):
        if at is not None and own is None:  # weld the beam end to the named node
            ctx.wrap(w / f"{end}_at", b.add_joint, "rigid", at, node,
                     frame=se3np.make(np.eye(3), b.node_pose[node][:3, 3]), name=f"{name}.{end}_weld")
            sc.info.joint_where.append(f"{w}.{end}_at (weld to {it[f'{end}_at']!r})")
            sc.attached.update([at, node])


def read_beams(sc):
    for i, it in enumerate(readers.read_array_of_tables(sc.ctx, sc.data, "beam")):
        _read_beam(sc, i, it)


# ---- [[mass]] ----
def read_masses(sc):
    for i, it in enumerate(readers.read_array_of_tables(sc.ctx, sc.data, "mass")):
        w = Where("mass", i)
        f = schema.MASS.read(sc.ctx, w, it)
        node = sc.node(w / "at", f["at"])
        sc.ctx.wrap(w, sc.b.add_mass, node, f["mass"], f.get("inertia"), f["offset"])


# ---- [[joint]] ----
def _joint_coordinates(sc, w, it, f, kind, k):
    """(damping, drive, q_init, qdot_init) of a joint table with k coordinates."""
    ctx = sc.ctx
    if kind == "rigid":
        for key in ("damping", "q_init", "qdot_init", "drive", "stiffness", "rest"):
            if key in it:
                raise ctx.expected(w / key, f"no {key}: a rigid joint has no coordinate", it[key])
    coords = {}
    for key in ("damping", "q_init", "qdot_init"):
        if key in it:
            coords[key] = read_declared_coordinates(ctx, w / key, it[key], k, schema.JOINT[key])
    drive = parse_drive(ctx, w / "drive", it["drive"], k, kind) if "drive" in it else None
    if drive is not None and "q_init" in it:
        raise ctx.expected(w / "q_init", "no q_init on a driven joint (use drive.q0)", it["q_init"])
    qdot = coords.get("qdot_init")
    if drive is not None and qdot is not None:
        raise ctx.expected(w / "qdot_init", "no qdot_init on a driven joint (the drive sets it)", it["qdot_init"])
    damping = coords.get("damping", 0.0)
    if isinstance(damping, np.ndarray) and k > 0 and np.all(damping == damping[0]):
        damping = float(damping[0])
    elif isinstance(damping, np.ndarray) and k == 0:
        damping = 0.0
    return damping, drive, coords.get("q_init"), qdot


def _joint_springs(sc, w, it, joint, k):
    """stiffness and rest of a passive joint's coordinates (issue 17: joint spring-dampers)."""
    for key, arr in (("stiffness", joint.stiffness), ("rest", joint.rest)):
        if key not in it:
            continue
        if "drive" in it:
            raise sc.ctx.expected(w / key, f"no {key} on a driven joint (only passive coordinates have springs)",
                                  it[key])
        arr[:k] = read_declared_coordinates(sc.ctx, w / key, it[key], k, schema.JOINT[key])


def _read_joint(sc, i, it, joint_names):
    ctx, b, w = sc.ctx, sc.b, Where("joint", i)
    f = schema.JOINT.read(ctx, w, it)
    kind = f["type"]
    k = JointType.from_label(kind).ncoord
    name = f.get("name", f"joint{i}")
    if name in joint_names:
        raise ctx.fail(w / "name", f"duplicate joint name {name!r}")
    joint_names.add(name)
    parent = sc.node(w / "parent", f["parent"], allow_ground=True)
    child = sc.node(w / "child", f["child"])
    if parent == child:
        raise ctx.expected(w / "child", f"a node other than the parent {it['parent']!r}", it["child"])
    pos = f["position"] if "position" in f else b.node_pose[child][:3, 3].copy()
    if "pitch" in it and kind != "screw":
        raise ctx.expected(w / "pitch", "no pitch: only a screw joint has one", it["pitch"])
    damping, drive, q_init, qdot = _joint_coordinates(sc, w, it, f, kind, k)
    jid = ctx.wrap(w, b.add_joint, kind, parent, child, position=pos, axis=f["axis"], pitch=f["pitch"], drive=drive,
                   damping=damping, q_init=q_init, name=name)
    if not np.isscalar(damping):  # per-coordinate damping
        b.joints[jid].damping[:k] = damping
    if qdot is not None:
        b.joints[jid].qd0[:k] = qdot
    _joint_springs(sc, w, it, b.joints[jid], k)
    sc.info.joint_where.append(f"{w} {name!r}")
    sc.attached.update([child] + ([parent] if parent is not None else []))


def read_joints(sc):
    joint_names = {j.name for j in sc.b.joints}
    for i, it in enumerate(readers.read_array_of_tables(sc.ctx, sc.data, "joint")):
        _read_joint(sc, i, it, joint_names)


# ---- [[load]] ----
def read_loads(sc):
    for i, it in enumerate(readers.read_array_of_tables(sc.ctx, sc.data, "load")):
        w = Where("load", i)
        f = schema.LOAD.read(sc.ctx, w, it)
        node = sc.node(w / "at", f["at"])
        if "force" not in it and "moment" not in it:
            raise sc.ctx.fail(w, "missing 'force' [N] or 'moment' [N m]")
        sc.ctx.wrap(w, sc.b.add_load, node, f["force"], f["moment"])


# ---- [initial] and [[initial.velocity]] ----
def read_initial(sc):
    ctx, b, wi = sc.ctx, sc.b, Where("initial")
    f = schema.INITIAL.read(ctx, wi, sc.data.get("initial", {}))
    if "omega" in f or "point" in f:
        b.set_rotation_about(f.get("omega", np.zeros(3)), f.get("point", np.zeros(3)))
    vel = f.get("velocity", [])
    if not isinstance(vel, list):
        raise ctx.expected(wi / "velocity", "an array of tables [[initial.velocity]]", vel)
    for i, it in enumerate(vel):
        w = Where("initial.velocity", i)
        v = schema.VELOCITY.read(ctx, w, it)
        target = sc.node(w / "at", v["at"], allow_beam=True)
        for n in (target.nodes if hasattr(target, "nodes") else [target]):
            r = b.node_pose[n][:3, :3]
            b.set_velocity(n, np.concatenate([r.T @ v["linear"], r.T @ v["angular"]]))


# ---- [record] ----
def _default_frames(sc):
    """Every body and URDF link node, every beam's end (or the first node of a scene without either)."""
    frames, nodes = [], []
    for nm, r in sc.refs.items():
        if r[0] in ("body", "node"):
            frames.append(nm)
            nodes.append(r[1])
        elif r[0] == "beam":
            frames.append(f"{nm}.end")
            nodes.append(r[1].last)
    if not frames and sc.b.node_pose:
        frames, nodes = [sc.b.node_names[0]], [0]
    return frames, nodes


def read_record(sc) -> RecordSpec:
    wr = Where("record")
    f = schema.RECORD.read(sc.ctx, wr, sc.data.get("record", {}))
    if "frames" not in f:
        frames, nodes = _default_frames(sc)
        return RecordSpec(frames, nodes, f["every"])
    fr = f["frames"]
    if not (isinstance(fr, list) and fr):
        raise sc.ctx.expected(wr / "frames", "a non-empty list of frame names", fr)
    nodes = [sc.node(wr / "frames" / i, x) for i, x in enumerate(fr)]
    return RecordSpec(list(fr), nodes, f["every"])


# ---- [solver] ----
def read_solver(sc) -> SolverSpec:
    f = schema.SOLVER.read(sc.ctx, Where("solver"), sc.data.get("solver", {}))
    t_end = f.pop("t_end")
    return SolverSpec(sc.ctx.wrap(Where("solver"), SolverOptions, **f), t_end)
