"""Contact with the world (formulation Sec. 13): static obstacles (plane, sphere, capsule, box), the contact pairs a
scene declares, their batched Model arrays, the assembly launches and the contact forces for reporting.

A pair is (candidate, obstacle, law). Candidates:
  * a beam, on = "elements" (default): line contact along each element's chord, swept by the radius r (default:
    the section's outer radius), evaluated at `samples` Gauss points per element; the stiffness is then per metre
    of beam [N/m^2];
  * a beam, on = "nodes": a sphere of radius r at every node of the beam [N/m];
  * a node (a rigid body): a sphere of radius r at a body-frame `offset`, or a capsule from `offset` to
    `end_offset` as `samples` spheres along its axis (2 = its end spheres) [N/m per sphere].
Only declared pairs are checked; a model without contacts has `Model.contact = None` (no arrays, no launches).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from flexwarp import se3np
from flexwarp.errors import InputError
from flexwarp.io.schema import OPTIONAL, REQUIRED, Field
from flexwarp.kernels import contact as kernels
from flexwarp.kernels.codes import SHAPE_LABELS, ShapeKind
from flexwarp.kernels.lie import vec6d
from flexwarp.sections import outer_radius

MAX_SAMPLES = 16
"""Gauss points per element or spheres per capsule."""

LAW_FIELDS = (
    Field("stiffness", "float", "N/m or N/m^2", REQUIRED, low=0.0, low_open=True,
          doc="penalty stiffness k: per sphere [N/m]; per metre of beam for element contact [N/m^2]"),
    Field("damping", "float", "s/m", 0.0, low=0.0,
          doc="Hunt-Crossley damping c: normal force fn(delta) max(1 + c delta_dot, 0), zero at zero penetration"),
    Field("friction", "float", "-", 0.0, low=0.0, doc="Coulomb friction coefficient mu"),
    Field("slip_velocity", "float", "m/s", 1e-3, low=0.0, low_open=True,
          doc="regularisation velocity v_s of the friction law"),
    Field("smoothing", "float", "m", 1e-4, low=0.0, low_open=True,
          doc="penetration delta_0 over which the normal stiffness ramps from 0 to k (C1 law)"),
)
"""The contact law's fields, declared once (Python API and scene files)."""

RADIUS = Field("radius", "float", "m", OPTIONAL, low=0.0,
               doc="radius r of the contact spheres (default for beams: the section's outer radius)")
SAMPLES = Field("samples", "int", "-", 2, low=1, high=MAX_SAMPLES,
                doc="Gauss points per element (on = elements) or spheres along a capsule (>= 2)")
SIZE = Field("size", "float", "m", REQUIRED, low=0.0, low_open=True, doc="obstacle size")
ON_CHOICES = ("elements", "nodes")


@dataclass(frozen=True)
class ContactLaw:
    """Penalty normal force, damping and regularised Coulomb friction (Sec. 13.2, 13.3); units in LAW_FIELDS."""

    stiffness: float
    damping: float = 0.0
    friction: float = 0.0
    slip_velocity: float = 1e-3
    smoothing: float = 1e-4

    def __post_init__(self):
        for f in LAW_FIELDS:
            f.check(getattr(self, f.name), "contact")

    def params(self, radius: float) -> np.ndarray:
        """(r, k, c, mu, v_s, delta_0), the kernels' point parameters."""
        return np.array([radius, self.stiffness, self.damping, self.friction, self.slip_velocity, self.smoothing])


@dataclass
class ObstacleRecord:
    """A static obstacle: kind, pose (origin, local z = plane normal / capsule axis), half-size (MuJoCo's
    convention: sphere (r), capsule (r, half length), box (half extents))."""

    kind: ShapeKind
    pose: np.ndarray
    size: np.ndarray
    name: str


@dataclass
class ContactRecord:
    """A declared pair: node spheres (node, offset, radius) or element line contacts (element, radius, length)."""

    obstacle: int
    law: ContactLaw
    node_points: list
    elem_points: list
    samples: int
    name: str


