"""Every table and key of a scene file, declared once (name, type, unit, default, bounds, meaning).

The loader (flexwarp.io.scene_loader and the table readers) reads through these declarations, and the field tables
of docs/scene_format.md are generated from them: ``python -m flexwarp.io.scene_schema`` rewrites the blocks
between ``<!-- generated: KEY -->`` and ``<!-- end generated -->`` (``--check`` only reports a stale file; the
test suite fails on one). Field.read validates every declared field it knows, ``direction`` (a non-zero
3-vector) and ``6x6`` (6 diagonal values or a symmetric positive definite 6x6 matrix) included; the table
readers resolve the scene's own types: ``node reference``, ``node or ground``, ``section``, ``material``,
``drive``, ``coordinates`` (a number, or one per joint coordinate, within the field's bounds) and ``frames`` (a
list of node references).
"""
from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

from flexwarp.io import contact_tables
from flexwarp.io.common_fields import T_END
from flexwarp.io.schema import OPTIONAL, REQUIRED, Field, Table
from flexwarp.kernels.codes import DRIVE_LABELS, INERTIA_LABELS, JOINT_LABELS, JOINT_NCOORD, STATUS_TEXT, DriveKind
from flexwarp.solver import SOLVER_FIELDS

MAX_ELEMENTS = 10000
"""Elements per beam: a guard against typos that would allocate gigabytes."""

ROTATION_OR_TRANSLATION = "rad or m"
DAMPING_UNIT = "N m s/rad or N s/m"

# ---- [scene] ----
SCENE = Table("scene", (
    Field("name", "str", doc="label in the summary and plots (default: the file name)"),
    Field("description", "str", doc="free text"),
    Field("gravity", "vec3", "m/s^2", [0.0, 0.0, -9.81], doc="gravitational acceleration"),
    Field("inertia", "choice", "", "lumped", choices=INERTIA_LABELS, doc="beam inertia model (see README)"),
    Field("urdf", "str", doc="URDF file imported first (relative to the scene file), see [URDF](#urdf-import)"),
))

# ---- materials and sections ----
MATERIAL = Table("materials.NAME", (
    Field("E", "float", "Pa", REQUIRED, low=0.0, low_open=True, doc="Young's modulus"),
    Field("nu", "float", "-", REQUIRED, low=-1.0, high=0.5, low_open=True, high_open=True, doc="Poisson's ratio"),
    Field("rho", "float", "kg/m^3", REQUIRED, low=0.0, low_open=True, doc="density"),
    Field("G", "float", "Pa", OPTIONAL, low=0.0, low_open=True, doc="shear modulus (default: E / (2 (1 + nu)))"),
), doc="A material table, inline (`material = { E = 7e10, nu = 0.3, rho = 2700 }`) or named.")

SECTION_KINDS = ("tube", "circle", "rectangle", "user")
SECTION_TYPE = Field("type", "choice", "", REQUIRED, choices=SECTION_KINDS, doc="section kind")
SECTIONS = {
    "tube": Table("sections.NAME", (
        SECTION_TYPE,
        Field("d_outer", "float", "m", REQUIRED, low=0.0, low_open=True, doc="outer diameter"),
        Field("d_inner", "float", "m", REQUIRED, low=0.0, doc="inner diameter, < d_outer"),
    ), doc='`type = "tube"`: hollow circle, Cowper shear coefficient.'),
    "circle": Table("sections.NAME", (
        SECTION_TYPE,
        Field("d", "float", "m", REQUIRED, low=0.0, low_open=True, doc="diameter"),
    ), doc='`type = "circle"`: solid circle.'),
    "rectangle": Table("sections.NAME", (
        SECTION_TYPE,
        Field("width", "float", "m", REQUIRED, low=0.0, low_open=True, doc="along local y"),
        Field("height", "float", "m", REQUIRED, low=0.0, low_open=True, doc="along local z"),
    ), doc='`type = "rectangle"`: solid rectangle, St-Venant torsion.'),
    "user": Table("sections.NAME", (
        SECTION_TYPE,
        Field("stiffness", "6x6", "N, N m^2", REQUIRED, doc="sectional stiffness [axial, shear y, shear z, torsion, "
                                                            "bending y, bending z]"),
        Field("mass", "6x6", "kg/m, kg m", REQUIRED, doc="sectional mass, same order (no material needed)"),
    ), doc='`type = "user"`: sectional matrices given directly.'),
}

