"""Joint coordinates for scenes of rigid bodies only (formulation Sec. 15): the tree analysis of a finalized Model
and the solver JointCoordinates, with GeneralizedAlpha's surface (initialize, step).

A scene qualifies when it has no beam element, tendon, rest-strain or follower-moment input or contact pair, every
node is a rigid body that is the child of exactly one joint, the joints form a tree rooted at the ground, and each
joint is rigid (0 coordinates) or has one coordinate about/along its local z (revolute, prismatic, screw). The state
is the passive joint coordinates (State.q), their rates and accelerations (the joint entries of State.v, vdot, a);
each step writes the node poses, twists and accelerations back by forward kinematics, so tip outputs and recorders
read the State as from GeneralizedAlpha. State.lam stays zero (no multipliers).
"""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.kernels import rigid_tree_step as kernels
from flexwarp.kernels.codes import DriveKind, JointType
from flexwarp.model import Model, State
from flexwarp.solver.options import SolverOptions, alpha_coefficients

COORDINATES = ("nodal", "joint")
"""The two formulations: nodal SE(3) frames with joint multipliers (GeneralizedAlpha), joint coordinates."""

TREE_JOINTS = (JointType.RIGID, JointType.REVOLUTE, JointType.PRISMATIC, JointType.SCREW)


def _refuse_flexible(model: Model):
    extras = (("beam element", model.n_elem), ("tendon", model.n_tendon), ("rest-strain input", model.n_strain_input),
              ("follower-moment input", model.n_moment_input),
              ("contact pair", 0 if model.contact is None else 1))
    for what, count in extras:
        if count:
            raise InputError(f"coordinates='joint' takes rigid bodies and joints only; this scene has {what}s "
                             "(use coordinates='nodal')")


def tree_topology(model: Model) -> dict:
    """parent, joint, kind, dof of every node and the body order (parents first) of a rigid tree, or a one-line
    InputError saying why the scene is not one."""
    _refuse_flexible(model)
    nn, nj = model.n_node, model.n_joint
    jtype = model.joint_type.numpy()[:nj]
    jpar, jchild = model.joint_parent.numpy()[:nj], model.joint_child.numpy()[:nj]
    jdrive, jadr = model.joint_drive.numpy()[:nj], model.joint_coord_adr.numpy()[:nj]
    axes = model.joint_axes.numpy()
    joint_of = np.full(nn, -1)
    for j in range(nj):
        jt = JointType(int(jtype[j]))
        if jt not in TREE_JOINTS:
            raise InputError(f"coordinates='joint': joint {j} is {jt.label}; supported: "
                             f"{', '.join(t.label for t in TREE_JOINTS)}")
        if jt.ncoord == 1 and not np.allclose(axes[:, j, [0, 1, 3, 4], 0], 0.0):
            raise InputError(f"coordinates='joint': joint {j} does not move about/along its local z")
        if joint_of[jchild[j]] >= 0:
            raise InputError(f"coordinates='joint': node {jchild[j]} is the child of joints {joint_of[jchild[j]]} "
                             f"and {j} (a closed loop; use coordinates='nodal')")
        joint_of[jchild[j]] = j
    if np.any(joint_of < 0):
        raise InputError(f"coordinates='joint': node {int(np.argmax(joint_of < 0))} is not the child of a joint "
                         "(every body must hang from the ground through joints)")
    parent = np.array([jpar[joint_of[i]] for i in range(nn)])
    order, placed = [], set()
    while len(order) < nn:
        ready = [i for i in range(nn) if i not in placed and (parent[i] < 0 or parent[i] in placed)]
        if not ready:
            raise InputError("coordinates='joint': the joints form a loop that does not reach the ground")
        order += ready
        placed.update(ready)
    kind = np.array([kernels.BODY_FIXED if jtype[joint_of[i]] == JointType.RIGID else
                     kernels.BODY_PASSIVE if jdrive[joint_of[i]] == DriveKind.PASSIVE else kernels.BODY_DRIVEN
                     for i in range(nn)])
    dof = np.array([jadr[joint_of[i]] if kind[i] == kernels.BODY_PASSIVE else -1 for i in range(nn)])
    if model.n_jcoord > kernels.MAX_DOF:
        raise InputError(f"coordinates='joint' takes at most {kernels.MAX_DOF} passive coordinates, this scene has "
                         f"{model.n_jcoord}")
    return dict(order=np.array(order), parent=parent, joint=joint_of, kind=kind, dof=dof)


class RigidTree:
    """The kernel's view of a Model as a rigid tree (kernels.rigid_tree_step.Tree), with its topology arrays."""

    def __init__(self, model: Model):
        topo = tree_topology(model)
        self.topology = topo
        dev = model.device
        t = kernels.Tree()
        for key in ("order", "parent", "joint", "kind", "dof"):
            setattr(t, key, wp.array(topo[key].astype(np.int32), dtype=int, device=dev))
        t.n_body = model.n_node
        t.n_dof = model.n_jcoord
        t.gravity = wp.vec3d(*np.asarray(model.gravity, dtype=np.float64))
        t.joint_drive = model.joint_drive
        t.frame_parent, t.frame_child = model.joint_frame_parent, model.joint_frame_child
        t.axes, t.damping = model.joint_axes, model.joint_damping
        t.stiffness, t.rest = model.joint_stiffness, model.joint_rest
        t.drive_params, t.node_mass, t.node_load = model.drive_params, model.node_mass, model.node_load
        self.tree = t

    @staticmethod
    def scratch(batch: int, n_node: int, device) -> kernels.Scratch:
        s = kernels.Scratch()
        shape = (max(n_node, 1), batch)  # body-major: neighbouring threads read neighbouring entries
        s.jq = wp.zeros(shape, dtype=wp.vec3d, device=device)
        for key, dtype in (("rel", wp.mat44d), ("pose", wp.mat44d), ("axis", kernels.vec6d), ("vel", kernels.vec6d),
                           ("acc", kernels.vec6d), ("frc", kernels.vec6d), ("ic", kernels.mat66d)):
            setattr(s, key, wp.zeros(shape, dtype=dtype, device=device))
        s.jac = wp.zeros(batch, dtype=kernels.matD, device=device)
        s.jac_cq = wp.full(batch, -1.0, dtype=wp.float64, device=device)
        return s