def _rotation(rotation) -> np.ndarray:
    if rotation is None:
        return np.eye(3)
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape == (3,) and np.all(np.isfinite(r)):
        return se3np.so3_exp(r)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9):
        raise InputError(f"obstacle.rotation must be a rotation vector or a 3x3 rotation matrix, got {rotation!r}")
    return r


def _vec3(name, value) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be 3 numbers, got {value!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be 3 finite numbers, got {value!r}")
    return a


def obstacle_size(kind: str, size) -> np.ndarray:
    """(3,) half-size of an obstacle of `kind` from `size` (a number or a list of 1, 2 or 3 positive numbers)."""
    need = {"plane": 0, "sphere": 1, "capsule": 2, "box": 3}[kind]
    vals = [] if size is None else np.atleast_1d(np.asarray(size, dtype=object)).tolist()
    if len(vals) != need:
        what = {0: "no size", 1: "size = radius", 2: "size = (radius, half length)", 3: "size = half extents (x, y, z)"}
        raise InputError(f"obstacle.size: a {kind} takes {what[need]} [m], got {size!r}")
    out = np.zeros(3)
    for i, v in enumerate(vals):
        out[i] = SIZE.check(v, "obstacle")
    return out


def add_obstacle(builder, kind, position=(0.0, 0.0, 0.0), rotation=None, size=None, name=None) -> int:
    """Adds a static obstacle; returns its index. kind: "plane" (through `position`, normal = local z of
    `rotation`), "sphere", "capsule" (axis local z) or "box"; size as in obstacle_size."""
    if kind not in SHAPE_LABELS:
        raise InputError(f"obstacle.kind must be one of {list(SHAPE_LABELS)}, got {kind!r}")
    pose = se3np.make(_rotation(rotation), _vec3("obstacle.position", position))
    builder.obstacles.append(ObstacleRecord(ShapeKind.from_label(kind), pose, obstacle_size(kind, size),
                                            name or f"obstacle{len(builder.obstacles)}"))
    return len(builder.obstacles) - 1


def plane_rotation(normal) -> np.ndarray:
    """A rotation whose local z is the unit `normal`."""
    n = _vec3("ground.normal", normal)
    if np.linalg.norm(n) < 1e-12:
        raise InputError(f"ground.normal must be a non-zero vector, got {n.tolist()}")
    z = n / np.linalg.norm(n)
    x = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0.0, 1, 0])
    x = x - np.dot(x, z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def add_ground(builder, point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), name="ground") -> int:
    """A ground plane through `point` with outward `normal`; returns its obstacle index."""
    return add_obstacle(builder, "plane", point, plane_rotation(normal), None, name)


def _radius(value, default, what) -> float:
    r = default if value is None else value
    if r is None:
        raise InputError(f"contact.radius is required for {what}")
    return RADIUS.check(r, "contact")


def _beam_points(builder, beam, on, radius):
    sec = getattr(beam, "section", None)
    r = _radius(radius, None if sec is None else outer_radius(sec), "a beam with a user section")
    if on == "nodes":
        return [(n, np.zeros(3), r) for n in beam.nodes], []
    return [], [(e, r, builder.elements[e].length) for e in beam.elements]


def _body_points(builder, node, radius, offset, end_offset, samples):
    if not (isinstance(node, (int, np.integer)) and 0 <= node < len(builder.node_pose)):
        raise InputError(f"contact.candidate must be a Beam or an existing node (0..{len(builder.node_pose) - 1}), "
                         f"got {node!r}")
    r = _radius(radius, None, "a node or body")
    c0 = _vec3("contact.offset", offset)
    if end_offset is None:
        return [(int(node), c0, r)], []
    c1 = _vec3("contact.end_offset", end_offset)
    if np.linalg.norm(c1 - c0) <= 0:
        raise InputError(f"contact.end_offset: a capsule's end_offset must differ from its offset, got "
                         f"{c1.tolist()}")
    if samples < 2:
        raise InputError(f"contact.samples: a capsule needs samples >= 2 (its end spheres), got {samples}")
    return [(int(node), c0 + (c1 - c0) * k / (samples - 1), r) for k in range(samples)], []


