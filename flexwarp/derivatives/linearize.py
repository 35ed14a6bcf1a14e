"""Linearised constrained equations of motion about the current state of every instance (docs/derivatives.md).

About a state (H, q, v, vdot, lambda) the equations r(x, v, vdot, lambda, u) = 0, Phi(x, u) = 0 (formulation
Sec. 5.1) are expanded to first order in the tangent space,

    M dvdot + C dv + K dx + B^T dlambda = F_joint dtau,     B dx = G_drive dq_target,

with dx the right perturbation of every node (H <- H exp(dx~)) and the increments of the passive joint coordinates,
dv, dvdot the perturbations of the body-frame velocities and accelerations at fixed configuration. M, C and the
analytic part of K come from the assembled iteration matrix (solver.newton_system.assemble with one coefficient at
1 and the others at 0, identity tangent operators, dense_matrix). The iteration matrix is quasi-Newton in K: it
leaves out the derivative of the multiplier forces B^T lambda (joints) and, with the consistent inertia, the
derivative of Q(d) in the inertia and gravity forces (formulation Sec. 2.4-2.5, 5.2). linearize adds them by central
differences of exactly those forces, isolated by two assemblies that differ only in them; so K is the full
tangent of the residual.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import warp as wp

from flexwarp import se3np
from flexwarp.derivatives.joint_stiffness import joint_stiffness
from flexwarp.errors import InputError
from flexwarp.kernels.codes import DriveKind
from flexwarp.model import Model, State
from flexwarp.solver.newton_system import assemble, dense_matrix
from flexwarp.solver.workspace import Workspace

MAX_BYTES = 4 * 2**30
"""Host memory the dense matrices of one linearize call may take."""

FD_STEP = 1e-5
"""Central-difference step of the terms the iteration matrix leaves out [m, rad] (error ~ step^2)."""


@dataclass
class Linearization:
    """Linearised equations of B instances about a state (module docstring). Indices: nq = 6 nn + njc unknowns
    (node twists [dU; dtheta] [m, rad] in each node's body frame, then the passive joint coordinates [rad or m]),
    nc = 6 nj constraint rows (log of the joint's relative configuration [m, rad]).

    Attributes:
      M: mass matrix d r / d vdot [kg, kg m, kg m^2], (B, nq, nq) (zero rows and columns of the massless joint
        coordinates).
      C: damping and gyroscopic matrix d r / d v [N s/m, N m s/rad, ...], (B, nq, nq).
      K: tangent stiffness d r / d x at fixed v, vdot, lambda [N/m, N/rad, N m/rad, ...], (B, nq, nq); includes
        gravity, dead loads, the multiplier forces and (about a moving state) the inertia forces.
      B: constraint Jacobian d Phi / d x, (B, nc, nq); B^T multiplies the multipliers in the dynamic rows.
      F_joint: input matrix of the passive joint forces State.joint_force, (B, nq, njc).
      G_drive: input matrix of the target-drive coordinates State.drive_target[..., 0], (B, nc, nt).
      drive_coords: (joint, coordinate) of each column of G_drive, (nt, 2) int.
      F_tendon: input matrix of the tendon tensions State.tendon_tension [1/m, -] (about tensions >= 0),
        (B, nq, n_tendon).
      F_strain: input matrix of the rest-strain inputs State.strain_input [N, N m], (B, nq, n_strain_input).
      residual: r at the state [N, N m], (B, nq) (zero at an equilibrium or on a converged trajectory).
      phi: Phi at the state, (B, nc).
      lam: multipliers at the state [N, N m], (B, nc).
      labels: name of each of the nq unknowns ("node.ux", ..., "joint.q0").
      fd_step: step of the central differences of the omitted terms [m, rad].
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    B: np.ndarray
    F_joint: np.ndarray
    G_drive: np.ndarray
    drive_coords: np.ndarray
    F_tendon: np.ndarray
    F_strain: np.ndarray
    residual: np.ndarray
    phi: np.ndarray
    lam: np.ndarray
    labels: list
    fd_step: float

    @property
    def nq(self) -> int:
        return self.M.shape[1]


class _Probe:
    """Assembles the residual and matrix of every instance at chosen (pose, q, v, vdot, lambda), leaving the
    State untouched (its joint forces, drive targets, time and load factor are read)."""

    def __init__(self, model: Model, state: State):
        self.model, self.state = model, state
        self.ws = Workspace(model)
        self.ws.active.fill_(1)
        self.pose = wp.clone(state.pose)
        self.q, self.v, self.vdot, self.lam = (wp.clone(a) for a in (state.q, state.v, state.vdot, state.lam))
        self.pose0 = state.pose.numpy().copy()
        self.q0 = state.q.numpy().copy()

    def set_config(self, pose=None, q=None):
        self.pose.assign(self.pose0 if pose is None else pose)
        self.q.assign(self.q0 if q is None else q)

    def eval(self, scales=(1.0, 1.0, 0.0, 0.0), zero=(), model=None, state=None, matrix=False):
        """Residual (B, n) (and dense matrix (B, n, n)); `zero` names arrays among v, vdot, lam set to zero."""
        m = model or self.model
        arrs = {k: (self.ws.zeros_lam if k == "lam" else self.ws.zeros_nq) if k in zero else getattr(self, k)
                for k in ("v", "vdot", "lam")}
        assemble(m, self.ws, state or self.state, self.pose, self.ws.identity_tan, self.q, arrs["v"], arrs["vdot"],
                 arrs["lam"], *scales)
        res = self.ws.resid.numpy().copy()
        return (res, dense_matrix(m, self.ws).numpy().copy()) if matrix else res


def _check_size(model: Model):
    need = 8 * model.batch * (5 * model.n * model.n + 2 * model.nq * model.nq)
    if need > MAX_BYTES:
        raise InputError(f"linearize: batch {model.batch} with {model.n} unknowns needs {need / 2**30:.1f} GiB of "
                         f"dense matrices; expected at most {MAX_BYTES / 2**30:.0f} GiB (linearize fewer instances)")


def _fd_columns(probe: _Probe, force, columns, step):
    """Central differences of force() (B, nq) along right perturbations of the given columns (unknown indices);
    returns (B, nq, len(columns))."""
    m = probe.model
    out = np.zeros((m.batch, m.nq, len(columns)))
    for c, col in enumerate(columns):
        vals = []
        for sgn in (1.0, -1.0):
            pose, q = probe.pose0.copy(), probe.q0.copy()
            if col < 6 * m.n_node:
                dx = np.zeros(6)
                dx[col % 6] = sgn * step
                pose[:, col // 6] = pose[:, col // 6] @ se3np.exp(dx)
            else:
                q[:, col - 6 * m.n_node] += sgn * step
            probe.set_config(pose, q)
            vals.append(force())
        out[:, :, c] = (vals[0] - vals[1]) / (2 * step)
    probe.set_config()
    return out


def _omitted_stiffness(probe: _Probe, step):
    """The configuration derivatives the iteration matrix leaves out (module docstring), (B, nq, nq)."""
    m = probe.model
    nq = m.nq
    extra = np.zeros((m.batch, nq, nq))
    if m.n_joint and np.any(probe.lam.numpy()):
        st = probe.state
        extra += joint_stiffness(m, probe.pose, probe.q, probe.lam, st.time, st.drive_target)
    moving = np.any(probe.v.numpy()) or np.any(probe.vdot.numpy())
    if m.inertia == "consistent" and m.n_elem and (moving or np.any(m.gravity)):
        # inertia and gravity forces (the rest cancels exactly) minus the part of their tangent assembled
        still = dataclasses.replace(m, gravity=np.zeros(3))
        inertial = lambda: (probe.eval(zero=("lam",))[:, :nq]  # noqa: E731
                            - probe.eval(zero=("lam", "v", "vdot"), model=still)[:, :nq])
        cols = list(range(6 * m.n_node))
        _, with_g = probe.eval(matrix=True)
        _, without_g = probe.eval(model=still, matrix=True)
        extra[:, :, cols] += _fd_columns(probe, inertial, cols, step) - (with_g - without_g)[:, :nq, cols]
    return extra


def _input_matrices(probe: _Probe, step):
    """F_joint = -dr/dtau (B, nq, njc); G_drive = -dPhi/dq_target (B, nc, nt) and its (joint, coordinate) list."""
    m, st = probe.model, probe.state
    nq = m.nq
    work = st.copy()
    tau0 = st.joint_force.numpy().copy()
    f_joint = np.zeros((m.batch, nq, m.n_jcoord))
    for c in range(m.n_jcoord):  # r is linear in tau
        tau = tau0.copy()
        tau[:, c] += 1.0
        work.joint_force.assign(tau)
        f_joint[:, :, c] = -(probe.eval(state=work)[:, :nq] - probe.eval()[:, :nq])
    work.joint_force.assign(tau0)
    drive = m.joint_drive.numpy()[: m.n_joint]
    ncoord = m.joint_ncoord.numpy()[: m.n_joint]
    coords = [(j, c) for j in range(m.n_joint) if drive[j] == DriveKind.TARGET for c in range(ncoord[j])]
    target0 = st.drive_target.numpy().copy()
    g_drive = np.zeros((m.batch, m.nc, len(coords)))
    for k, (j, c) in enumerate(coords):
        vals = []
        for sgn in (1.0, -1.0):
            tgt = target0.copy()
            tgt[:, 3 * j + c, 0] += sgn * step
            work.drive_target.assign(tgt)
            vals.append(probe.eval(state=work)[:, nq:])
        g_drive[:, :, k] = -(vals[0] - vals[1]) / (2 * step)
    return f_joint, g_drive, np.array(coords, dtype=np.int64).reshape(-1, 2)


def _actuation_matrices(probe: _Probe):
    """F_tendon (B, nq, n_tendon) and F_strain (B, nq, n_strain_input): -dr/du of the tendon tensions and rest-strain
    inputs (issue 13). r is linear in both (a tension acts through a fixed length gradient; an input shifts the
    reference strain), so a unit forward difference is exact up to round-off; forward, because a negative tension
    reads as zero."""
    m, st = probe.model, probe.state
    out = []
    for field, count in (("tendon_tension", m.n_tendon), ("strain_input", m.n_strain_input)):
        mat = np.zeros((m.batch, m.nq, count))
        if count:
            work = st.copy()
            base = getattr(st, field).numpy().copy()
            r0 = probe.eval()[:, : m.nq]
            for c in range(count):
                u = base.copy()
                u[:, c] += 1.0
                getattr(work, field).assign(u)
                mat[:, :, c] = -(probe.eval(state=work)[:, : m.nq] - r0)
        out.append(mat)
    return out


def unknown_labels(model: Model) -> list:
    """Names of the nq unknowns: "<node>.ux", ".uy", ".uz", ".rx", ".ry", ".rz", then "<joint>.q<c>"."""
    nodes = model.names.get("nodes", [f"node{i}" for i in range(model.n_node)])
    joints = model.names.get("joints", [f"joint{j}" for j in range(model.n_joint)])
    out = [f"{nodes[i] if i < len(nodes) else f'node{i}'}.{a}" for i in range(model.n_node)
           for a in ("ux", "uy", "uz", "rx", "ry", "rz")]
    adr, nc = model.joint_coord_adr.numpy()[: model.n_joint], model.joint_ncoord.numpy()[: model.n_joint]
    coord = [""] * model.n_jcoord
    for j in range(model.n_joint):
        for c in range(nc[j] if adr[j] >= 0 else 0):
            coord[adr[j] + c] = f"{joints[j] if j < len(joints) else f'joint{j}'}.q{c}"
    return out + coord


def linearize(model: Model, state: State, fd_step: float = FD_STEP) -> Linearization:
    """Linearised equations of every instance about `state` (Linearization; formulas in the module docstring and
    docs/derivatives.md). The state is not changed."""
    _check_size(model)
    nq = model.nq
    probe = _Probe(model, state)
    res, mat_k = probe.eval((1.0, 1.0, 0.0, 0.0), matrix=True)
    _, mat_m = probe.eval((1.0, 0.0, 1.0, 0.0), matrix=True)
    _, mat_c = probe.eval((1.0, 0.0, 0.0, 1.0), matrix=True)
    stiffness = mat_k[:, :nq, :nq] + _omitted_stiffness(probe, fd_step)
    f_joint, g_drive, coords = _input_matrices(probe, fd_step)
    f_tendon, f_strain = _actuation_matrices(probe)
    return Linearization(
        M=mat_m[:, :nq, :nq], C=mat_c[:, :nq, :nq], K=stiffness, B=mat_k[:, nq:, :nq], F_joint=f_joint,
        G_drive=g_drive, drive_coords=coords, F_tendon=f_tendon, F_strain=f_strain, residual=res[:, :nq],
        phi=res[:, nq:],
        lam=state.lam.numpy()[:, : model.nc].copy(), labels=unknown_labels(model), fd_step=fd_step)
