"""A soft arm: one tapered SE(3) beam clamped at its base, actuated by four tendons at 90 degrees or by rest
curvature (docs/soft_arm.md).

Default data: the arm of PyElastica's RL case 1, 3D tracking (Naughton et al. 2021, "Elastica: a compliant
mechanics environment for soft robotic control", repository GazzolaLab/Elastica-RL-control, Case1/
logging_bio_args.py and Case1/set_environment.py): length 1 m along +y from the origin, radius 0.05 m at base and
tip, E = 1e7 Pa, Poisson ratio 0.5 (G = E/3), density 1000 kg/m^3, 20 elements, no gravity. The section is the
one PyElastica's CosseratRod builds (rod/factory_function.py): shear coefficient 27/28, J = 2 I, rotational
inertia rho (I, I, 2 I); radii per element linspace(base_radius, tip_radius, elements) as there. A tapered arm is
`tip_radius < base_radius`: every element has its own section (a chain of one-element beams).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexwarp import se3np
from flexwarp.builder import Beam, SceneBuilder, beam_frame
from flexwarp.errors import InputError
from flexwarp.sections import Section

ACTUATIONS = ("tendon", "curvature", "none")
TENDON_ANGLES = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)  # about the arm axis, from the section's local y


@dataclass
class SoftArmSpec:
    """Soft arm data [SI]. poisson sets G = E / (2 (1 + poisson)) (0.5 allowed: the arm is a rod model, not a
    3D solid); tendon_offset: eyelet distance from the axis as a fraction of the local radius; segments: groups of
    consecutive elements that share one pair of curvature inputs (actuation "curvature")."""

    length: float = 1.0
    base_radius: float = 0.05
    tip_radius: float = 0.05
    elements: int = 20
    E: float = 1e7
    poisson: float = 0.5
    rho: float = 1000.0
    shear_coefficient: float = 27.0 / 28.0
    direction: tuple = (0.0, 1.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    gravity: tuple = (0.0, 0.0, 0.0)
    actuation: str = "tendon"
    tendon_offset: float = 0.8
    segments: int = 4
    inertia: str = "lumped"
    name: str = "arm"

    def check(self):
        for f in ("length", "base_radius", "tip_radius", "E", "rho", "shear_coefficient"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
                raise InputError(f"soft_arm.{f} must be a positive finite number, got {v!r}")
        if not (isinstance(self.elements, (int, np.integer)) and self.elements >= 1):
            raise InputError(f"soft_arm.elements must be an integer >= 1, got {self.elements!r}")
        if not (isinstance(self.segments, (int, np.integer)) and 1 <= self.segments <= self.elements):
            raise InputError(f"soft_arm.segments must be an integer in 1..elements ({self.elements}), "
                             f"got {self.segments!r}")
        if not (-1.0 < self.poisson <= 0.5):
            raise InputError(f"soft_arm.poisson must lie in (-1, 0.5], got {self.poisson!r}")
        if self.actuation not in ACTUATIONS:
            raise InputError(f"soft_arm.actuation must be one of {ACTUATIONS}, got {self.actuation!r}")
        if not (0.0 < self.tendon_offset < 1.0):
            raise InputError(f"soft_arm.tendon_offset must lie in (0, 1) (inside the section), "
                             f"got {self.tendon_offset!r}")


@dataclass
class SoftArmHandles:
    """What soft_arm built: the beam (nodes base..tip), the clamp joint, the tendons (TendonHandles, in the order
    of TENDON_ANGLES), the curvature inputs (one RestStrainHandle per segment: kappa_y, kappa_z) and the
    per-element and per-node radii [m]."""

    beam: Beam
    tip_node: int
    clamp: int
    tendons: list = field(default_factory=list)
    curvature: list = field(default_factory=list)
    parts: list = field(default_factory=list)  # the beams the arm is made of (one per element when tapered)
    element_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    node_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tendon_angles: tuple = TENDON_ANGLES


def rod_section(radius: float, spec: SoftArmSpec) -> Section:
    """The solid circular section PyElastica's CosseratRod uses: K = diag(EA, a G A, a G A, G J, E I, E I),
    M_cs = rho diag(A, A, A, J, I, I), I = pi r^4 / 4, J = 2 I, a = spec.shear_coefficient."""
    a = math.pi * radius**2
    i = a * a / (4 * math.pi)
    g = spec.E / (2 * (1 + spec.poisson))
    k = np.diag([spec.E * a, spec.shear_coefficient * g * a, spec.shear_coefficient * g * a, g * 2 * i,
                 spec.E * i, spec.E * i])
    m = spec.rho * np.diag([a, a, a, 2 * i, i, i])
    return Section.user(k, m)


def arm_radii(spec: SoftArmSpec):
    """(element radii, node radii) [m]: elements as PyElastica (linspace over elements), nodes linear in s."""
    ne = spec.elements
    return (np.linspace(spec.base_radius, spec.tip_radius, ne),
            np.linspace(spec.base_radius, spec.tip_radius, ne + 1))


def arm_poses(spec: SoftArmSpec) -> list:
    d = np.asarray(spec.direction, dtype=np.float64)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
        raise InputError(f"soft_arm.direction must be a non-zero 3-vector, got {spec.direction!r}")
    rot = beam_frame(d, spec.normal)
    x = rot[:, 0]
    return [se3np.make(rot, x * spec.length * k / spec.elements) for k in range(spec.elements + 1)]


def _add_tapered_beam(b: SceneBuilder, spec: SoftArmSpec, radii) -> tuple[Beam, list]:
    """(the arm, its parts): one beam of one section, or a chain of one-element beams when the radius varies."""
    poses = arm_poses(spec)
    if np.ptp(radii) == 0.0:
        beam = b.add_beam_from_poses(poses, rod_section(float(radii[0]), spec), None, name=spec.name)
        return beam, [beam]
    nodes, elems, parts = [], [], []
    for e in range(spec.elements):
        part = b.add_beam_from_poses(poses[e : e + 2], rod_section(float(radii[e]), spec), None,
                                     start_node=nodes[-1] if nodes else None, name=f"{spec.name}.{e}")
        nodes.extend(part.nodes if not nodes else part.nodes[1:])
        elems.extend(part.elements)
        parts.append(part)
    return Beam(nodes, elems, spec.name), parts


def tendon_offsets(node_radius: np.ndarray, fraction: float, angle: float) -> np.ndarray:
    """Eyelet offsets (y, z) in each node's section frame [m], (nn, 2): at `fraction` of the local radius."""
    r = fraction * np.asarray(node_radius, dtype=np.float64)
    return np.column_stack([r * math.cos(angle), r * math.sin(angle)])