def add_contact(builder, candidate, obstacle, stiffness, damping=0.0, friction=0.0, slip_velocity=1e-3,
                smoothing=1e-4, on="elements", radius=None, offset=(0.0, 0.0, 0.0), end_offset=None, samples=2,
                name=None) -> int:
    """Declares the pair (candidate, obstacle); returns its index (see the module docstring)."""
    if not (isinstance(obstacle, (int, np.integer)) and 0 <= obstacle < len(builder.obstacles)):
        raise InputError(f"contact.obstacle must be an obstacle index (0..{len(builder.obstacles) - 1}), "
                         f"got {obstacle!r}")
    law = ContactLaw(stiffness, damping, friction, slip_velocity, smoothing)
    samples = SAMPLES.check(samples, "contact")
    if on not in ON_CHOICES:
        raise InputError(f"contact.on must be one of {list(ON_CHOICES)}, got {on!r}")
    if hasattr(candidate, "elements") and hasattr(candidate, "nodes"):
        if end_offset is not None or np.any(np.asarray(offset, dtype=float) != 0):
            raise InputError("contact.offset/end_offset: a beam's contact sweeps its section; give no offsets")
        nodes, elems = _beam_points(builder, candidate, on, radius)
    else:
        nodes, elems = _body_points(builder, candidate, radius, offset, end_offset, samples)
    builder.contacts.append(ContactRecord(int(obstacle), law, nodes, elems, samples,
                                          name or f"contact{len(builder.contacts)}"))
    return len(builder.contacts) - 1


# ---- the batched model ----
@dataclass
class ContactModel:
    """Contact arrays of a Model (`Model.contact`; None without contacts). no = obstacles, ncn = nodes with
    contact spheres, npn = spheres, nce = elements with line contact, npe = their Gauss points; `*` = 1 or B.

    Attributes:
      obstacle_kind: ShapeKind code, (no,) int.
      obstacle_pose: obstacle frames [m], (B, no) 4x4 (set_obstacle_pose moves them per instance).
      obstacle_size: half-sizes [m], (*, no) vec3.
      cnode_node, cnode_start: nodes with spheres and the CSR start of their spheres, (ncn,), (ncn + 1,) int.
      npoint_node, npoint_obstacle: node and obstacle of each sphere, (npn,) int.
      npoint_offset: sphere centre in the node frame [m], (*, npn) vec3.
      npoint_param: (r [m], k [N/m], c [s/m], mu, v_s [m/s], delta_0 [m]) per sphere, (*, npn) vec6.
      celem_elem, celem_start: elements with line contact and the CSR start of their points, (nce,), (nce + 1,).
      epoint_elem, epoint_obstacle: element and obstacle of each Gauss point, (npe,) int.
      epoint_s: chord coordinate s in (0, 1) of each point, (npe,).
      epoint_weight: quadrature weight w_g L / 2 [m], (*, npe).
      epoint_param: as npoint_param with k [N/m^2], (*, npe) vec6.
      names: obstacle and contact names.
    """

    n_obstacle: int
    n_cnode: int
    n_npoint: int
    n_celem: int
    n_epoint: int
    arrays: dict
    names: dict

    def __getattr__(self, name):
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    def memory_bytes(self) -> int:
        return sum(a.capacity for a in self.arrays.values())


def _csr(items):
    """(owners in first-seen order, CSR starts, permutation grouping the items by owner) of a list of owner ids."""
    groups = {}
    for i, x in enumerate(items):
        groups.setdefault(x, []).append(i)
    counts = [len(g) for g in groups.values()]
    order = [i for g in groups.values() for i in g]
    return list(groups), np.concatenate([[0], np.cumsum(counts)]).astype(np.int32), order