# ---- drives (joint.drive, urdf_joints.JOINT.drive) ----
DRIVE_TYPE = Field("type", "choice", "", REQUIRED, choices=DRIVE_LABELS, doc='drive kind ("rest-to-rest" accepted)')
_Q0 = Field("q0", "float", ROTATION_OR_TRANSLATION, 0.0, doc="q(0): the configuration in the file is the one at q0")
_AMPLITUDE = Field("amplitude", "float", ROTATION_OR_TRANSLATION, REQUIRED, doc="travel")
_DURATION = Field("duration", "float", "s", REQUIRED, low=0.0, low_open=True, doc="time T of the motion")
DRIVES = {
    DriveKind.REST_TO_REST: Table("drive", (DRIVE_TYPE, _AMPLITUDE, _DURATION, _Q0),
                                  doc="q0 + amplitude (t/T - sin(2 pi t/T)/(2 pi)) for t < T, then held."),
    DriveKind.CONSTANT_VELOCITY: Table("drive", (
        DRIVE_TYPE, Field("rate", "float", "rad/s or m/s", REQUIRED, doc="dq/dt"), _Q0), doc="q0 + rate t."),
    DriveKind.SINE: Table("drive", (
        DRIVE_TYPE, _AMPLITUDE, Field("rate", "float", "rad/s (angular frequency)", REQUIRED, doc="angular frequency"),
        _Q0, Field("phase", "float", "rad", 0.0, doc="phase at t = 0")), doc="q0 + amplitude sin(rate t + phase)."),
    DriveKind.SPINUP: Table("drive", (
        DRIVE_TYPE, Field("rate", "float", "rad/s or m/s", REQUIRED, doc="final rate"), _DURATION, _Q0),
        doc="Simo-Vu-Quoc spin-up to `rate` in `duration`."),
    DriveKind.TARGET: Table("drive", (DRIVE_TYPE, _Q0), doc="written each step into State.drive_target (API use)."),
}
assert tuple(d.label for d in DRIVES) == DRIVE_LABELS

# ---- bodies, beams, payloads, joints, loads ----
BODY = Table("body", (
    Field("name", "name", "", REQUIRED, doc="unique among bodies, beams and URDF links"),
    Field("mass", "float", "kg", REQUIRED, low=0.0, low_open=True, doc="mass"),
    Field("inertia", "inertia", "kg m^2", REQUIRED, low=0.0, low_open=True,
          doc="about the centre of mass, body frame; positive definite"),
    Field("position", "vec3", "m", [0.0, 0.0, 0.0], doc="centre of mass"),
    Field("rotation", "rotation", "rad", OPTIONAL, doc="body frame to world (default: identity)"),
    Field("free", "bool", "", False, doc="allow a body (and what hangs on it) that no joint ties to ground"),
), doc="A rigid body: one node at its centre of mass.", array=True)

BEAM = Table("beam", (
    Field("name", "name", "", REQUIRED, doc="unique among bodies, beams and URDF links"),
    Field("start", "vec3", "m", OPTIONAL, doc="start point (default: the `start_at` node's position)"),
    Field("end", "vec3", "m", OPTIONAL, doc="end point, not the start (default: the `end_at` node's position)"),
    Field("elements", "int", "-", REQUIRED, low=1, high=MAX_ELEMENTS, doc="number of elements (nodes = elements + 1)"),
    Field("section", "section", "", REQUIRED, doc="a section table or the name of a `[sections.NAME]`"),
    Field("material", "material", "", OPTIONAL, doc="a material name or table (required unless the section is "
                                                    "`user`)"),
    Field("normal", "direction", "-", OPTIONAL, doc="direction of the section's local z, projected normal to the axis "
                                                    "(default: [0, 0, 1])"),
    Field("start_at", "node reference", "", OPTIONAL, doc="attach the start to an existing node: shared if it sits at "
                                                          "the start point with the beam's frame, else welded"),
    Field("end_at", "node reference", "", OPTIONAL, doc="the same for the end"),
    Field("free", "bool", "", False, doc="allow a beam (and what hangs on it) that no joint ties to ground, e.g. one "
                                         "held only by contact"),
), doc="A straight beam of `elements` two-node SE(3) elements; local x runs from `start` to `end`.", array=True)

MASS = Table("mass", (
    Field("name", "str", doc="label only"),
    Field("at", "node reference", "", REQUIRED, doc="node that carries the mass"),
    Field("mass", "float", "kg", REQUIRED, low=0.0, low_open=True, doc="mass"),
    Field("inertia", "inertia", "kg m^2", OPTIONAL, low=0.0, doc="about the payload's centre of mass, node frame "
                                                                 "(default: zero)"),
    Field("offset", "vec3", "m", [0.0, 0.0, 0.0], doc="centre of mass in the node frame"),
), doc="A payload on a node.", array=True)

