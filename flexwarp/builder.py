"""Scene builder: bodies, beams, joints and drives of one instance -> finalize -> batched Model, State.

Follows newton's builder -> finalize -> step. A heterogeneous batch is built from several builders with
the same topology (`finalize_batch`); parameters identical across instances are stored once (`*` = 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexwarp import actuation, contact, se3np
from flexwarp.drive_law import drive_law
from flexwarp.errors import InputError
from flexwarp.finalize import finalize_batch, make_state  # noqa: F401 (re-exported: flexwarp.builder.make_state)
from flexwarp.joint_rates import consistent_velocities
from flexwarp.kernels.codes import DRIVE_LABELS, INERTIA_LABELS, JOINT_LABELS, DriveKind, JointType
from flexwarp.sections import Material, Section


# joint axes A (columns in [U; W] order, joint axis = local z of the joint frame), formulation Sec. 4.1
def joint_axes(kind: str, pitch: float = 0.0) -> np.ndarray:
    cols = {
        "rigid": [],
        "revolute": [[0, 0, 0, 0, 0, 1]],
        "prismatic": [[0, 0, 1, 0, 0, 0]],
        "screw": [[0, 0, pitch, 0, 0, 1]],
        "cylindrical": [[0, 0, 1, 0, 0, 0], [0, 0, 0, 0, 0, 1]],
        "planar": [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1]],
        "spherical": [[0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 1]],
    }[kind]
    a = np.zeros((6, 3))
    for c, col in enumerate(cols):
        a[:, c] = col
    return a


@dataclass
class Drive:
    """Prescribed joint motion q(t) per coordinate (formulation Sec. 4.4; the law is flexwarp.drive_law). kind (a
    DriveKind or its label): rest_to_rest (q0 + amp (t/T - sin(2 pi t/T)/2 pi), held after T), constant_velocity
    (q0 + rate t), sine (q0 + amp sin(rate t + phase)), spinup (Simo-Vu-Quoc, amp = final rate, duration = T_s),
    target (q, qdot, qddot written each step into State.drive_target, starting at q0). `kind` is kept as the
    label; `code` is the DriveKind."""

    kind: str
    q0: float = 0.0
    amplitude: float = 0.0
    duration: float = 1.0
    phase: float = 0.0

    def __post_init__(self):
        if isinstance(self.kind, DriveKind):
            self.kind = self.kind.label
        if self.kind not in DRIVE_LABELS:
            raise InputError(f"drive.kind must be one of {list(DRIVE_LABELS)}, got {self.kind!r}")
        for name in ("q0", "amplitude", "duration", "phase"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v)):
                raise InputError(f"drive.{name} must be a finite number, got {v!r}")
        if self.code in (DriveKind.REST_TO_REST, DriveKind.SPINUP) and self.duration <= 0:
            raise InputError(f"drive.duration must be > 0 for kind {self.kind!r}, got {self.duration!r}")

    @staticmethod
    def rest_to_rest(amplitude, duration, q0=0.0):
        return Drive(DriveKind.REST_TO_REST, q0, amplitude, duration)

    @staticmethod
    def constant_velocity(rate, q0=0.0):
        return Drive(DriveKind.CONSTANT_VELOCITY, q0, 0.0, rate)

    @staticmethod
    def sine(amplitude, rate, phase=0.0, q0=0.0):
        return Drive(DriveKind.SINE, q0, amplitude, rate, phase)

    @staticmethod
    def spinup(final_rate, duration, q0=0.0):
        return Drive(DriveKind.SPINUP, q0, final_rate, duration)

    @staticmethod
    def target(q0=0.0):
        return Drive(DriveKind.TARGET, q0)

    @property
    def code(self) -> DriveKind:
        return DriveKind.from_label(self.kind)

    def params(self):
        """(q0, amplitude, duration or rate, phase), as stored in Model.drive_params."""
        return np.array([self.q0, self.amplitude, self.duration, self.phase])

    def initial(self):
        """q, qdot at t = 0 from flexwarp.drive_law (a target drive starts at rest at q0)."""
        q, qd, _ = drive_law(self.code, self.params(), 0.0, target=(self.q0, 0.0, 0.0))
        return float(q), float(qd)


@dataclass
class ElementRecord:
    """One two-node beam element of a builder (formulation Sec. 2)."""

    nodes: tuple  # (node A, node B)
    length: float  # undeformed length L [m]
    d0: np.ndarray  # reference relative configuration log(H_A0^-1 H_B0) [m, rad], (6,)
    stiffness: np.ndarray  # sectional stiffness K [N, N m^2], (6, 6)
    mass: np.ndarray  # sectional mass M_cs [kg/m, kg m], (6, 6)


@dataclass
class JointRecord:
    """One low pair of a builder (formulation Sec. 4)."""

    type: JointType
    parent: int  # node index, -1 = ground
    child: int
    axes: np.ndarray  # A, (6, 3), first `ncoord` columns used
    ca: np.ndarray  # joint frame on the parent C_A, (4, 4)
    cb: np.ndarray  # joint frame on the child C_B, (4, 4)
    damping: np.ndarray  # viscous damping per coordinate [N m s/rad or N s/m], (3,)
    drive: DriveKind
    drive_params: np.ndarray  # (q0, amplitude, duration or rate, phase) per coordinate, (3, 4)
    q0: np.ndarray  # initial coordinates [rad or m], (3,)
    qd0: np.ndarray  # initial rates [rad/s or m/s], (3,)
    name: str
    # ---- joint spring-dampers (issue 17) ----
    stiffness: np.ndarray = field(default_factory=lambda: np.zeros(3))  # k per coordinate [N m/rad or N/m], (3,)
    rest: np.ndarray = field(default_factory=lambda: np.zeros(3))  # spring rest value q0 [rad or m], (3,)

    @property
    def ncoord(self) -> int:
        return self.type.ncoord

    @property
    def kind(self) -> str:
        """Type name ("revolute", ...)."""
        return self.type.label


@dataclass
class Beam:
    """Handle of a beam added to a builder: node and element indices along the beam."""

    nodes: list
    elements: list
    name: str
    section: Section | None = None  # its section (tendon eyelets are checked against it; contact radius)

    @property
    def first(self):
        return self.nodes[0]

    @property
    def last(self):
        return self.nodes[-1]


def _vec(field_name, value, n=3):
    try:
        raw = np.asarray(value)
        a = raw.astype(np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{field_name} must be {n} numbers, got {value!r}") from None
    if raw.dtype.kind not in "iuf" or raw.ndim > 1:  # no bools, strings or nested lists taken as numbers
        raise InputError(f"{field_name} must be {n} numbers, got {value!r}")
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise InputError(f"{field_name} must be {n} finite numbers, got {value!r}")
    return a


def frame_from_axis(axis, position, ref=None) -> np.ndarray:
    """4x4 frame at position with local z along axis (x chosen from ref, default world x or y)."""
    z = _vec("joint.axis", axis)
    nz = np.linalg.norm(z)
    if nz < 1e-12:
        raise InputError(f"joint.axis must be a non-zero vector, got {list(axis)}")
    z = z / nz
    r = np.array([1.0, 0, 0]) if ref is None else np.asarray(ref, float)
    if abs(np.dot(r, z)) > 0.9:
        r = np.array([0.0, 1, 0])
    x = r - np.dot(r, z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return se3np.make(np.column_stack([x, y, z]), _vec("joint.position", position))


def beam_frame(direction, normal=None) -> np.ndarray:
    """Rotation with local x along direction and local z as close as possible to `normal` (default world z)."""
    x = direction / np.linalg.norm(direction)
    n = np.array([0.0, 0, 1]) if normal is None else _vec("beam.normal", normal)
    if abs(np.dot(n, x)) > 0.99 * np.linalg.norm(n):
        n = np.array([0.0, 1, 0]) if abs(x[1]) < 0.9 else np.array([1.0, 0, 0])
    z = n - np.dot(n, x) * x
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


class SceneBuilder:
    """Builds one manipulator instance.

    Args:
      gravity: gravitational acceleration in the inertial frame [m/s^2].
      inertia: beam inertia, "lumped" (default: node masses (L_e/2) M_cs, exact nodal gyroscopic terms) or
        "consistent" (configuration-dependent M(d), Sonneville et al. 2014; formulation Sec. 2.4).
    """

    def __init__(self, gravity=(0.0, 0.0, -9.81), inertia: str = "lumped"):
        if inertia not in INERTIA_LABELS:
            raise InputError(f"inertia must be one of {INERTIA_LABELS}, got {inertia!r}")
        self.gravity = _vec("gravity", gravity)
        self.inertia = inertia
        self.node_pose: list[np.ndarray] = []
        self.node_vel: list[np.ndarray] = []
        self.node_mass: list[np.ndarray] = []
        self.node_load: list[np.ndarray] = []
        self.node_names: list[str] = []
        self.elements: list[ElementRecord] = []
        self.joints: list[JointRecord] = []
        self.tendons: list = []  # actuation.TendonRecord
        self.rest_strains: list = []  # actuation.RestStrainRecord
        self.obstacles: list = []  # contact (issue 13): flexwarp.contact.ObstacleRecord
        self.contacts: list = []  # flexwarp.contact.ContactRecord
        self.follower_moments: list = []  # actuation.RestStrainRecord (moment components)

    # ---- nodes and bodies ----
    def add_node(self, pose=None, name=None) -> int:
        h = np.eye(4) if pose is None else np.asarray(pose, dtype=np.float64)
        rigid = h.shape == (4, 4) and np.all(np.isfinite(h))
        rigid = rigid and np.allclose(h[:3, :3] @ h[:3, :3].T, np.eye(3), atol=1e-9)
        if not rigid:
            raise InputError(f"node pose must be a finite 4x4 rigid transform, got {pose!r}")
        self.node_pose.append(h.copy())
        self.node_vel.append(np.zeros(6))
        self.node_mass.append(np.zeros((6, 6)))
        self.node_load.append(np.zeros(6))
        self.node_names.append(name or f"node{len(self.node_pose) - 1}")
        return len(self.node_pose) - 1

    def add_body(self, mass, inertia, position=(0, 0, 0), rotation=None, name=None) -> int:
        """Rigid body as one node at its centre of mass. inertia: 3x3 (or 3 principal values) about the COM,
        body frame [kg m^2]; rotation: 3x3 body-to-inertial rotation."""
        rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
        node = self.add_node(se3np.make(rot, _vec("body.position", position)), name)
        self.add_mass(node, mass, inertia)
        return node

    def add_mass(self, node, mass, inertia=None, offset=(0.0, 0.0, 0.0)):
        """Adds a rigid mass to a node: COM at `offset` in the node frame [m], inertia about its COM [kg m^2]."""
        self._check_node("mass.node", node)
        m = float(mass)
        if not (math.isfinite(m) and m > 0):
            raise InputError(f"mass.mass must be a positive finite number, got {mass!r}")
        j = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=np.float64)
        if j.shape == (3,):
            j = np.diag(j)
        if j.shape != (3, 3) or not np.all(np.isfinite(j)) or np.any(np.linalg.eigvalsh(0.5 * (j + j.T)) < 0):
            raise InputError(f"mass.inertia must be a positive semi-definite 3x3 matrix or 3 values, got {inertia!r}")
        c = se3np.skew(_vec("mass.offset", offset))
        m6 = np.zeros((6, 6))
        m6[:3, :3] = m * np.eye(3)
        m6[:3, 3:] = -m * c
        m6[3:, :3] = m * c
        m6[3:, 3:] = j - m * c @ c
        self.node_mass[node] += m6

    def add_load(self, node, force=(0, 0, 0), moment=(0, 0, 0)):
        """Dead load at a node in the inertial frame [N, N m], scaled by State.load_factor."""
        self._check_node("load.node", node)
        self.node_load[node] += np.concatenate([_vec("load.force", force), _vec("load.moment", moment)])

    def set_velocity(self, node, twist):
        """Body-frame twist [u; w] of a node [m/s, rad/s]."""
        self._check_node("velocity.node", node)
        self.node_vel[node] = _vec("velocity", twist, 6)

    def set_rotation_about(self, omega, point=(0, 0, 0), nodes=None):
        """Gives nodes the velocity of a rigid rotation omega [rad/s] (inertial) about `point`."""
        w = _vec("omega", omega)
        p0 = _vec("point", point)
        for i in range(len(self.node_pose)) if nodes is None else nodes:
            r, p = self.node_pose[i][:3, :3], self.node_pose[i][:3, 3]
            self.node_vel[i] = np.concatenate([r.T @ np.cross(w, p - p0), r.T @ w])

    # ---- beams ----
    def add_beam(self, start, end, elements, section: Section, material: Material | None, normal=None,
                 start_node=None, end_node=None, name=None) -> Beam:
        """Straight beam of `elements` two-node SE(3) elements from start to end [m]. start_node/end_node reuse
        existing nodes (their frames must have local x along the beam)."""
        p0 = _vec("beam.start", start)
        p1 = _vec("beam.end", end)
        if not (isinstance(elements, (int, np.integer)) and elements >= 1):
            raise InputError(f"beam.elements must be an integer >= 1, got {elements!r}")
        length = np.linalg.norm(p1 - p0)
        if length <= 0:
            raise InputError(f"beam length must be > 0 (start {list(p0)} == end {list(p1)})")
        rot = beam_frame(p1 - p0, normal)
        poses = [se3np.make(rot, p0 + (p1 - p0) * k / elements) for k in range(elements + 1)]
        return self.add_beam_from_poses(poses, section, material, start_node, end_node, name)

    def add_beam_from_poses(self, poses, section: Section, material: Material | None, start_node=None,
                            end_node=None, name=None) -> Beam:
        """Beam through given node frames (curved reference allowed); element reference d0 = log(H_A^-1 H_B)."""
        if section.user_stiffness is None and material is None:
            raise InputError("beam.material is required for a geometric section")
        kcs = section.stiffness(material)
        mcs = section.mass(material)
        nodes = []
        for k, h in enumerate(poses):
            if k == 0 and start_node is not None:
                self._check_node("beam.start_node", start_node)
                nodes.append(start_node)
            elif k == len(poses) - 1 and end_node is not None:
                self._check_node("beam.end_node", end_node)
                nodes.append(end_node)
            else:
                nodes.append(self.add_node(h, f"{name or 'beam'}.{k}"))
        elems = []
        for a, b in zip(nodes[:-1], nodes[1:]):
            d0 = se3np.log(se3np.inv(self.node_pose[a]) @ self.node_pose[b])
            length = float(np.linalg.norm(d0[:3]))
            if length <= 0:
                raise InputError(f"beam element {len(self.elements)} has zero length")
            if self.inertia == "lumped":
                for n in (a, b):
                    self.node_mass[n] += 0.5 * length * mcs
            self.elements.append(ElementRecord(nodes=(a, b), length=length, d0=d0, stiffness=kcs, mass=mcs))
            elems.append(len(self.elements) - 1)
        return Beam(nodes, elems, name or f"beam{len(self.elements)}", section)

    # ---- actuation (issue 13; flexwarp.actuation, formulation Sec. 11) ----
    def add_tendon(self, beam, offset=None, offsets=None, end=None, tension=0.0, name=None):
        """Tendon along `beam` through eyelets at `offset` (y, z) [m] in each node's section frame (or `offsets`,
        one per node of its run), from the beam's first node to `end` (default the last); see
        flexwarp.actuation.add_tendon. Returns a TendonHandle (column of State.tendon_tension)."""
        return actuation.add_tendon(self, beam, offset, offsets, end, tension, name)

    def add_rest_strain(self, beam, components=("kappa_y", "kappa_z"), elements=None, per_element=False,
                        initial=None, name=None):
        """Rest-strain (curvature) inputs of a beam's elements; see flexwarp.actuation.add_rest_strain. Returns a
        RestStrainHandle (columns of State.strain_input)."""
        return actuation.add_rest_strain(self, beam, components, elements, per_element, initial, name)

    def add_follower_moment(self, beam, components=("m_y", "m_z"), elements=None, per_element=False, initial=None,
                            name=None):
        """Distributed follower moments [N m/m] on a beam's elements; see flexwarp.actuation.add_follower_moment."""
        return actuation.add_follower_moment(self, beam, components, elements, per_element, initial, name)

    # ---- joints ----
    def add_joint(self, kind, parent, child, position=None, axis=(0, 0, 1), frame=None, pitch=0.0, drive=None,
                  damping=0.0, q_init=None, name=None, stiffness=0.0, rest=0.0, initial_rate=None) -> int:
        """Low pair between node `parent` (None = ground) and node `child`. The joint frame (world pose at the
        initial configuration) is `frame`, or built at `position` with local z along `axis`. drive: a Drive (or a
        list, one per coordinate) for a driven joint; damping: viscous damping of passive coordinates.
        stiffness, rest: a spring k (q - rest) on each passive coordinate [N m/rad or N/m; rad or m] (a number or
        one per coordinate); initial_rate: the passive coordinates' rates at t = 0 [rad/s or m/s]; finalize gives
        the child's side of the joint the consistent rigid velocity (flexwarp.joint_rates)."""
        if kind not in JOINT_LABELS:
            raise InputError(f"joint.type must be one of {JOINT_LABELS}, got {kind!r}")
        jtype = JointType.from_label(kind)
        if parent is not None:
            self._check_node("joint.parent", parent)
        self._check_node("joint.child", child)
        if parent == child:
            raise InputError(f"joint.parent and joint.child are the same node ({child})")
        if frame is None:
            if position is None:
                position = self.node_pose[child][:3, 3]
            frame = frame_from_axis(axis, position)
        frame = np.asarray(frame, dtype=np.float64)
        if not (isinstance(pitch, (int, float)) and math.isfinite(pitch)):
            raise InputError(f"joint.pitch must be a finite number, got {pitch!r}")
        axes = joint_axes(kind, float(pitch))
        k = jtype.ncoord
        drives = None
        if drive is not None:
            if k == 0:
                raise InputError("joint.drive: a rigid joint has no coordinate to drive")
            drives = list(drive) if isinstance(drive, (list, tuple)) else [drive] * k
            if len(drives) != k or len({d.kind for d in drives}) != 1:
                raise InputError(f"joint.drive: give one Drive or {k} Drives of the same kind for a {kind} joint")
        q0 = np.zeros(3)
        qd0 = np.zeros(3)
        if drives is not None:
            for c, d in enumerate(drives):
                q0[c], qd0[c] = d.initial()
        elif q_init is not None:
            q0[:k] = _vec("joint.q_init", q_init, k)
        damp = np.zeros(3)
        scalar = (isinstance(damping, (int, float, np.integer, np.floating))
                  and not isinstance(damping, (bool, np.bool_)))
        damp[:k] = damping if scalar else _vec("joint.damping", damping, k)
        if np.any(damp < 0) or not np.all(np.isfinite(damp)):
            raise InputError(f"joint.damping must be >= 0, got {damping!r}")
        hp = np.eye(4) if parent is None else self.node_pose[parent]
        ca = se3np.inv(hp) @ frame
        # joint frame on the child at the initial coordinate: H_JB = H_JA exp(A q0)
        cb = se3np.inv(self.node_pose[child]) @ frame @ se3np.exp(axes @ q0)
        dp = np.zeros((3, 4))
        if drives is not None:
            for c, d in enumerate(drives):
                dp[c] = d.params()
        self.joints.append(JointRecord(type=jtype, parent=-1 if parent is None else parent, child=child, axes=axes,
                                       ca=ca, cb=cb, damping=damp,
                                       drive=drives[0].code if drives else DriveKind.PASSIVE, drive_params=dp,
                                       q0=q0, qd0=qd0, name=name or f"joint{len(self.joints)}"))
        self._joint_spring_and_rate(len(self.joints) - 1, stiffness, rest, initial_rate)
        return len(self.joints) - 1

    # ---- contact with the world (issue 13; flexwarp.contact, formulation Sec. 13) ----
    def add_ground(self, point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), name="ground") -> int:
        """Ground plane through `point` with outward `normal`; returns its obstacle index."""
        return contact.add_ground(self, point, normal, name)

    def add_obstacle(self, kind, position=(0.0, 0.0, 0.0), rotation=None, size=None, name=None) -> int:
        """Static obstacle "plane" | "sphere" | "capsule" | "box" with half-size `size`; see flexwarp.contact."""
        return contact.add_obstacle(self, kind, position, rotation, size, name)

    def add_contact(self, candidate, obstacle, stiffness, **options) -> int:
        """Declares a contact pair (a Beam or a node/body, an obstacle index); options: damping, friction,
        slip_velocity, smoothing, on, radius, offset, end_offset, samples, name (flexwarp.contact.add_contact)."""
        return contact.add_contact(self, candidate, obstacle, stiffness, **options)
    # ---- joint spring-dampers and initial rates (issue 17) ----
    def _joint_spring_and_rate(self, j, stiffness, rest, initial_rate):
        jt = self.joints[j]
        k = jt.ncoord
        given = {"stiffness": stiffness, "rest": rest, "initial_rate": initial_rate}
        for key, val in given.items():
            number = isinstance(val, (int, float, np.integer, np.floating)) and not isinstance(val, (bool, np.bool_))
            if val is None or (number and val == 0):
                continue
            if k == 0:
                raise InputError(f"joint.{key}: a rigid joint has no coordinate")
            if jt.drive != DriveKind.PASSIVE:
                raise InputError(f"joint.{key}: only passive coordinates take one (this joint is driven)")
            arr = np.full(k, float(val)) if number and math.isfinite(val) else _vec(f"joint.{key}", val, k)
            if key == "stiffness" and np.any(arr < 0):
                raise InputError(f"joint.stiffness must be >= 0, got {val!r}")
            {"stiffness": jt.stiffness, "rest": jt.rest, "initial_rate": jt.qd0}[key][:k] = arr

    def set_joint_rate(self, joint, rate):
        """Initial rates of a passive joint's coordinates [rad/s or m/s] (as add_joint(initial_rate=...))."""
        if not (isinstance(joint, (int, np.integer)) and 0 <= joint < len(self.joints)):
            raise InputError(f"joint must be an index in 0..{len(self.joints) - 1}, got {joint!r}")
        self.joints[joint].qd0[:] = 0.0
        self._joint_spring_and_rate(joint, 0.0, 0.0, rate)

    def _check_node(self, field_name, node):
        if not (isinstance(node, (int, np.integer)) and 0 <= node < len(self.node_pose)):
            raise InputError(f"{field_name} must name an existing node (0..{len(self.node_pose) - 1}), got {node!r}")

    # ---- finalize ----
    def validate(self):
        nn = len(self.node_pose)
        if nn == 0:
            raise InputError("scene has no nodes")
        attached = set()
        for e in self.elements:
            attached.update(e.nodes)
        for j in self.joints:
            attached.update([j.parent, j.child])
        for i in range(nn):
            m = self.node_mass[i]
            if i not in attached and m[0, 0] <= 0:
                raise InputError(f"node {self.node_names[i]!r} has no mass and is attached to nothing")
        # every node must carry mass in some direction unless the consistent beam inertia provides it
        if self.inertia == "lumped":
            for i in range(nn):
                if self.node_mass[i][0, 0] <= 0 and not any(i in e.nodes for e in self.elements):
                    joined = [j for j in self.joints if i in (j.parent, j.child)]
                    if not joined:
                        raise InputError(f"node {self.node_names[i]!r} is massless")

    def instance_arrays(self) -> dict:
        """NumPy parameters of this instance, each with a leading instance axis of 1."""
        self.validate()
        nj = len(self.joints)

        def stack(items, shape):
            a = np.zeros((1, max(len(items), 1)) + shape)
            for i, x in enumerate(items):
                a[0, i] = x
            return a

        dp = np.zeros((1, max(3 * nj, 1), 4))
        for j, jt in enumerate(self.joints):
            dp[0, 3 * j : 3 * j + 3] = jt.drive_params
        return dict(
            elem_length=stack([e.length for e in self.elements], ()),
            elem_d0=stack([e.d0 for e in self.elements], (6,)),
            elem_stiffness=stack([e.stiffness for e in self.elements], (6, 6)),
            elem_mass=stack([e.mass for e in self.elements], (6, 6)),
            node_mass=stack(self.node_mass, (6, 6)),
            node_load=stack(self.node_load, (6,)),
            joint_frame_parent=stack([j.ca for j in self.joints], (4, 4)),
            joint_frame_child=stack([j.cb for j in self.joints], (4, 4)),
            joint_axes=stack([j.axes for j in self.joints], (6, 3)),
            joint_damping=stack([j.damping for j in self.joints], (3,)),
            drive_params=dp,
            joint_stiffness=stack([j.stiffness for j in self.joints], (3,)),  # issue 17: joint springs
            joint_rest=stack([j.rest for j in self.joints], (3,)),
        )

    def topology(self) -> dict:
        adr, coord_adr = 0, []
        for j in self.joints:
            if j.drive == DriveKind.PASSIVE and j.ncoord > 0:
                coord_adr.append(adr)
                adr += j.ncoord
            else:
                coord_adr.append(-1)
        return dict(
            n_node=len(self.node_pose), n_elem=len(self.elements), n_joint=len(self.joints), n_jcoord=adr,
            elem_node=[e.nodes for e in self.elements],
            joint_type=[int(j.type) for j in self.joints],
            joint_parent=[j.parent for j in self.joints], joint_child=[j.child for j in self.joints],
            joint_ncoord=[j.ncoord for j in self.joints], joint_coord_adr=coord_adr,
            joint_drive=[int(j.drive) for j in self.joints], inertia=self.inertia, gravity=tuple(self.gravity),
            actuation=actuation.topology(self),
        )

    def initial_state_arrays(self) -> dict:
        topo = self.topology()
        nq = 6 * topo["n_node"] + topo["n_jcoord"]
        v = np.zeros(nq)
        passive = [j for j, adr in enumerate(topo["joint_coord_adr"]) if adr >= 0]
        for i, vel in enumerate(consistent_velocities(self, passive)):  # issue 17: joint rates
            v[6 * i : 6 * i + 6] = vel
        q = np.zeros(max(topo["n_jcoord"], 1))
        for j, adr in zip(self.joints, topo["joint_coord_adr"]):
            if adr >= 0:
                k = j.ncoord
                q[adr : adr + k] = j.q0[:k]
                v[6 * topo["n_node"] + adr : 6 * topo["n_node"] + adr + k] = j.qd0[:k]
        dt = np.zeros((max(3 * len(self.joints), 1), 3))
        for j, jt in enumerate(self.joints):
            if jt.drive == DriveKind.TARGET:
                dt[3 * j : 3 * j + 3, 0] = jt.q0
        return dict(pose=np.array(self.node_pose), q=q, v=v, drive_target=dt)

    def finalize(self, batch: int = 1, device: str = "cpu"):
        """Model and State for `batch` copies of this instance (parameters stored once)."""
        if not (isinstance(batch, (int, np.integer)) and batch >= 1):
            raise InputError(f"batch must be an integer >= 1, got {batch!r}")
        return finalize_batch([self], device=device, batch=batch)