def _instance_points(builder):
    """Per-instance point lists of one builder: (node points, element points), each a list of dicts."""
    npts, epts = [], []
    for c in builder.contacts:
        for node, off, r in c.node_points:
            npts.append(dict(node=node, obstacle=c.obstacle, offset=off, param=c.law.params(r)))
        if c.elem_points:
            x, w = np.polynomial.legendre.leggauss(c.samples)
            for e, r, length in c.elem_points:
                for xg, wg in zip(x, w):
                    epts.append(dict(elem=e, obstacle=c.obstacle, s=0.5 * (xg + 1.0), weight=0.5 * wg * length,
                                     param=c.law.params(r)))
    return npts, epts


def _topology(builder, npts, epts):
    return ([int(o.kind) for o in builder.obstacles], [p["node"] for p in npts], [p["obstacle"] for p in npts],
            [p["elem"] for p in epts], [p["obstacle"] for p in epts], [p["s"] for p in epts])


def _stacked(values, dtype, device, per_instance=False, batch=1):
    """(1 or B, n) array of per-instance values (stored once when all instances agree)."""
    inner = {wp.mat44d: (4, 4), wp.vec3d: (3,), vec6d: (6,), wp.float64: ()}[dtype]
    a = np.stack([np.asarray(v, dtype=np.float64).reshape((len(v),) + inner) for v in values])
    if all(np.array_equal(a[0], x) for x in a[1:]) and not per_instance:
        a = a[:1]
    elif a.shape[0] == 1:
        a = np.repeat(a, batch, axis=0)
    if a.shape[1] == 0:
        a = np.zeros((1, 1) + a.shape[2:])
    return wp.array(a, dtype=dtype, device=device)


def build_contact_model(builders, batch: int, device) -> ContactModel | None:
    """The ContactModel of a batch (one builder per instance, or one replicated); None without contact pairs."""
    if not any(getattr(b, "contacts", None) for b in builders):
        return None
    per = [_instance_points(b) for b in builders]
    topo = _topology(builders[0], *per[0])
    for i, (b, p) in enumerate(zip(builders[1:], per[1:]), 1):
        if _topology(b, *p) != topo:
            raise InputError(f"builder {i} has different obstacles or contact pairs from builder 0")
    npts, epts = per[0]
    pn, pe = [p["node"] for p in npts], [p["elem"] for p in epts]
    cnodes, nstart, norder = _csr(pn)
    celems, estart, eorder = _csr(pe)
    i32 = lambda x: wp.array(np.asarray(x if len(x) else [0], np.int32), dtype=int, device=device)  # noqa: E731
    per_n = [[p[0][k] for k in norder] for p in per]
    per_e = [[p[1][k] for k in eorder] for p in per]
    arrays = dict(
        obstacle_kind=i32(topo[0]),
        obstacle_pose=_stacked([[o.pose for o in b.obstacles] for b in builders], wp.mat44d, device, True, batch),
        obstacle_size=_stacked([[o.size for o in b.obstacles] for b in builders], wp.vec3d, device),
        cnode_node=i32(cnodes), cnode_start=i32(nstart),
        npoint_node=i32([p["node"] for p in per_n[0]]), npoint_obstacle=i32([p["obstacle"] for p in per_n[0]]),
        npoint_offset=_stacked([[p["offset"] for p in pts] for pts in per_n], wp.vec3d, device),
        npoint_param=_stacked([[p["param"] for p in pts] for pts in per_n], vec6d, device),
        celem_elem=i32(celems), celem_start=i32(estart),
        epoint_elem=i32([p["elem"] for p in per_e[0]]), epoint_obstacle=i32([p["obstacle"] for p in per_e[0]]),
        epoint_s=wp.array(np.asarray([p["s"] for p in per_e[0]] or [0.0]), dtype=wp.float64, device=device),
        epoint_weight=_stacked([[p["weight"] for p in pts] for pts in per_e], wp.float64, device),
        epoint_param=_stacked([[p["param"] for p in pts] for pts in per_e], vec6d, device),
    )
    b0 = builders[0]
    names = dict(obstacles=[o.name for o in b0.obstacles], contacts=[c.name for c in b0.contacts])
    return ContactModel(len(b0.obstacles), len(cnodes), len(pn), len(celems), len(pe), arrays, names)