class JointCoordinates:
    """Generalized-alpha on the joint coordinates of a rigid tree (Sec. 15); the same surface as GeneralizedAlpha.

    Usage: sim = JointCoordinates(model, SolverOptions(dt=1e-2)); sim.initialize(state); sim.step(state).
    Uses dt, rho_inf, max_iter, atol, rtol of the options (scaled, linear_solver and use_graphs do not apply: the
    step is one launch). A failed instance is frozen at its last good state (no retry, Sec. 5.6 is nodal).
    """

    def __init__(self, model: Model, options: SolverOptions):
        self.model = model
        self.options = options
        self.rigid_tree = RigidTree(model)
        self.scratch = RigidTree.scratch(model.batch, model.n_node, model.device)
        self.am, self.af, self.gamma, self.beta = alpha_coefficients(options.rho_inf)
        self._launches = {}

    def _launch(self, state: State, init: bool):
        cmd = self._launches.get(init)  # the recorded launch of the last State stepped (one per kind)
        if cmd is None or cmd[0] is not state:
            m, o, f = self.model, self.options, wp.float64
            h = 0.0 if init else o.dt
            cmd = (state, wp.launch(
                kernels.step, dim=m.batch,
                inputs=[self.rigid_tree.tree, m.n_node, f(h), f(self.am), f(self.af), f(self.gamma), f(self.beta),
                        int(init), o.max_iter, f(o.atol), f(o.rtol), state.joint_force, state.drive_target,
                        state.load_factor],
                outputs=[self.scratch, state.pose, state.q, state.v, state.vdot, state.a, state.time, state.status,
                         state.frozen, state.fail_time, state.newton_iters],
                device=m.device, record_cmd=True))
            self._launches[init] = cmd
        cmd[1].launch()

    def initialize(self, state: State):
        """Node poses and twists from the joint coordinates (passive: State.q and the joint entries of State.v;
        prescribed: their law at State.time), consistent accelerations M qddot_0 = -r(q_0, qdot_0, 0), a_0 = qddot_0.
        Node twists given in the State (SceneBuilder.set_velocity, set_rotation_about) that are not those of the
        joint rates are refused in one line, the State left as it was (the joint rates are the unknowns here; the
        nodal formulation would move the bodies with those twists)."""
        nv = 6 * self.model.n_node
        given = state.v.numpy()[:, :nv]
        saved = state.to_numpy() if np.any(given) else None
        self._launch(state, True)
        if saved is None:
            return
        made = state.v.numpy()[:, :nv]
        err = np.abs(made - saved["v"][:, :nv]).max(axis=1)
        bad = np.flatnonzero(err > 1e-9 * (1.0 + np.abs(saved["v"][:, :nv]).max(axis=1)))
        if bad.size:
            state.from_numpy(saved)
            b = int(bad[0])
            node = int(np.argmax(np.abs(made[b] - saved["v"][b, :nv]).reshape(-1, 6).max(axis=1)))
            raise InputError(f"coordinates='joint': the initial twist of node {node} (instance {b}) is not that of "
                             f"the joint rates (differs by {err[b]:.3g}); give the motion as joint rates "
                             "(add_joint(initial_rate=...) or the joint entries of State.v)")

    def step(self, state: State):
        """Advances every non-frozen instance by dt, in place: one kernel launch."""
        self._launch(state, False)

    def evaluate(self, q, qd, qdd, state: State, cq=0.0, cv=0.0):
        """(r, M, dr/dx) at given passive (q, qdot, qddot) (B, ndof) NumPy arrays and state.time (for tests)."""
        m = self.model
        n = max(m.n_jcoord, 1)
        arr = [wp.array(np.asarray(a, dtype=np.float64).reshape(m.batch, -1), dtype=wp.float64, device=m.device)
               for a in (q, qd, qdd)]
        r = wp.zeros((m.batch, n), dtype=wp.float64, device=m.device)
        mm = wp.zeros((m.batch, n, n), dtype=wp.float64, device=m.device)
        jac = wp.zeros((m.batch, n, n), dtype=wp.float64, device=m.device)
        wp.launch(kernels.evaluate, dim=m.batch,
                  inputs=[self.rigid_tree.tree, wp.float64(cq), wp.float64(cv), *arr, state.time, state.joint_force,
                          state.drive_target, state.load_factor],
                  outputs=[self.scratch, r, mm, jac], device=m.device)
        return r.numpy(), mm.numpy(), jac.numpy()


def make_solver(model: Model, options: SolverOptions, coordinates: str | None = None):
    """GeneralizedAlpha (coordinates "nodal", the default) or JointCoordinates ("joint") for the model;
    `coordinates` (if given) overrides options.coordinates."""
    coordinates = options.coordinates if coordinates is None else coordinates
    if coordinates not in COORDINATES:
        raise InputError(f"coordinates must be one of {COORDINATES}, got {coordinates!r}")
    if coordinates == "joint":
        return JointCoordinates(model, options)
    from flexwarp.solver.generalized_alpha import GeneralizedAlpha

    return GeneralizedAlpha(model, options)
