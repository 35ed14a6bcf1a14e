"""Soft-robot actuation of beams (issue 13): tendons routed through eyelets of a beam's nodes, and rest-strain
(curvature) inputs of chosen elements (formulation Sec. 11). SceneBuilder.add_tendon / add_rest_strain call
add_tendon / add_rest_strain here; finalize_batch calls attach_model and initial_inputs. Inputs change per
instance and per step through State.tendon_tension [N] and State.strain_input (set_tendon_tension,
set_strain_input validate them).

What is supported: a tendon runs along consecutive nodes of one beam, from the beam's first node to `end` (the
beam's last node or any later node of the same beam: it may terminate mid-beam); its actuator is carried by the
first node (the loads of a tendon balance, the first node takes the reaction). A tendon ending at a rigid body or
on another beam is not supported.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.kernels.lie import vec6d

STRAIN_COMPONENTS = ("gamma_x", "gamma_y", "gamma_z", "kappa_x", "kappa_y", "kappa_z")
"""The six SE(3) strain components in the order of eps = (d - d0) / L (formulation Sec. 2.1): axial and two shear
strains [-], torsion and the curvatures about local y and z [1/m]."""

STRAIN_UNITS = ("-", "-", "-", "1/m", "1/m", "1/m")


@dataclass
class TendonRecord:
    """One tendon of a builder: its eyelet nodes (consecutive nodes of one beam), the beam elements between them,
    the eyelet offsets (y, z) in each node's section frame [m], the initial tension [N] and a name."""

    beam: str
    nodes: list
    elements: list
    offsets: np.ndarray  # (n_eyelet, 2)
    tension: float
    name: str


@dataclass(frozen=True)
class TendonHandle:
    """A tendon: its column `index` in State.tendon_tension, its name and its number of eyelets."""

    index: int
    name: str
    n_eyelets: int


@dataclass
class RestStrainRecord:
    """Rest-strain inputs of a builder: elements, components (indices into STRAIN_COMPONENTS), whether each element
    has its own inputs, the first input column, the initial values and a name."""

    elements: list
    components: tuple
    per_element: bool
    first: int
    initial: np.ndarray
    name: str

    @property
    def n_inputs(self) -> int:
        return len(self.components) * (len(self.elements) if self.per_element else 1)

    def column(self, k: int, c: int) -> int:
        """Input column of element number k (of self.elements) and component number c (of self.components)."""
        return self.first + (k * len(self.components) + c if self.per_element else c)


@dataclass(frozen=True)
class RestStrainHandle:
    """A rest-strain input group: columns of State.strain_input (components in the order given, element by
    element when per_element), component labels, elements and name."""

    index: int
    name: str
    columns: tuple
    components: tuple
    elements: tuple