# ---- assembly (called from flexwarp.solver.newton_system.assemble) ----
def _obstacles(cm):
    return [cm.obstacle_kind, cm.obstacle_pose, cm.obstacle_size]


def assemble_elements(model, ws, pose, tan, v, res_scale, k_scale, c_scale):
    """Line contacts into the element slots (after the beam element kernels, before kernels.nodes)."""
    cm = model.contact
    ws.contact_rate = c_scale / res_scale if res_scale else 0.0  # gamma' in dynamics, 0 in statics (limit_step)
    if cm is None or cm.n_celem == 0:
        return
    f = wp.float64
    wp.launch(kernels.contact_elements, dim=(cm.n_celem, model.batch),
              inputs=[model.elem_node, cm.celem_elem, cm.celem_start, cm.epoint_obstacle, cm.epoint_s,
                      cm.epoint_weight, cm.epoint_param, *_obstacles(cm), ws.active, pose, tan, v, f(res_scale),
                      f(k_scale), f(c_scale)],
              outputs=[ws.eres, ws.ediag, ws.offd], device=model.device)


def assemble_nodes(model, ws, pose, tan, v, res_scale, k_scale, c_scale):
    """Node and body contact spheres into the node rows (after kernels.nodes)."""
    cm = model.contact
    if cm is None or cm.n_cnode == 0:
        return
    f = wp.float64
    wp.launch(kernels.contact_nodes, dim=(cm.n_cnode, model.batch),
              inputs=[cm.cnode_node, cm.cnode_start, cm.npoint_obstacle, cm.npoint_offset, cm.npoint_param,
                      *_obstacles(cm), ws.active, pose, tan, v, f(res_scale), f(k_scale), f(c_scale)],
              outputs=[ws.resid, ws.diag], device=model.device)


def limit_step(model, ws):
    """Damped Newton step where friction would reverse a sliding point's slip past the regularisation zone in one
    iteration (Sec. 13.4); active in dynamics only (ws.contact_rate = gamma' > 0, set by assemble)."""
    cm = model.contact
    rate = getattr(ws, "contact_rate", 0.0)
    if cm is None or rate <= 0.0:
        return
    wp.launch(kernels.friction_step_limit, dim=model.batch,
              inputs=[model.elem_node, cm.npoint_node, cm.npoint_obstacle, cm.npoint_offset, cm.npoint_param,
                      cm.epoint_elem, cm.epoint_obstacle, cm.epoint_s, cm.epoint_param, *_obstacles(cm), cm.n_npoint,
                      cm.n_epoint, model.n, ws.active, ws.pose, ws.v, wp.float64(rate)],
              outputs=[ws.sol], device=model.device)


# ---- reporting and per-instance obstacles ----
def contact_forces(model, state) -> dict:
    """World forces [N] on every contact point at the state's poses and velocities: {"nodes": (B, npn, 3) per
    sphere (CSR order: grouped by node), "elements": (B, npe, 3) per Gauss point (grouped by element), "total":
    (B, 3)} (the force the obstacles exert on the model)."""
    cm = model.contact
    b, dev = model.batch, model.device
    out = {"nodes": np.zeros((b, 0, 3)), "elements": np.zeros((b, 0, 3))}
    if cm is not None and cm.n_npoint:
        fn = wp.zeros((b, cm.n_npoint), dtype=wp.vec3d, device=dev)
        wp.launch(kernels.node_point_forces, dim=(cm.n_npoint, b),
                  inputs=[cm.npoint_node, cm.npoint_obstacle, cm.npoint_offset, cm.npoint_param, *_obstacles(cm),
                          state.pose, state.v], outputs=[fn], device=dev)
        out["nodes"] = fn.numpy()
    if cm is not None and cm.n_epoint:
        fe = wp.zeros((b, cm.n_epoint), dtype=wp.vec3d, device=dev)
        wp.launch(kernels.element_point_forces, dim=(cm.n_epoint, b),
                  inputs=[model.elem_node, cm.epoint_elem, cm.epoint_obstacle, cm.epoint_s, cm.epoint_weight,
                          cm.epoint_param, *_obstacles(cm), state.pose, state.v], outputs=[fe], device=dev)
        out["elements"] = fe.numpy()
    out["total"] = out["nodes"].sum(axis=1) + out["elements"].sum(axis=1)
    return out


