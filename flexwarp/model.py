"""Static Model and per-step State of a batch of manipulator instances (mujoco_warp-style split).

Shapes: B = batch size, nn = nodes, ne = beam elements, nj = joints, njc = passive joint coordinates,
nq = 6 nn + njc generalized velocities, nc = 6 nj constraint rows. A leading `*` means 1 or B: the field
may vary per instance. All physics arrays are float64.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import warp as wp

from flexwarp.kernels.lie import mat63d, mat66d, vec6d


@dataclass
class Model:
    """Static description of B instances with one topology.

    Attributes:
      batch: number of instances B.
      n_node, n_elem, n_joint, n_jcoord: counts nn, ne, nj, njc.
      nq, nc: generalized velocities (6 nn + njc) and constraint rows (6 nj).
      inertia: "lumped" (node masses) or "consistent" (configuration-dependent element mass, Sec. 2.4 c).
      gravity: gravitational acceleration [m/s^2], (3,).
      elem_node: element end nodes, (ne, 2) int.
      elem_length: undeformed element length L [m], (*, ne).
      elem_d0: reference relative configuration log(H_A0^-1 H_B0) [m, rad], (*, ne) vec6.
      elem_stiffness: sectional stiffness K [N, N m^2], (*, ne) 6x6.
      elem_mass: sectional mass per length M_cs [kg/m, kg m], (*, ne) 6x6.
      node_mass: body-frame 6x6 mass of each node (rigid bodies, payloads, lumped beam mass) [kg, kg m, kg m^2],
        (*, nn).
      node_load: dead load on each node in the inertial frame, [force N; moment N m], (*, nn) vec6; scaled by
        State.load_factor.
      joint_type: JointType code of each joint (kernels.codes), (nj,) int.
      joint_parent (-1 = ground), joint_child: (nj,) int.
      joint_ncoord: coordinates k of each joint (0..3, kernels.codes.JOINT_NCOORD), (nj,) int.
      joint_coord_adr: first index of its coordinates in the passive-coordinate vector, (nj,) int (-1 if driven or
        without coordinates).
      joint_drive: DriveKind code of each joint (kernels.codes; 0 = passive), (nj,) int.
      joint_frame_parent, joint_frame_child: joint frames C_A, C_B relative to their nodes [m], (*, nj) 4x4.
      joint_axes: A (6 x 3, k columns used), (*, nj).
      joint_damping: viscous damping on each passive coordinate [N m s/rad or N s/m], (*, nj) vec3.
      drive_params: (q0, amplitude, duration or rate, phase) per joint coordinate, (*, 3 nj) vec4.
      -- actuation (issue 13, flexwarp.actuation; formulation Sec. 11) --
      n_tendon: tendons nt; n_strain_input: rest-strain inputs ns; n_tendon_elem: elements carrying a tendon nte.
      tendon_elem: those elements, (max(nte, 1),) int.
      tendon_seg_start: first segment of each, (nte + 1,) int; a segment is one tendon along one element.
      tendon_seg_tendon: tendon of each segment, (max(nseg, 1),) int.
      tendon_seg_offset: eyelet offsets [r_A; r_B] of each segment in the section frames of the element's nodes
        (r = (0, y, z)) [m], (*, max(nseg, 1)) vec6.
      rest_start: first rest-strain map of each element, (ne + 1,) int ((1,) without rest-strain inputs).
      rest_input, rest_comp: input column (of State.strain_input) and strain component (0..5, flexwarp.actuation.
        STRAIN_COMPONENTS) of each map, (max(nmap, 1),) int.
      contact: obstacles and contact pairs (flexwarp.contact.ContactModel; its arrays documented there), or None.
      n_moment_input: follower-moment inputs nm; n_moment_elem: elements carrying them nme.
      moment_elem: those elements, (max(nme, 1),) int; moment_start: their first map, (nme + 1,) int.
      moment_input, moment_comp: input column (of State.moment_input) and moment component (0..2) of each map,
        (max(nmap, 1),) int.
    """

    batch: int
    n_node: int
    n_elem: int
    n_joint: int
    n_jcoord: int
    inertia: str
    gravity: np.ndarray
    device: str
    elem_node: wp.array
    elem_length: wp.array
    elem_d0: wp.array
    elem_stiffness: wp.array
    elem_mass: wp.array
    node_mass: wp.array
    node_load: wp.array
    joint_type: wp.array
    joint_parent: wp.array
    joint_child: wp.array
    joint_ncoord: wp.array
    joint_coord_adr: wp.array
    joint_drive: wp.array
    joint_frame_parent: wp.array
    joint_frame_child: wp.array
    joint_axes: wp.array
    joint_damping: wp.array
    drive_params: wp.array
    names: dict = field(default_factory=dict)
    # ---- actuation (issue 13): filled by flexwarp.actuation.attach_model ----
    n_tendon: int = 0
    n_strain_input: int = 0
    n_tendon_elem: int = 0
    tendon_elem: wp.array | None = None
    tendon_seg_start: wp.array | None = None
    tendon_seg_tendon: wp.array | None = None
    tendon_seg_offset: wp.array | None = None
    rest_start: wp.array | None = None
    rest_input: wp.array | None = None
    rest_comp: wp.array | None = None
    contact: object = None  # flexwarp.contact.ContactModel, or None without contact pairs (issue 13)
    n_moment_input: int = 0
    n_moment_elem: int = 0
    moment_elem: wp.array | None = None
    moment_start: wp.array | None = None
    moment_input: wp.array | None = None
    moment_comp: wp.array | None = None

    @property
    def nq(self) -> int:
        return 6 * self.n_node + self.n_jcoord

    @property
    def nc(self) -> int:
        return 6 * self.n_joint

    @property
    def n(self) -> int:
        return self.nq + self.nc

    def memory_bytes(self) -> int:
        return sum(getattr(self, f.name).capacity for f in fields(self) if isinstance(getattr(self, f.name), wp.array))


@dataclass
class State:
    """Per-step state of B instances.

    Attributes:
      pose: node configurations H = [[R, p], [0, 1]] [m], (B, nn) 4x4.
      q: passive joint coordinates [rad or m], (B, max(njc, 1)).
      v: body-frame nodal twists [u; w] then joint rates [m/s, rad/s], (B, nq).
      vdot: accelerations [m/s^2, rad/s^2], (B, nq).
      a: generalized-alpha pseudo-accelerations, (B, nq).
      lam: Lagrange multipliers of the joints [N, N m], (B, max(nc, 1)).
      time: simulation time of each instance [s], (B,).
      status: Status code (kernels.codes; 0 ok, see status_text), (B,) int.
      frozen: 1 once an instance failed; it then keeps its last good state, (B,) int.
      fail_time: time of the step that failed [s] (NaN if none), (B,).
      newton_iters: Newton iterations of the last step, (B,) int.
      joint_force: applied generalized force on each passive coordinate [N m or N], (B, max(njc, 1)).
      drive_target: (q, qdot, qddot) of coordinates driven by kind "target", (B, max(3 nj, 1)) vec3.
      load_factor: multiplier of Model.node_load, (B,); it also multiplies the tendon tensions and rest-strain
        inputs (so that solve_static's load stepping ramps them).
      tendon_tension: tension of each tendon [N] (>= 0; flexwarp.actuation.set_tendon_tension checks it, the kernel
        reads a negative one as 0), (B, max(nt, 1)).
      strain_input: rest-strain inputs added to the reference strain of their elements [-, 1/m] (Sec. 11.3),
        (B, max(ns, 1)).
      moment_input: distributed follower moments [N m/m] in the section frames of their elements (Sec. 11.4),
        (B, max(nm, 1)).
    """

    pose: wp.array
    q: wp.array
    v: wp.array
    vdot: wp.array
    a: wp.array
    lam: wp.array
    time: wp.array
    status: wp.array
    frozen: wp.array
    fail_time: wp.array
    newton_iters: wp.array
    joint_force: wp.array
    drive_target: wp.array
    load_factor: wp.array
    tendon_tension: wp.array
    strain_input: wp.array
    moment_input: wp.array

    def copy(self) -> "State":
        return State(**{f.name: wp.clone(getattr(self, f.name)) for f in fields(self)})

    def assign(self, other: "State"):
        for f in fields(self):
            wp.copy(getattr(self, f.name), getattr(other, f.name))

    def to_numpy(self) -> dict:
        return {f.name: getattr(self, f.name).numpy().copy() for f in fields(self)}

    def from_numpy(self, data: dict):
        for f in fields(self):
            arr = getattr(self, f.name)
            src = np.asarray(data[f.name])
            if src.shape != arr.numpy().shape:
                raise ValueError(f"state field {f.name}: shape {src.shape} does not match {arr.numpy().shape}")
            arr.assign(wp.array(src, dtype=arr.dtype, device="cpu") if arr.device.is_cpu else src)

    @property
    def positions(self) -> np.ndarray:
        """Node positions [m], (B, nn, 3) (a copy)."""
        return self.pose.numpy()[:, :, :3, 3].copy()

    @property
    def rotations(self) -> np.ndarray:
        return self.pose.numpy()[:, :, :3, :3].copy()


WARP_DTYPES = {
    "elem_length": wp.float64,
    "elem_d0": vec6d,
    "elem_stiffness": mat66d,
    "elem_mass": mat66d,
    "node_mass": mat66d,
    "node_load": vec6d,
    "joint_frame_parent": wp.mat44d,
    "joint_frame_child": wp.mat44d,
    "joint_axes": mat63d,
    "joint_damping": wp.vec3d,
    "drive_params": wp.vec4d,
}