JOINT = Table("joint", (
    Field("name", "name", "", OPTIONAL, doc="unique (default: `joint<i>`, i its index)"),
    Field("type", "choice", "", REQUIRED, choices=JOINT_LABELS, doc="low pair"),
    Field("parent", "node or ground", "", REQUIRED, doc='a node reference or "ground"'),
    Field("child", "node reference", "", REQUIRED, doc="not the parent"),
    Field("position", "vec3", "m", OPTIONAL, doc="joint frame origin (default: the child node's position)"),
    Field("axis", "direction", "-", [0.0, 0.0, 1.0], doc="revolute/prismatic/screw/cylindrical axis; planar: plane "
                                                         "normal"),
    Field("pitch", "float", "m/rad", 0.0, doc="screw joints only: translation per radian"),
    Field("damping", "coordinates", DAMPING_UNIT, 0.0, low=0.0, doc="viscous damping of passive coordinates"),
    Field("drive", "drive", "", OPTIONAL, doc="prescribed motion: a drive table, or a list of one per coordinate "
                                              "(default: passive)"),
    Field("q_init", "coordinates", ROTATION_OR_TRANSLATION, OPTIONAL,
          doc="a passive coordinate's value at the initial configuration (nothing is moved; default: 0)"),
    Field("qdot_init", "coordinates", "rad/s or m/s", OPTIONAL,
          doc="a passive coordinate's initial rate (default: 0); the nodes on the child's side get the consistent "
              "rigid velocity (a tree of joints; not in a closed loop)"),
    # ---- joint spring-dampers (issue 17) ----
    Field("stiffness", "coordinates", "N m/rad or N/m", 0.0, low=0.0,
          doc="spring k (q - rest) on passive coordinates"),
    Field("rest", "coordinates", ROTATION_OR_TRANSLATION, 0.0, doc="the spring's rest value of each coordinate"),
), doc="A low pair between `parent` and `child`; the joint frame sits at `position` with local z along `axis`.",
    array=True)

LOAD = Table("load", (
    Field("name", "str", doc="label only"),
    Field("at", "node reference", "", REQUIRED, doc="loaded node"),
    Field("force", "vec3", "N", [0.0, 0.0, 0.0], doc="world frame (at least one of force and moment)"),
    Field("moment", "vec3", "N m", [0.0, 0.0, 0.0], doc="world frame"),
), doc="A dead load.", array=True)

# ---- initial velocities, recording, solver ----
INITIAL = Table("initial", (
    Field("omega", "vec3", "rad/s", OPTIONAL, doc="every node gets the velocity of a rigid rotation omega about "
                                                  "`point`"),
    Field("point", "vec3", "m", OPTIONAL, doc="centre of that rotation (default: the origin)"),
    Field("velocity", "tables", "", OPTIONAL, doc="`[[initial.velocity]]` tables, applied after `omega`"),
), doc="Initial velocities (world frame). They are not projected on the constraints: give values consistent with "
       "the joints.")

VELOCITY = Table("initial.velocity", (
    Field("at", "node reference", "", REQUIRED, doc="a node, or a beam name (all its nodes)"),
    Field("linear", "vec3", "m/s", [0.0, 0.0, 0.0], doc="velocity of the node origin"),
    Field("angular", "vec3", "rad/s", [0.0, 0.0, 0.0], doc="angular velocity"),
), array=True)

RECORD = Table("record", (
    Field("frames", "frames", "", OPTIONAL, doc="frames whose position and rotation are recorded (default: every body, "
                                                "every beam's `.end`, every URDF link)"),
    Field("every", "int", "-", 1, low=1, doc="record every N steps (the last step is always recorded)"),
))


def _solver_fields() -> tuple:
    """SolverOptions' own declarations, with the scene's default step and the end time after dt."""
    fields = []
    for f in SOLVER_FIELDS:
        if f.name == "dt":
            fields += [dataclasses.replace(f, default=1e-2, doc=f.doc + " (`--dt` overrides)"),
                       dataclasses.replace(T_END, default=1.0, doc="end time; steps = round(t_end / dt) (`--t-end` "
                                                                   "overrides)")]
        else:
            fields.append(f)
    return tuple(fields)


SOLVER = Table("solver", _solver_fields(), doc="flexwarp.solver.SolverOptions and the end time.")