def _instances(instances, batch) -> np.ndarray:
    """Instance indices 0..batch-1 (distinct integers), or a one-line InputError."""
    try:
        raw = np.asarray(instances).reshape(-1)
        ok = raw.size > 0 and all(not isinstance(i, (bool, np.bool_)) and float(i) == int(i) for i in raw.tolist())
    except (TypeError, ValueError):
        ok = False
    idx = raw.astype(np.int64) if ok else np.zeros(0, np.int64)
    if not ok or idx.min() < 0 or idx.max() >= batch or len(set(idx.tolist())) != idx.size:
        raise InputError(f"set_obstacle_pose: instances must be distinct instance indices 0..{batch - 1}, "
                         f"got {instances!r}")
    return idx


def set_obstacle_pose(model, obstacle: int, position, rotation=None, instances=None):
    """Moves obstacle `obstacle` of the given instances (default: all) in place, so that solver graphs captured
    before see the move: position (3,) or one per instance (len(instances), 3) [m]; rotation None (kept), a
    rotation vector or a 3x3 matrix (the same for every instance)."""
    cm = model.contact
    if cm is None or not (isinstance(obstacle, (int, np.integer)) and 0 <= obstacle < cm.n_obstacle):
        raise InputError(f"set_obstacle_pose: obstacle must be an obstacle index of the model, got {obstacle!r}")
    idx = np.arange(model.batch) if instances is None else _instances(instances, model.batch)
    try:
        pos = np.broadcast_to(np.asarray(position, dtype=np.float64), (len(idx), 3))
    except (TypeError, ValueError):
        raise InputError(f"set_obstacle_pose: position must be 3 numbers or one row of 3 per instance "
                         f"({len(idx)}, 3) [m], got {position!r}") from None
    rot = None if rotation is None else _rotation(rotation)
    poses = cm.obstacle_pose.numpy()
    for k, i in enumerate(idx):
        poses[i, obstacle] = se3np.make(poses[i, obstacle, :3, :3] if rot is None else rot,
                                        _vec3("obstacle.position", pos[k]))
    cm.obstacle_pose.assign(wp.array(poses, dtype=wp.mat44d, device=cm.obstacle_pose.device))


# ---- static line-search guard (Sec. 13.6) ----
def static_trial_ok(model, active, pose, trial_pose, out) -> bool:
    """Writes into out (B,) int 1 where no contact point of an active instance moves by more than max(d, r) or
    into the obstacle past its radius between `pose` and `trial_pose` (Sec. 13.6); False (no launch) without
    contact points."""
    cm = model.contact
    if cm is None or cm.n_npoint + cm.n_epoint == 0:
        return False
    wp.launch(kernels.static_trial_contact_check, dim=model.batch,
              inputs=[model.elem_node, cm.npoint_node, cm.npoint_obstacle, cm.npoint_offset, cm.npoint_param,
                      cm.epoint_elem, cm.epoint_obstacle, cm.epoint_s, cm.epoint_param, *_obstacles(cm), cm.n_npoint,
                      cm.n_epoint, active, pose, trial_pose], outputs=[out], device=model.device)
    return True