def _add_tendons(b: SceneBuilder, beam: Beam, spec: SoftArmSpec, node_radius) -> list:
    return [b.add_tendon(beam, offsets=[tuple(o) for o in tendon_offsets(node_radius, spec.tendon_offset, ang)],
                         end=beam.last, name=f"tendon{round(math.degrees(ang))}") for ang in TENDON_ANGLES]


def segment_elements(spec: SoftArmSpec) -> list:
    """Element numbers of each curvature segment (consecutive, as equal as possible)."""
    cuts = np.round(np.linspace(0, spec.elements, spec.segments + 1)).astype(int)
    return [list(range(cuts[k], cuts[k + 1])) for k in range(spec.segments)]


def _add_curvature(b: SceneBuilder, beam: Beam, spec: SoftArmSpec) -> list:
    return [b.add_rest_strain(beam, components=("kappa_y", "kappa_z"), elements=els, name=f"segment{k}")
            for k, els in enumerate(segment_elements(spec))]


def soft_arm(spec: SoftArmSpec | None = None, **kw) -> tuple[SceneBuilder, SoftArmHandles]:
    """Builder of the soft arm: beam from the origin along spec.direction, base node clamped to the ground by a
    rigid joint; actuation "tendon" (four tendons at 90 degrees ending at the tip, State.tendon_tension),
    "curvature" (two rest curvatures per segment, State.strain_input) or "none"."""
    spec = spec or SoftArmSpec(**kw)
    spec.check()
    b = SceneBuilder(gravity=spec.gravity, inertia=spec.inertia)
    r_elem, r_node = arm_radii(spec)
    beam, parts = _add_tapered_beam(b, spec, r_elem)
    clamp = b.add_joint("rigid", None, beam.first, name="clamp")
    tendons = _add_tendons(b, beam, spec, r_node) if spec.actuation == "tendon" else []
    curvature = _add_curvature(b, beam, spec) if spec.actuation == "curvature" else []
    return b, SoftArmHandles(beam, beam.last, clamp, tendons, curvature, parts, r_elem, r_node)


def add_obstacle_contact(b: SceneBuilder, handles: SoftArmHandles, kind: str, position, size, rotation=None,
                         stiffness: float = 1e6, damping: float = 0.0, friction: float = 0.0) -> int:
    """A static obstacle (flexwarp.contact: "sphere", "capsule", "box", "plane") and its contact with every element
    of the arm, swept by each element's radius; stiffness per metre of arm [N/m^2], Hunt-Crossley damping [s/m],
    Coulomb friction. Returns the obstacle index."""
    obstacle = b.add_obstacle(kind, position=position, rotation=rotation, size=size)
    for k, part in enumerate(handles.parts):
        r = float(handles.element_radius[part.elements[0]])
        b.add_contact(part, obstacle, stiffness, damping=damping, friction=friction, radius=r,
                      name=f"{handles.beam.name}.contact{obstacle}.{k}")
    return obstacle


def arm_mass(spec: SoftArmSpec) -> float:
    """Total mass [kg] of the discretized arm (sum over elements of rho A_e L_e)."""
    r_elem, _ = arm_radii(spec)
    return float(spec.rho * math.pi * np.sum(r_elem**2) * spec.length / spec.elements)


def tip_position(state, handles: SoftArmHandles) -> np.ndarray:
    """Tip of the arm (last node) in the inertial frame [m], (B, 3)."""
    return state.pose.numpy()[:, handles.tip_node, :3, 3].copy()