# ---- URDF ----
FLEXIBLE = Table("flexible.LINK", (
    Field("section", "section", "", REQUIRED, doc="as for `[[beam]]`"),
    Field("material", "material", "", OPTIONAL, doc="as for `[[beam]]`"),
    Field("elements", "int", "-", REQUIRED, low=1, high=MAX_ELEMENTS, doc="number of elements"),
    Field("end", "vec3", "m", OPTIONAL, doc="end point in the link frame; required when the link has no or several "
                                            "child joints (a terminal link with an off-origin COM defaults to twice "
                                            "its COM offset)"),
    Field("normal", "direction", "-", OPTIONAL, doc="section local z (default: the link's z axis)"),
), doc="A URDF link made a flexible beam from its parent joint's origin to its child joint's origin.")

URDF_JOINT = Table("urdf_joints.JOINT", (
    Field("drive", "drive", "", OPTIONAL, doc="as for `[[joint]]`"),
    Field("damping", "float", DAMPING_UNIT, OPTIONAL, low=0.0, doc="overrides `<dynamics damping>`"),
    Field("q_init", "coordinates", ROTATION_OR_TRANSLATION, OPTIONAL, doc="as for `[[joint]]`"),
), doc="Additions to a URDF joint.")

TOP_KEYS = ("scene", "sections", "materials", "body", "beam", "mass", "joint", "load", "initial", "record", "solver",
            "flexible", "urdf_joints")
"""Top-level keys of a scene file, in the order of the docs."""
TOP_KEYS += contact_tables.TOP_KEYS  # contact with the world (issue 13)

# ---- generated documentation ----
DOC_TABLES = {
    "scene": SCENE, "material": MATERIAL, "body": BODY, "beam": BEAM, "mass": MASS, "joint": JOINT, "load": LOAD,
    "initial": INITIAL, "velocity": VELOCITY, "record": RECORD, "solver": SOLVER, "flexible": FLEXIBLE,
    "urdf_joint": URDF_JOINT,
    **{f"section.{k}": t for k, t in SECTIONS.items()},
    **{f"drive.{k.label}": t for k, t in DRIVES.items()},
}
"""Marker key in docs/scene_format.md -> the table generated there."""
DOC_TABLES.update(contact_tables.DOC_TABLES)  # contact with the world (issue 13)

# ---- actuation (issue 13): [[tendon]], [[rest_strain]], [[follower_moment]], read by io.actuation_tables ----
TENDON = Table("tendon", (
    Field("name", "name", "", OPTIONAL, doc="unique among tendons (default: `tendon<i>`, i its index)"),
    Field("beam", "name", "", REQUIRED, doc="the `[[beam]]` the tendon runs along, from its start node"),
    Field("offset", "2 numbers", "m", OPTIONAL, doc="eyelet (y, z) in every node's section frame: a straight route"),
    Field("offsets", "list of 2 numbers", "m", OPTIONAL, doc="one eyelet (y, z) per node of the run (start to `end`)"),
    Field("helix", "table", "", OPTIONAL, doc="a helical route `{ radius, turns, phase }` (see below)"),
    Field("end", "node reference", "", OPTIONAL, doc="termination: a node of the same beam after its start "
                                                     "(default: the beam's end)"),
    Field("tension", "float", "N", 0.0, low=0.0, doc="initial tension (State.tendon_tension; a tendon cannot push)"),
), doc="A frictionless tendon through eyelets fixed in the sections of a beam's nodes, from the beam's start (where "
       "its actuator sits) to `end`; exactly one of `offset`, `offsets` and `helix`. Every eyelet must lie inside "
       "the section (circle, tube, rectangle). Formulation Sec. 11.", array=True)

TENDON_HELIX = Table("tendon.helix", (
    Field("radius", "float", "m", REQUIRED, low=0.0, doc="distance of the eyelets from the beam axis"),
    Field("turns", "float", "-", REQUIRED, doc="turns about the axis from start to `end` (sign: sense)"),
    Field("phase", "float", "rad", 0.0, doc="angle from local y toward local z at the start"),
), doc="Eyelets at radius (cos phi, sin phi), phi = phase + 2 pi turns s / S (s: arc length from the start).")

