"""URDF import (stdlib XML): links with an <inertial> become rigid bodies, joints become low pairs, and chosen
links become flexible SE(3) beams along the segment from their parent joint to their child joint.

    builder, info = load_urdf("arm.urdf", flexible={"link2": {"section": Section.tube(0.03, 0.027),
                                                             "material": "aluminium_6061", "elements": 4}})

Mapping (the zero-configuration world pose of every link is the product of the joint origins from the root):
  * root link: welded to ground (fixed base), its name then means "ground".
  * link with <inertial> mass > 0: a rigid body, one node at the centre of mass, node frame = link frame times the
    inertial origin rotation, inertia (ixx..izz) about the COM in that frame [kg m^2].
  * link listed in `flexible`: a straight beam of `elements` elements from the link origin (its parent joint) to
    the origin of its child joint (or `end`, a point in the link frame [m], when it has none or several); its
    <inertial> is replaced by the beam's distributed mass. Section local z follows the link z axis (or `normal`).
  * joint types: revolute and continuous -> revolute, prismatic -> prismatic, planar -> planar, fixed -> the
    child's mass is merged into the parent node (add_mass with its offset and rotated inertia) and the child name
    refers to that node; a fixed joint to a flexible child is a rigid weld. <axis> (default 1 0 0, joint frame),
    <dynamics damping> become the joint axis and viscous damping. Limits, mimic, transmissions, visuals and
    collisions are ignored; floating joints are refused.
  * massless links moved by a joint are massless nodes (allowed only if something is attached after them).
On a flexible parent a joint attaches to the beam node nearest to the joint origin.

info: refs (link name -> ("body", node) | ("beam", Beam) | ("node", node) | ("ground",)), joint_names (builder
joints created, in order), attached (nodes touched by joints or beams), link_pose (zero-configuration 4x4 poses).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import xml.parsers.expat as expat
from dataclasses import dataclass

import numpy as np

from flexwarp import se3np
from flexwarp.builder import Drive, SceneBuilder, beam_frame
from flexwarp.errors import InputError
from flexwarp.io import budget
from flexwarp.io.drive_tables import parse_drive, read_coordinates
from flexwarp.io.input_files import MAX_MAGNITUDE, one_line, read_input_bytes
from flexwarp.io.locate import Context, Where, show
from flexwarp.io.section_tables import parse_material, parse_section
from flexwarp.kernels.codes import JointType
from flexwarp.sections import Material, Section

JOINT_MAP = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic", "planar": "planar",
             "fixed": "rigid"}


def rpy_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _check_urdf_size(doc):
    """Refuses more links or joints than flexwarp.io.budget allows, before anything is built."""
    links = sum(1 for el in doc.root if el.tag == "link")
    joints = sum(1 for el in doc.root if el.tag == "joint")
    try:
        budget.check_counts(budget.Counts(links, 0, joints, 0), "the URDF")
    except InputError as e:
        raise doc.fail(doc.root, str(e)) from None


class _Doc:
    """Parsed URDF with the line of every element (expat gives line numbers; ElementTree alone does not)."""

    def __init__(self, path):
        self.path = str(path)
        data = read_input_bytes(path, "URDF file")  # regular files only, size bound (issue 17)
        self.lines = {}
        stack, roots = [], []
        p = expat.ParserCreate()

        def start(tag, attrs):
            el = ET.Element(tag, attrs)
            self.lines[id(el)] = p.CurrentLineNumber
            (stack[-1].append(el) if stack else roots.append(el))
            stack.append(el)

        def end(tag):
            stack.pop()

        p.StartElementHandler, p.EndElementHandler = start, end
        try:
            p.Parse(data, True)
        except expat.ExpatError as e:
            raise InputError(f"{self.path}:{e.lineno}: invalid XML: {expat.ErrorString(e.code)}") from None
        except RecursionError:
            raise InputError(f"{self.path}: XML nested too deeply") from None
        self.root = roots[0]
        _check_urdf_size(self)
        if self.root.tag != "robot":
            raise self.fail(self.root, f"expected a <robot> root element, got <{self.root.tag}>")

    def fail(self, el, message) -> InputError:
        n = self.lines.get(id(el))
        return InputError(f"{self.path}:{n}: {message}" if n else f"{self.path}: {message}")

    def numbers(self, el, attr, n, what, default=None, positive=False, nonneg=False):
        s = el.get(attr) if el is not None else None
        if s is None:
            if default is None:
                raise self.fail(el, f"{what} <{el.tag} {attr}>: missing, expected {n} number(s)")
            return np.array(default, dtype=float)
        try:
            v = np.array([float(x) for x in s.split()])
        except ValueError:
            v = None
        if v is None or v.shape != (n,) or not np.all(np.isfinite(v)):
            raise self.fail(el, f"{what} <{el.tag} {attr}>: expected {n} finite number(s), got {show(s)}")
        big = MAX_MAGNITUDE
        if np.any((v != 0) & ((np.abs(v) > big) | (np.abs(v) < 1 / big))):
            raise self.fail(el, f"{what} <{el.tag} {attr}>: expected 0 or numbers of magnitude in [{1 / big:g}, "
                                f"{big:g}] (SI units), got {show(s)}")
        if positive and np.any(v <= 0):
            raise self.fail(el, f"{what} <{el.tag} {attr}>: expected a positive number, got {show(s)}")
        if nonneg and np.any(v < 0):
            raise self.fail(el, f"{what} <{el.tag} {attr}>: expected a number >= 0, got {show(s)}")
        return v

    def origin(self, el, what):
        o = el.find("origin")
        if o is None:
            return np.eye(4)
        xyz = self.numbers(o, "xyz", 3, what, default=(0, 0, 0))
        rpy = self.numbers(o, "rpy", 3, what, default=(0, 0, 0))
        return se3np.make(rpy_matrix(rpy), xyz)


@dataclass
class UrdfTree:
    """Links and joints of a URDF: elements, the tree (root, children, breadth-first order) and the world pose of
    every link and joint frame at the zero configuration (product of the joint origins from the root)."""

    links: list
    link_el: dict  # link name -> <link> element
    joints: list
    joint_el: dict  # joint name -> (<joint> element, URDF type, parent link, child link)
    parent_joint: dict  # link -> the joint whose child it is
    root: str
    children: dict  # link -> joints whose parent it is
    order: list  # links, parents before children
    pose: dict  # link -> 4x4
    jpose: dict  # joint -> 4x4


def _read_links(doc):
    links, link_el = [], {}
    for el in doc.root.findall("link"):
        name = el.get("name")
        if not name:
            raise doc.fail(el, "<link>: missing attribute 'name'")
        if name in link_el:
            raise doc.fail(el, f"link {name!r}: duplicate link name")
        links.append(name)
        link_el[name] = el
    if not links:
        raise doc.fail(doc.root, "<robot> has no <link>")
    return links, link_el


def _read_joint_ends(doc, el, name, links, link_el):
    ends = {}
    for tag in ("parent", "child"):
        e = el.find(tag)
        ln = e.get("link") if e is not None else None
        if ln is None:
            raise doc.fail(el if e is None else e, f"joint {name!r} <{tag} link>: missing")
        if ln not in link_el:
            raise doc.fail(e, f"joint {name!r} <{tag} link>: expected one of the links {links}, got {ln!r}")
        ends[tag] = ln
    if ends["parent"] == ends["child"]:
        raise doc.fail(el, f"joint {name!r}: parent and child are the same link {ends['child']!r}")
    return ends["parent"], ends["child"]


def _read_joints(doc, links, link_el):
    joints, joint_el, parent_joint = [], {}, {}
    for el in doc.root.findall("joint"):
        name = el.get("name")
        if not name:
            raise doc.fail(el, "<joint>: missing attribute 'name'")
        if name in joint_el:
            raise doc.fail(el, f"joint {name!r}: duplicate joint name")
        jt = el.get("type")
        if jt not in JOINT_MAP:
            raise doc.fail(el, f"joint {name!r} type: expected one of {sorted(JOINT_MAP)}, got {jt!r}"
                               + (" (floating joints are not supported)" if jt == "floating" else ""))
        parent, child = _read_joint_ends(doc, el, name, links, link_el)
        if child in parent_joint:
            raise doc.fail(el, f"joint {name!r} <child link>: link {child!r} already has the parent joint "
                               f"{parent_joint[child]!r} (a URDF is a tree)")
        parent_joint[child] = name
        joints.append(name)
        joint_el[name] = (el, jt, parent, child)
    return joints, joint_el, parent_joint


def read_tree(doc) -> UrdfTree:
    """The link tree of a parsed URDF (one root, no cycle) and its zero-configuration poses."""
    links, link_el = _read_links(doc)
    joints, joint_el, parent_joint = _read_joints(doc, links, link_el)
    roots = [ln for ln in links if ln not in parent_joint]
    if len(roots) != 1:
        raise doc.fail(doc.root, f"expected exactly one root link (a link that is no joint's child), got {roots}")
    root = roots[0]
    children = {ln: [] for ln in links}
    for jn in joints:
        children[joint_el[jn][2]].append(jn)
    order = [root]
    for ln in order:  # breadth first: parents before children
        order.extend(joint_el[jn][3] for jn in children[ln])
    if len(order) != len(links):
        raise doc.fail(doc.root, "the joints do not connect every link to the root (a cycle?)")
    pose, jpose = {root: np.eye(4)}, {}
    for ln in order[1:]:
        jn = parent_joint[ln]
        el, _, par, _ = joint_el[jn]
        jpose[jn] = pose[par] @ doc.origin(el, f"joint {jn!r}")
        pose[ln] = jpose[jn]
    return UrdfTree(links, link_el, joints, joint_el, parent_joint, root, children, order, pose, jpose)


def _check_names(doc, tree, flexible, drives, damping, q_init):
    for key, table in (("flexible", flexible), ("drives", drives), ("damping", damping), ("q_init", q_init)):
        names = tree.links if key == "flexible" else tree.joints
        for k in table:
            if k not in names:
                what = "link" if key == "flexible" else "joint"
                raise InputError(f"{key}.{k}: expected the name of a URDF {what} of {doc.path} ({', '.join(names)}), "
                                 f"got {k!r}")
    if tree.root in flexible:
        raise InputError(f"flexible.{tree.root}: the root link {tree.root!r} is welded to ground and cannot be "
                         "flexible")


def _inertial(doc, tree, ln):
    """(mass [kg], world pose of the COM frame, 3x3 inertia [kg m^2] in it) of a link; (0, None, None) without
    <inertial>."""
    el = tree.link_el[ln].find("inertial")
    if el is None:
        return 0.0, None, None
    m_el = el.find("mass")
    if m_el is None:
        raise doc.fail(el, f"link {ln!r} <inertial>: missing <mass>")
    m = float(doc.numbers(m_el, "value", 1, f"link {ln!r}", nonneg=True)[0])
    h = tree.pose[ln] @ doc.origin(el, f"link {ln!r} <inertial>")
    i_el = el.find("inertia")
    if i_el is None:
        return m, h, np.zeros((3, 3))
    v = {k: float(doc.numbers(i_el, k, 1, f"link {ln!r}", default=(0.0,))[0])
         for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    j = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])
    if np.linalg.eigvalsh(j).min() < -1e-12 * max(1.0, np.abs(j).max()):
        raise doc.fail(i_el, f"link {ln!r} <inertia>: expected a positive semi-definite inertia [kg m^2], got "
                             f"{[v[k] for k in ('ixx', 'iyy', 'izz', 'ixy', 'ixz', 'iyz')]}")
    return m, h, j


def _as_material(v, where):
    if v is None or isinstance(v, Material):
        return v
    return parse_material(Context("load_urdf"), Where(where), v)


def _as_section(v, mat, where):
    if isinstance(v, Section):
        return v
    return parse_section(Context("load_urdf"), Where(where), v, mat.nu if mat is not None else 0.3)


class _Importer:
    """Adds the links (bodies, beams, payloads, massless nodes) and joints of a URDF tree to a builder."""

    def __init__(self, doc, tree, builder, flexible, drives, damping, q_init, ctx):
        self.doc, self.tree, self.b, self.ctx = doc, tree, builder, ctx
        self.flexible, self.drives, self.damping, self.q_init = flexible, drives, damping, q_init
        self.refs, self.attached, self.created = {}, set(), []

    def run(self):
        t = self.tree
        for ln in t.order:
            if ln == t.root:
                self.refs[ln] = ("ground",)
                continue
            jn = t.parent_joint[ln]
            child_node = self.link(ln, jn)
            if child_node is not None:
                self.joint(jn, child_node)

    def anchor(self, ln, point):
        """(node or None for ground) of link ln nearest to a world point."""
        r = self.refs[ln]
        if r[0] == "ground":
            return None
        if r[0] == "beam":
            beam = r[1]
            return min(beam.nodes, key=lambda n: np.linalg.norm(self.b.node_pose[n][:3, 3] - point))
        return r[1]

    def link(self, ln, jn):
        """Adds link ln; returns the node its parent joint moves (None: merged into the parent by a fixed joint)."""
        doc, t, b = self.doc, self.tree, self.b
        _, jt, par, _ = t.joint_el[jn]
        m, hc, jin = _inertial(doc, t, ln)
        if ln in self.flexible:
            return self.flexible_link(ln, jn, hc)
        if m > 0 and jt == "fixed":  # merged into the parent: payload with its offset and rotated inertia
            pn = self.anchor(par, hc[:3, 3])
            if pn is not None:
                hn = b.node_pose[pn]
                r_rel = hn[:3, :3].T @ hc[:3, :3]
                b.add_mass(pn, m, r_rel @ jin @ r_rel.T, offset=hn[:3, :3].T @ (hc[:3, 3] - hn[:3, 3]))
            self.refs[ln] = ("node", pn) if pn is not None else ("ground",)
            return None
        if m > 0:
            if np.linalg.eigvalsh(jin).min() <= 0:
                raise doc.fail(t.link_el[ln], f"link {ln!r} <inertia>: expected positive principal moments for a body "
                                              f"moved by joint {jn!r}, got eigenvalues "
                                              f"{np.linalg.eigvalsh(jin).tolist()}")
            node = b.add_body(m, jin, position=hc[:3, 3], rotation=hc[:3, :3], name=ln)
        else:
            if jt == "fixed":
                pn = self.anchor(par, t.jpose[jn][:3, 3])
                self.refs[ln] = ("node", pn) if pn is not None else ("ground",)
                return None
            if not t.children[ln]:
                raise doc.fail(t.link_el[ln], f"link {ln!r}: no <inertial> mass and nothing attached after joint "
                                              f"{jn!r}; expected an <inertial> with mass > 0")
            node = b.add_node(t.pose[ln], name=ln)
        self.refs[ln] = ("body", node)
        return node

    def beam_end(self, ln, jn, hc, spec):
        """World end point of a flexible link's beam (its start is its parent joint's origin)."""
        t = self.tree
        p0 = t.jpose[jn][:3, 3]
        if spec.get("end") is not None:
            p1 = (t.pose[ln] @ np.append(np.asarray(spec["end"], float), 1.0))[:3]
        elif len(t.children[ln]) == 1:
            p1 = t.jpose[t.children[ln][0]][:3, 3]
        elif not t.children[ln] and hc is not None and np.linalg.norm(hc[:3, 3] - p0) > 1e-9:
            p1 = p0 + 2 * (hc[:3, 3] - p0)  # a terminal link, symmetric about its COM
        else:
            cj = [t.joint_el[c][3] for c in t.children[ln]]
            raise InputError(f"flexible.{ln}: cannot tell where the beam ends (child joints {t.children[ln]} to "
                             f"{cj}); expected 'end', a point in the link frame [m]")
        if np.linalg.norm(p1 - p0) < 1e-9:
            raise InputError(f"flexible.{ln}: the segment from its joint {jn!r} to its end {p1.tolist()} has zero "
                             "length; expected 'end', a point in the link frame [m]")
        return p0, p1

    def flexible_link(self, ln, jn, hc):
        spec = self.flexible[ln]
        if not isinstance(spec, dict) or "section" not in spec or "elements" not in spec:
            raise InputError(f"flexible.{ln}: expected a table with section, material and elements, got {spec!r}")
        mat = _as_material(spec.get("material"), f"flexible.{ln}.material")
        sec = _as_section(spec["section"], mat, f"flexible.{ln}.section")
        if sec.user_stiffness is None and mat is None:
            raise InputError(f"flexible.{ln}: missing 'material' for a geometric section")
        ne = spec["elements"]
        if not (isinstance(ne, int) and not isinstance(ne, bool) and ne >= 1):
            raise InputError(f"flexible.{ln}.elements: expected an integer >= 1, got {ne!r}")
        p0, p1 = self.beam_end(ln, jn, hc, spec)
        normal = spec.get("normal")
        if normal is None:
            normal = self.tree.pose[ln][:3, 2]
        rot = beam_frame(p1 - p0, normal)
        poses = [se3np.make(rot, p0 + (p1 - p0) * k / ne) for k in range(ne + 1)]
        beam = self.b.add_beam_from_poses(poses, sec, mat, name=ln)
        self.refs[ln] = ("beam", beam)
        self.attached.update(beam.nodes)
        return beam.first

    def drive_of(self, jn, kind, k):
        d = self.drives.get(jn)
        if isinstance(d, tuple) and self.ctx is not None:
            return parse_drive(self.ctx, d[0], d[1], k, kind)
        drive_like = isinstance(d, Drive) or (isinstance(d, list) and all(isinstance(x, Drive) for x in d))
        if d is not None and not drive_like:
            raise InputError(f"drives.{jn}: expected a Drive, got {d!r}")
        return d

    def qinit_of(self, jn, k):
        v = self.q_init.get(jn)
        if isinstance(v, tuple) and self.ctx is not None:
            return read_coordinates(self.ctx, v[0], v[1], k, "rad or m")
        return v

    def joint_damping(self, jn, el):
        dmp = self.damping.get(jn)
        if dmp is None:
            dyn = el.find("dynamics")
            dmp = float(self.doc.numbers(dyn, "damping", 1, f"joint {jn!r}", default=(0.0,), nonneg=True)[0]) \
                if dyn is not None else 0.0
        return dmp

    def joint(self, jn, child_node):
        """The joint moving `child_node` (revolute/continuous, prismatic, planar, fixed -> rigid)."""
        doc = self.doc
        el, jt, par, _ = self.tree.joint_el[jn]
        hj = self.tree.jpose[jn]
        kind = JOINT_MAP[jt]
        k = JointType.from_label(kind).ncoord
        ax_el = el.find("axis")
        axis = doc.numbers(ax_el, "xyz", 3, f"joint {jn!r}", default=(1, 0, 0)) if ax_el is not None \
            else np.array([1.0, 0, 0])
        if np.linalg.norm(axis) < 1e-12:
            raise doc.fail(ax_el, f"joint {jn!r} <axis xyz>: expected a non-zero vector, got {ax_el.get('xyz')!r}")
        dmp = self.joint_damping(jn, el)
        if kind == "rigid":
            if jn in self.drives:
                raise InputError(f"drives.{jn}: a fixed joint has no coordinate to drive")
            dmp = 0.0
        pn = self.anchor(par, hj[:3, 3])
        drv, qi = self.drive_of(jn, kind, k), self.qinit_of(jn, k)  # scene-file errors keep their own location
        if drv is not None and qi is not None:
            raise InputError(f"q_init.{jn}: a driven joint starts at its drive's q0; expected no q_init")
        try:
            self.b.add_joint(kind, pn, child_node, position=hj[:3, 3], axis=hj[:3, :3] @ axis, drive=drv, damping=dmp,
                             q_init=qi, name=jn)
        except InputError as e:
            raise doc.fail(el, f"joint {jn!r}: {e}") from None
        self.created.append(jn)
        self.attached.update([child_node] + ([pn] if pn is not None else []))


def load_urdf(path, flexible=None, builder: SceneBuilder | None = None, gravity=(0.0, 0.0, -9.81),
              inertia="lumped", drives=None, damping=None, q_init=None, ctx=None):
    """URDF file -> (builder, info); see the module docstring. flexible: {link: {section (Section or a scene-file
    section table), material (Material, name or table), elements, end (optional, link frame [m]), normal}};
    drives: {joint: Drive (or list)}; damping: {joint: N m s/rad or N s/m} (overrides <dynamics damping>);
    q_init: {joint: initial coordinate(s) [rad or m]}. ctx: scene-file context (drives/q_init given as
    (Where, raw TOML value) pairs are then parsed with its messages)."""
    try:
        return _load_urdf(path, flexible, builder, gravity, inertia, drives, damping, q_init, ctx)
    except InputError as e:
        if "\n" in str(e):  # a message that embeds a multi-line repr is put on one line
            raise InputError(one_line(e)) from None
        raise


def _load_urdf(path, flexible, builder, gravity, inertia, drives, damping, q_init, ctx):
    doc = _Doc(path)
    b = builder if builder is not None else SceneBuilder(gravity=gravity, inertia=inertia)
    flexible = dict(flexible or {})
    drives, damping, q_init = dict(drives or {}), dict(damping or {}), dict(q_init or {})
    tree = read_tree(doc)
    _check_names(doc, tree, flexible, drives, damping, q_init)
    imp = _Importer(doc, tree, b, flexible, drives, damping, q_init, ctx)
    imp.run()
    return b, dict(refs=imp.refs, joint_names=imp.created, attached=imp.attached, link_pose=tree.pose)