# ---- checks ----
def _finite(field, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(value):
        raise InputError(f"{field} must be a finite number, got {value!r}")
    return float(value)


def check_tension(field, value) -> float:
    t = _finite(field, value)
    if t < 0:
        raise InputError(f"{field} must be >= 0 [N] (a tendon cannot push), got {value!r}")
    return t


def section_outline(section):
    """("circle", R) or ("rectangle", b/2, h/2) [m] of a geometric section (from A and I), None for a user one."""
    if section is None or section.kind in ("user", "custom") or section.A <= 0:
        return None
    if section.kind == "circle":
        return ("circle", math.sqrt(section.A / math.pi))
    if section.kind == "tube":  # A = pi (D^2 - d^2) / 4, I = pi (D^4 - d^4) / 64
        return ("circle", 0.5 * math.sqrt(8 * section.I2 / section.A + 2 * section.A / math.pi))
    if section.kind == "rectangle":  # width b along y: I3 = h b^3 / 12
        return ("rectangle", 0.5 * math.sqrt(12 * section.I3 / section.A),
                0.5 * math.sqrt(12 * section.I2 / section.A))
    return None


def eyelet_outside(outline, y, z) -> str | None:
    """Why an eyelet at (y, z) lies outside a section outline (None if inside or on it)."""
    if outline is None:
        return None
    tol = 1e-12
    if outline[0] == "circle":
        r = math.hypot(y, z)
        return None if r <= outline[1] * (1 + 1e-9) + tol else \
            f"|(y, z)| = {r:g} m beyond the section's outer radius {outline[1]:g} m"
    if abs(y) <= outline[1] * (1 + 1e-9) + tol and abs(z) <= outline[2] * (1 + 1e-9) + tol:
        return None
    return f"outside the {2 * outline[1]:g} x {2 * outline[2]:g} m rectangle of the section"


# ---- builder side ----
def _beam_run(builder, beam, end):
    nodes = list(getattr(beam, "nodes", []))
    if not nodes or any(not (0 <= n < len(builder.node_pose)) for n in nodes):
        raise InputError(f"tendon.beam must be a Beam returned by add_beam of this builder, got {beam!r}")
    if end is None:
        stop = len(nodes) - 1
    else:
        if isinstance(end, bool) or not isinstance(end, (int, np.integer)) or int(end) not in nodes:
            raise InputError(f"tendon.end must be a node of beam {beam.name!r} ({nodes}), got {end!r}")
        stop = nodes.index(int(end))
    if stop == 0:
        raise InputError(f"tendon.end: the tendon ends where it starts (node {nodes[0]}, the first node of beam "
                         f"{beam.name!r})")
    return nodes[: stop + 1], list(beam.elements[:stop])


def _offsets(beam, n_eyelet, offset, offsets):
    if (offset is None) == (offsets is None):
        raise InputError("tendon: give exactly one of offset=(y, z) and offsets=[(y, z) per eyelet]")
    raw = [offset] * n_eyelet if offsets is None else list(offsets)
    field = "tendon.offset" if offsets is None else "tendon.offsets"
    if len(raw) != n_eyelet:
        raise InputError(f"{field} must give {n_eyelet} (y, z) pairs (one per node of the tendon's run on beam "
                         f"{beam.name!r}), got {len(raw)}")
    out = np.zeros((n_eyelet, 2))
    for k, v in enumerate(raw):
        try:
            a = np.asarray(v, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            a = np.zeros(0)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise InputError(f"{field}[{k}] must be 2 finite numbers (y, z) [m], got {v!r}")
        why = eyelet_outside(section_outline(getattr(beam, "section", None)), a[0], a[1])
        if why:
            raise InputError(f"{field}[{k}] = {a.tolist()}: the eyelet lies outside the section ({why})")
        out[k] = a
    return out


def add_tendon(builder, beam, offset=None, offsets=None, end=None, tension=0.0, name=None) -> TendonHandle:
    """Tendon along `beam` from its first node to `end` (default: its last node) through eyelets at `offset` (y, z)
    [m] in every node's section frame, or `offsets` (one (y, z) per node of the run); initial tension [N] >= 0."""
    nodes, elems = _beam_run(builder, beam, end)
    offs = _offsets(beam, len(nodes), offset, offsets)
    t0 = check_tension("tendon.tension", tension)
    index = len(builder.tendons)
    name = name or f"tendon{index}"
    if any(t.name == name for t in builder.tendons):
        raise InputError(f"tendon.name: duplicate tendon name {name!r}")
    builder.tendons.append(TendonRecord(beam.name, nodes, elems, offs, t0, name))
    return TendonHandle(index, name, len(nodes))


def helical_offsets(builder, beam, radius, turns, phase=0.0, end=None) -> np.ndarray:
    """Offsets (y, z) = radius (cos phi, sin phi), phi = phase + 2 pi turns s / S, of a helical route along the
    nodes of `beam` up to `end` (s: arc length of the reference node positions, S: its value at `end`)."""
    r = _finite("tendon.helix.radius", radius)
    if r < 0:
        raise InputError(f"tendon.helix.radius must be >= 0 [m], got {radius!r}")
    turns, phase = _finite("tendon.helix.turns", turns), _finite("tendon.helix.phase", phase)
    nodes, _ = _beam_run(builder, beam, end)
    p = np.array([builder.node_pose[n][:3, 3] for n in nodes])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    phi = phase + 2 * math.pi * turns * s / s[-1]
    return np.column_stack([r * np.cos(phi), r * np.sin(phi)])


def _components(components):
    if isinstance(components, str):
        components = STRAIN_COMPONENTS if components == "all" else (components,)
    comps = []
    for c in components:
        if c not in STRAIN_COMPONENTS:
            raise InputError(f"rest_strain.components: each must be one of {list(STRAIN_COMPONENTS)} or 'all', "
                             f"got {c!r}")
        if STRAIN_COMPONENTS.index(c) in comps:
            raise InputError(f"rest_strain.components: {c!r} is given twice")
        comps.append(STRAIN_COMPONENTS.index(c))
    if not comps:
        raise InputError("rest_strain.components must name at least one component")
    return tuple(comps)


def add_rest_strain(builder, beam, components=("kappa_y", "kappa_z"), elements=None, per_element=False,
                    initial=None, name=None) -> RestStrainHandle:
    """Rest-strain inputs u added to the reference strain of `elements` of `beam` (indices along the beam, default
    all): eps_ref = eps0 + u (Sec. 11.3). One input per component shared by the elements, or one per element and
    component (per_element). initial: the starting inputs (default 0) [-, 1/m]."""
    comps = _components(components)
    belems = list(getattr(beam, "elements", []))
    if not belems:
        raise InputError(f"rest_strain.beam must be a Beam returned by add_beam of this builder, got {beam!r}")
    idx = range(len(belems)) if elements is None else elements
    try:
        idx = [int(k) for k in idx if not isinstance(k, bool) and 0 <= int(k) < len(belems) and int(k) == k]
    except (TypeError, ValueError):
        idx = []
    if not idx or (elements is not None and len(idx) != len(list(elements))) or len(set(idx)) != len(idx):
        raise InputError(f"rest_strain.elements must be distinct element numbers 0..{len(belems) - 1} of beam "
                         f"{beam.name!r}, got {elements!r}")
    first = sum(r.n_inputs for r in builder.rest_strains)
    rec = RestStrainRecord([belems[k] for k in idx], comps, bool(per_element), first, np.zeros(0),
                           name or f"rest_strain{len(builder.rest_strains)}")
    init = np.zeros(rec.n_inputs) if initial is None else np.asarray(initial, dtype=np.float64).reshape(-1)
    if init.size == 1 and rec.n_inputs > 1:
        init = np.full(rec.n_inputs, init[0])
    if init.shape != (rec.n_inputs,) or not np.all(np.isfinite(init)):
        raise InputError(f"rest_strain.initial must be {rec.n_inputs} finite numbers, got {initial!r}")
    rec.initial = init
    builder.rest_strains.append(rec)
    cols = tuple(range(first, first + rec.n_inputs))
    return RestStrainHandle(len(builder.rest_strains) - 1, rec.name, cols,
                            tuple(STRAIN_COMPONENTS[c] for c in comps), tuple(rec.elements))


# ---- finalize ----
def topology(builder) -> dict:
    """What must agree across the builders of one batch (offsets and initial values may differ)."""
    return dict(tendons=[(t.elements, t.name) for t in builder.tendons],
                rest=[(r.elements, r.components, r.per_element, r.name) for r in builder.rest_strains])


def _segments(builder):
    """Per tendon element (sorted): [(tendon, offset 6-vector [r_A; r_B])], r = (0, y, z) in the section frame."""
    by_elem = {}
    for k, t in enumerate(builder.tendons):
        for i, e in enumerate(t.elements):
            ra, rb = t.offsets[i], t.offsets[i + 1]
            by_elem.setdefault(e, []).append((k, np.array([0.0, ra[0], ra[1], 0.0, rb[0], rb[1]])))
    return sorted(by_elem.items())


def _rest_maps(builder, n_elem):
    """CSR over elements of (input column, component) pairs."""
    per = [[] for _ in range(n_elem)]
    for r in builder.rest_strains:
        for k, e in enumerate(r.elements):
            for c, comp in enumerate(r.components):
                per[e].append((r.column(k, c), comp))
    start = np.concatenate([[0], np.cumsum([len(p) for p in per])]).astype(np.int32)
    flat = [x for p in per for x in p] or [(0, 0)]
    return start, np.array([x[0] for x in flat], np.int32), np.array([x[1] for x in flat], np.int32)


def attach_model(model, builders, device):
    """Adds the tendon and rest-strain fields of Model (flexwarp.model) from the builders of one batch."""
    b0 = builders[0]
    iarr = lambda x: wp.array(np.asarray(x, np.int32), dtype=int, device=device)  # noqa: E731
    model.n_tendon = len(b0.tendons)
    model.n_strain_input = sum(r.n_inputs for r in b0.rest_strains)
    segs = _segments(b0)
    model.n_tendon_elem = len(segs)
    model.tendon_elem = iarr([e for e, _ in segs] or [0])
    model.tendon_seg_start = iarr(np.concatenate([[0], np.cumsum([len(s) for _, s in segs])]))
    model.tendon_seg_tendon = iarr([k for _, s in segs for k, _ in s] or [0])
    offs = [np.array([o for _, s in _segments(b) for _, o in s] or [np.zeros(6)])[None] for b in builders]
    same = all(np.array_equal(offs[0], o) for o in offs[1:])
    model.tendon_seg_offset = wp.array(offs[0] if same else np.concatenate(offs), dtype=vec6d, device=device)
    start, col, comp = _rest_maps(b0, model.n_elem) if model.n_strain_input else ([0], [0], [0])
    model.rest_start, model.rest_input, model.rest_comp = iarr(start), iarr(col), iarr(comp)
    model.names["tendons"] = [t.name for t in b0.tendons]
    model.names["strain_inputs"] = [f"{r.name}.{STRAIN_COMPONENTS[c]}" + (f"[{e}]" if r.per_element else "")
                                    for r in b0.rest_strains for e in (r.elements if r.per_element else [None])
                                    for c in r.components]


def initial_inputs(builders, batch):
    """(tendon tensions (B, max(n_tendon, 1)) [N], strain inputs (B, max(n_input, 1))) from the builders."""
    rows_t, rows_s = [], []
    for b in builders:
        t = np.zeros(max(len(b.tendons), 1))
        t[: len(b.tendons)] = [x.tension for x in b.tendons]
        s = np.concatenate([np.zeros(0)] + [r.initial for r in b.rest_strains])
        rows_t.append(t)
        rows_s.append(np.concatenate([s, np.zeros(max(s.size, 1) - s.size)]))
    if len(builders) == 1:
        rows_t, rows_s = rows_t * batch, rows_s * batch
    return np.array(rows_t), np.array(rows_s)


# ---- inputs per step ----
def _input_matrix(field, values, batch, n):
    try:
        a = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{field} must be numbers, got {values!r}") from None
    try:
        a = np.broadcast_to(a, (batch, n)) if a.ndim <= 2 else None
    except ValueError:
        a = None
    if a is None:
        raise InputError(f"{field} must have shape ({batch}, {n}), ({n},) or be a number, got shape "
                         f"{np.shape(values)}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{field} must be finite, got {values!r}")
    return np.ascontiguousarray(a)


def _assign(arr, a, width):
    full = np.zeros((a.shape[0], width))
    full[:, : a.shape[1]] = a
    arr.assign(wp.array(full, dtype=wp.float64, device="cpu") if arr.device.is_cpu else full)


def set_tendon_tension(model, state, tension):
    """Writes the tendon tensions [N] of every instance into State.tendon_tension: an array (B, n_tendon), one row
    (n_tendon,) for all instances, or one number. Negative or non-finite tensions are refused (InputError)."""
    if model.n_tendon == 0:
        raise InputError("set_tendon_tension: the model has no tendons")
    a = _input_matrix("tendon_tension", tension, model.batch, model.n_tendon)
    if np.any(a < 0):
        b, k = np.argwhere(a < 0)[0]
        name = model.names.get("tendons", [])[k]
        raise InputError(f"tendon_tension[{b}, {k}] ({name!r}) must be >= 0 [N] (a tendon cannot push), got "
                         f"{a[b, k]!r}")
    _assign(state.tendon_tension, a, state.tendon_tension.shape[1])


def set_strain_input(model, state, values):
    """Writes the rest-strain inputs [-, 1/m] into State.strain_input: (B, n_input), (n_input,) or a number."""
    if model.n_strain_input == 0:
        raise InputError("set_strain_input: the model has no rest-strain inputs")
    a = _input_matrix("strain_input", values, model.batch, model.n_strain_input)
    _assign(state.strain_input, a, state.strain_input.shape[1])