REST_STRAIN = Table("rest_strain", (
    Field("name", "name", "", OPTIONAL, doc="unique (default: `rest_strain<i>`)"),
    Field("beam", "name", "", REQUIRED, doc="the `[[beam]]` whose elements are actuated"),
    Field("components", "list of strings", "", ["kappa_y", "kappa_z"],
          doc='strain components among "gamma_x", "gamma_y", "gamma_z" (axial, shear), "kappa_x" (torsion), '
              '"kappa_y", "kappa_z" (curvatures), or "all"'),
    Field("elements", "list of integers", "-", OPTIONAL, doc="element numbers along the beam (default: all)"),
    Field("per_element", "bool", "", False, doc="one input per element and component (default: one per component, "
                                                "shared)"),
    Field("initial", "coordinates", "- or 1/m", 0.0, doc="initial inputs (State.strain_input): one number for all, "
                                                         "or one per input"),
), doc="Rest-strain (curvature) actuation: inputs u added to the reference strain of the elements, eps_ref = eps0 + u "
       "(formulation Sec. 11.3); set per instance and per step through State.strain_input.", array=True)

FOLLOWER_MOMENT = Table("follower_moment", (
    Field("name", "name", "", OPTIONAL, doc="unique (default: `follower_moment<i>`)"),
    Field("beam", "name", "", REQUIRED, doc="the `[[beam]]` whose elements are loaded"),
    Field("components", "list of strings", "", ["m_y", "m_z"],
          doc='moment components among "m_x" (torsion), "m_y", "m_z" (bending), or "all"'),
    Field("elements", "list of integers", "-", OPTIONAL, doc="element numbers along the beam (default: all)"),
    Field("per_element", "bool", "", False, doc="one input per element and component (default: one per component, "
                                                "shared)"),
    Field("initial", "coordinates", "N m/m", 0.0, doc="initial inputs (State.moment_input): one number for all, or "
                                                      "one per input"),
), doc="Distributed follower moments per length, fixed in the section frames of the elements and lumped onto their "
       "nodes (formulation Sec. 11.4); set per instance and per step through State.moment_input.", array=True)

TOP_KEYS = TOP_KEYS + ("tendon", "rest_strain", "follower_moment")
DOC_TABLES.update({"tendon": TENDON, "tendon.helix": TENDON_HELIX, "rest_strain": REST_STRAIN,
                   "follower_moment": FOLLOWER_MOMENT})

DOC_PATH = Path(__file__).resolve().parents[2] / "docs" / "scene_format.md"
_BLOCK = re.compile(r"(<!-- generated: ([\w.]+) -->\n)(.*?)(<!-- end generated -->)", re.S)


def table_markdown(key: str) -> str:
    """The generated Markdown of one table (section kinds and drive kinds are titled by their type)."""
    text = DOC_TABLES[key].markdown()
    kind, _, sub = key.partition(".")
    if kind in ("section", "drive"):
        head = text.split("\n", 1)[0]
        text = text.replace(head, f'#### `{kind} = {{ type = "{sub}", ... }}`', 1)
    return text


def _joint_coordinates() -> str:
    rows = [f"| `{t.label}` | {n} |" for t, n in JOINT_NCOORD.items()]
    return "\n".join(["| `type` | coordinates |", "|---|---|", *rows]) + "\n"


def _status_codes() -> str:
    return "Status codes: " + ", ".join(f"{int(s)} {text}" for s, text in STATUS_TEXT.items()) + ".\n"


DOC_SNIPPETS = {"joint.coordinates": _joint_coordinates, "status": _status_codes}
"""Marker key -> generated Markdown besides the tables (from flexwarp.kernels.codes)."""


def generated(key: str) -> str:
    if key in DOC_SNIPPETS:
        return DOC_SNIPPETS[key]()
    if key in DOC_TABLES:
        return table_markdown(key)
    raise KeyError(f"docs marker names nothing generated: {key!r} (known: {', '.join([*DOC_TABLES, *DOC_SNIPPETS])})")


def format_markdown(text: str) -> str:
    """`text` (docs/scene_format.md) with every generated block rewritten from the declarations."""
    return _BLOCK.sub(lambda m: m.group(1) + generated(m.group(2)) + "\n" + m.group(4), text)


def main(argv=None) -> int:
    """`python -m flexwarp.io.scene_schema [--check] [PATH]`: rewrites docs/scene_format.md (or PATH)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    check = "--check" in argv
    paths = [a for a in argv if a != "--check"]
    path = Path(paths[0]) if paths else DOC_PATH
    old = path.read_text(encoding="utf-8")
    new = format_markdown(old)
    if check:
        print(f"{path}: {'up to date' if new == old else 'stale (python -m flexwarp.io.scene_schema rewrites it)'}")
        return 0 if new == old else 1
    if new != old:
        from flexwarp.io.atomic import write_text

        write_text(path, new)
    print(f"{path}: {'rewritten' if new != old else 'up to date'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
