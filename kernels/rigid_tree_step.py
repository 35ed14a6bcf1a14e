"""Joint-coordinate step of rigid trees (formulation Sec. 15): one fused kernel per step, one thread per instance.

Generalized-alpha (Chung-Hulbert, Sec. 5.1 coefficients) on the passive joint coordinates q of a tree of rigid
bodies (node frames) joined by 0- or 1-coordinate joints; inside the kernel Newton iterations on
M beta' + C_t gamma' + K_t, with M from the composite-rigid-body algorithm and the residual from the recursive
Newton-Euler algorithm (Featherstone 2008), in the body-frame [U; W] spatial algebra of kernels/lie.py. The
C_t, K_t part of the iteration matrix is one directional difference of the residual per coordinate (it only steers
Newton; the converged step is set by the residual). Prescribed coordinates follow kernels.drive_law.
"""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.codes import Status
from flexwarp.kernels.drive_law import drive_eval
from flexwarp.kernels.lie import mat63d, mat66d, vec6d

wp.set_module_options({"enable_backward": False})

MAX_DOF = 8
"""Most passive joint coordinates of a tree (the size of the kernel's local Newton system)."""

BODY_FIXED = 0
BODY_PASSIVE = 1
BODY_DRIVEN = 2
"""Kinds of a body's joint to its parent: rigid (no coordinate), passive coordinate, prescribed coordinate."""

vecD = wp.types.vector(MAX_DOF, wp.float64)
matD = wp.types.matrix((MAX_DOF, MAX_DOF), wp.float64)

FD_REL = wp.constant(wp.float64(1.0e-7))  # relative step of the directional differences (Sec. 15.3)
JACOBIAN_EVERY = wp.constant(2)  # Newton iterations between two evaluations of the iteration matrix


@wp.struct
class Tree:
    """A rigid tree on the Model's arrays (flexwarp.solver.rigid_tree.RigidTree builds it; `*` = 1 or B).

    order: body node indices, parents first, (nb,) int. parent: parent node of each node (-1 ground), (nn,) int.
    joint: joint whose child is the node, (nn,) int. kind: BODY_FIXED/PASSIVE/DRIVEN, (nn,) int. dof: passive
    coordinate index of the node's joint (-1 if none), (nn,) int. The rest are the Model's fields of the same name.
    """

    order: wp.array(dtype=int)
    parent: wp.array(dtype=int)
    joint: wp.array(dtype=int)
    kind: wp.array(dtype=int)
    dof: wp.array(dtype=int)
    n_body: int
    n_dof: int
    gravity: wp.vec3d
    joint_drive: wp.array(dtype=int)
    frame_parent: wp.array2d(dtype=wp.mat44d)
    frame_child: wp.array2d(dtype=wp.mat44d)
    axes: wp.array2d(dtype=mat63d)
    damping: wp.array2d(dtype=wp.vec3d)
    stiffness: wp.array2d(dtype=wp.vec3d)
    rest: wp.array2d(dtype=wp.vec3d)
    drive_params: wp.array2d(dtype=wp.vec4d)
    node_mass: wp.array2d(dtype=mat66d)
    node_load: wp.array2d(dtype=vec6d)


@wp.struct
class Scratch:
    """Per-instance work arrays, all (nn, B): joint values (q, qdot, qddot) of each body's joint, relative pose
    G = H_parent^-1 H, world pose H, motion axis S (body frame), twist V, acceleration A (gravity included by the
    base-acceleration trick), body wrench F, composite inertia; per instance (B,) the iteration matrix kept from the
    last step and the c_q it was made with."""

    jq: wp.array2d(dtype=wp.vec3d)
    rel: wp.array2d(dtype=wp.mat44d)
    pose: wp.array2d(dtype=wp.mat44d)
    axis: wp.array2d(dtype=vec6d)
    vel: wp.array2d(dtype=vec6d)
    acc: wp.array2d(dtype=vec6d)
    frc: wp.array2d(dtype=vec6d)
    ic: wp.array2d(dtype=mat66d)
    jac: wp.array(dtype=matD)
    jac_cq: wp.array(dtype=wp.float64)


# ---- spatial algebra in the [U; W] body-frame convention (Sec. 1, 15.1) ----
@wp.func
def ad_inv_apply(g: wp.mat44d, x: vec6d):
    """Ad_{G^-1} x: a parent-frame twist in the child frame, [R^T (u - p x w); R^T w]."""
    rt = wp.transpose(lie.rot(g))
    w = lie.ang(x)
    return lie.twist(rt * (lie.lin(x) - wp.cross(lie.pos(g), w)), rt * w)


@wp.func
def ad_inv_t_apply(g: wp.mat44d, f: vec6d):
    """Ad_{G^-1}^T f: a child-frame wrench in the parent frame, [R f; p x R f + R n]."""
    r = lie.rot(g)
    rf = r * lie.lin(f)
    return lie.twist(rf, wp.cross(lie.pos(g), rf) + r * lie.ang(f))


@wp.func
def ad_apply(v: vec6d, x: vec6d):
    """ad_V x = [w x u_x + u x w_x; w x w_x]."""
    w = lie.ang(v)
    return lie.twist(wp.cross(w, lie.lin(x)) + wp.cross(lie.lin(v), lie.ang(x)), wp.cross(w, lie.ang(x)))


@wp.func
def ad_t_apply(v: vec6d, f: vec6d):
    """ad_V^T f = [-w x f; -u x f - w x n]."""
    w = lie.ang(v)
    fl = lie.lin(f)
    return lie.twist(-wp.cross(w, fl), -wp.cross(lie.lin(v), fl) - wp.cross(w, lie.ang(f)))


@wp.func
def joint_exp(a: vec6d, q: wp.float64):
    """exp(A q) of a one-coordinate joint about/along its local z: A = (0, 0, a_z, 0, 0, w_z) (Sec. 4.1)."""
    c = wp.cos(a[5] * q)
    s = wp.sin(a[5] * q)
    z = lie.ZERO
    return wp.mat44d(c, -s, z, z, s, c, z, z, z, z, lie.ONE, a[2] * q, z, z, z, lie.ONE)


@wp.func
def axis_column(m: mat63d):
    return vec6d(m[0, 0], m[1, 0], m[2, 0], m[3, 0], m[4, 0], m[5, 0])


# ---- the tree algorithms (Sec. 15.2) ----
@wp.func
def load_joint_values(t: Tree, s: Scratch, b: int, q: vecD, qd: vecD, qdd: vecD, time: wp.float64,
                      drive_target: wp.array2d(dtype=wp.vec3d)):
    """(q, qdot, qddot) of every body's joint: passive from the unknowns, prescribed from the drive law at time."""
    for k in range(t.n_body):
        i = t.order[k]
        kind = t.kind[i]
        val = wp.vec3d()
        if kind == BODY_PASSIVE:
            d = t.dof[i]
            val = wp.vec3d(q[d], qd[d], qdd[d])
        elif kind == BODY_DRIVEN:
            j = t.joint[i]
            p = t.drive_params[b % t.drive_params.shape[0], 3 * j]
            dq, dqd, dqdd = drive_eval(t.joint_drive[j], p, time, drive_target[b, 3 * j])
            val = wp.vec3d(dq, dqd, dqdd)
        s.jq[i, b] = val


@wp.func
def kinematics(t: Tree, s: Scratch, b: int):
    """Relative and world poses, motion axes S = Ad_{C_B} A and twists V = Ad_{G^-1} V_parent + S qdot."""
    bf = b % t.frame_parent.shape[0]
    for k in range(t.n_body):
        i = t.order[k]
        j = t.joint[i]
        cb = t.frame_child[bf, j]
        a = axis_column(t.axes[b % t.axes.shape[0], j])
        jq = s.jq[i, b]
        g = t.frame_parent[bf, j] * joint_exp(a, jq[0]) * lie.se3_inv(cb)
        sv = lie.adjoint(cb) * a
        p = t.parent[i]
        vp = vec6d()
        hp = wp.identity(4, wp.float64)
        if p >= 0:
            vp = s.vel[p, b]
            hp = s.pose[p, b]
        s.rel[i, b] = g
        s.pose[i, b] = hp * g
        s.axis[i, b] = sv
        s.vel[i, b] = ad_inv_apply(g, vp) + sv * jq[1]


@wp.func
def rnea(t: Tree, s: Scratch, b: int, load_factor: wp.float64):
    """Recursive Newton-Euler: A = Ad_{G^-1} A_parent + S qddot + ad_V S qdot (A_ground = [-g; 0]),
    F = M A - ad_V^T M V - F_load, then F_parent += Ad_{G^-1}^T F (leaves first)."""
    bm = b % t.node_mass.shape[0]
    bl = b % t.node_load.shape[0]
    ground = lie.twist(-t.gravity, wp.vec3d())
    for k in range(t.n_body):
        i = t.order[k]
        p = t.parent[i]
        ap = ground
        if p >= 0:
            ap = s.acc[p, b]
        jq = s.jq[i, b]
        sv = s.axis[i, b]
        v = s.vel[i, b]
        a = ad_inv_apply(s.rel[i, b], ap) + sv * jq[2] + ad_apply(v, sv * jq[1])
        s.acc[i, b] = a
        m = t.node_mass[bm, i]
        f = m * a - ad_t_apply(v, m * v)
        fl = t.node_load[bl, i]
        if wp.length_sq(fl) > lie.ZERO:  # dead load, inertial frame -> body frame
            rt = wp.transpose(lie.rot(s.pose[i, b]))
            f = f - load_factor * lie.twist(rt * lie.lin(fl), rt * lie.ang(fl))
        s.frc[i, b] = f
    for k in range(t.n_body - 1, -1, -1):
        i = t.order[k]
        p = t.parent[i]
        if p >= 0:
            s.frc[p, b] = s.frc[p, b] + ad_inv_t_apply(s.rel[i, b], s.frc[i, b])


@wp.func
def crba(t: Tree, s: Scratch, b: int):
    """Composite-rigid-body mass matrix of the passive coordinates: I^c = M + sum Ad^T I^c_child Ad,
    M_ij = S_i^T (Ad^T ...) I^c_j S_j along the path to the root."""
    bm = b % t.node_mass.shape[0]
    for k in range(t.n_body):
        i = t.order[k]
        s.ic[i, b] = t.node_mass[bm, i]
    for k in range(t.n_body - 1, -1, -1):
        i = t.order[k]
        p = t.parent[i]
        if p >= 0:
            x = lie.adjoint(lie.se3_inv(s.rel[i, b]))
            s.ic[p, b] = s.ic[p, b] + wp.transpose(x) * s.ic[i, b] * x
    mm = matD()
    for k in range(t.n_body):
        i = t.order[k]
        d = t.dof[i]
        if d >= 0:
            f = s.ic[i, b] * s.axis[i, b]
            mm[d, d] = wp.dot(s.axis[i, b], f)
            j = i
            while t.parent[j] >= 0:
                f = ad_inv_t_apply(s.rel[j, b], f)
                j = t.parent[j]
                dj = t.dof[j]
                if dj >= 0:
                    val = wp.dot(s.axis[j, b], f)
                    mm[d, dj] = val
                    mm[dj, d] = val
    return mm


@wp.func
def residual(t: Tree, s: Scratch, b: int, q: vecD, qd: vecD, qdd: vecD, time: wp.float64, load_factor: wp.float64,
             joint_force: wp.array2d(dtype=wp.float64), drive_target: wp.array2d(dtype=wp.vec3d)):
    """r = S^T F + c qdot + k (q - q_rest) - tau of each passive coordinate (Sec. 15.2, the joint rows of Sec. 4)."""
    load_joint_values(t, s, b, q, qd, qdd, time, drive_target)
    kinematics(t, s, b)
    rnea(t, s, b, load_factor)
    r = vecD()
    bj = b % t.damping.shape[0]
    for k in range(t.n_body):
        i = t.order[k]
        d = t.dof[i]
        if d >= 0:
            j = t.joint[i]
            spring = t.stiffness[b % t.stiffness.shape[0], j][0] * (q[d] - t.rest[b % t.rest.shape[0], j][0])
            r[d] = wp.dot(s.axis[i, b], s.frc[i, b]) + t.damping[bj, j][0] * qd[d] + spring - joint_force[b, d]
    return r


@wp.func
def iteration_matrix(t: Tree, s: Scratch, b: int, q: vecD, qd: vecD, x: vecD, r: vecD, cq: wp.float64,
                     cv: wp.float64, time: wp.float64, load_factor: wp.float64,
                     joint_force: wp.array2d(dtype=wp.float64), drive_target: wp.array2d(dtype=wp.vec3d)):
    """dr/dx = M + cv C_t + cq K_t (Sec. 15.3): M from crba (on the kinematics residual() left), the rest column by
    column from (r(q + cq e eps, qd + cv e eps) - r) / eps."""
    n = t.n_dof
    jac = crba(t, s, b)
    if cq == lie.ZERO and cv == lie.ZERO:
        return jac
    for c in range(n):
        eps = FD_REL * (lie.ONE + wp.abs(x[c]))
        qp = q
        qdp = qd
        qp[c] = q[c] + cq * eps
        qdp[c] = qd[c] + cv * eps
        rp = residual(t, s, b, qp, qdp, x, time, load_factor, joint_force, drive_target)
        for rrow in range(n):
            jac[rrow, c] = jac[rrow, c] + (rp[rrow] - r[rrow]) / eps
    return jac


@wp.func
def lu_solve(a: matD, rhs: vecD, n: int):
    """x with a x = rhs by Gaussian elimination with partial pivoting; ok = 0 when a pivot vanishes."""
    x = rhs
    ok = int(1)
    for c in range(n):
        piv = c
        big = wp.abs(a[c, c])
        for rrow in range(c + 1, n):
            if wp.abs(a[rrow, c]) > big:
                big = wp.abs(a[rrow, c])
                piv = rrow
        if not (big > lie.ZERO):
            ok = 0
            return x, ok
        if piv != c:
            for k in range(n):
                tmp = a[c, k]
                a[c, k] = a[piv, k]
                a[piv, k] = tmp
            tmp = x[c]
            x[c] = x[piv]
            x[piv] = tmp
        for rrow in range(c + 1, n):
            f = a[rrow, c] / a[c, c]
            for k in range(c, n):
                a[rrow, k] = a[rrow, k] - f * a[c, k]
            x[rrow] = x[rrow] - f * x[c]
    for c in range(n - 1, -1, -1):
        acc = x[c]
        for k in range(c + 1, n):
            acc = acc - a[c, k] * x[k]
        x[c] = acc / a[c, c]
    return x, ok


@wp.func
def write_outputs(t: Tree, s: Scratch, b: int, n_node: int, pose_out: wp.array2d(dtype=wp.mat44d),
                  v_out: wp.array2d(dtype=wp.float64), vdot_out: wp.array2d(dtype=wp.float64)):
    """Node poses, body twists and accelerations (gravity's base acceleration taken out: A + [R^T g; 0])."""
    for k in range(t.n_body):
        i = t.order[k]
        h = s.pose[i, b]
        pose_out[b, i] = h
        v = s.vel[i, b]
        a = s.acc[i, b] + lie.twist(wp.transpose(lie.rot(h)) * t.gravity, wp.vec3d())
        for c in range(6):
            v_out[b, 6 * i + c] = v[c]
            vdot_out[b, 6 * i + c] = a[c]


@wp.func
def converged(dx: vecD, q: vecD, q_n: vecD, n: int, cq: wp.float64, atol: wp.float64, rtol: wp.float64):
    """sqrt(mean (cq dx_i / (atol + rtol |q_i - q_n,i|))^2) < 1: GeneralizedAlpha's increment test (Sec. 5.2)."""
    acc = wp.float64(0.0)
    for c in range(n):
        w = cq * dx[c] / (atol + rtol * wp.abs(q[c] - q_n[c]))
        acc = acc + w * w
    return wp.sqrt(acc / wp.float64(wp.max(n, 1))) < lie.ONE


@wp.kernel
def step(
    # Model:
    tree: Tree,
    n_node: int,
    h: wp.float64,
    alpha_m: wp.float64,
    alpha_f: wp.float64,
    gamma: wp.float64,
    beta: wp.float64,
    init: int,
    max_iter: int,
    atol: wp.float64,
    rtol: wp.float64,
    # Data in:
    joint_force_in: wp.array2d(dtype=wp.float64),
    drive_target_in: wp.array2d(dtype=wp.vec3d),
    load_factor_in: wp.array(dtype=wp.float64),
    # Data in/out:
    scratch: Scratch,
    pose_io: wp.array2d(dtype=wp.mat44d),
    q_io: wp.array2d(dtype=wp.float64),
    v_io: wp.array2d(dtype=wp.float64),
    vdot_io: wp.array2d(dtype=wp.float64),
    a_io: wp.array2d(dtype=wp.float64),
    time_io: wp.array(dtype=wp.float64),
    status_io: wp.array(dtype=int),
    frozen_io: wp.array(dtype=int),
    fail_time_io: wp.array(dtype=wp.float64),
    newton_iters_io: wp.array(dtype=int),
):
    """One generalized-alpha step of one instance (Sec. 15.3); init = 1 with h = 0 gives the initial accelerations
    M qddot_0 = -r(q_0, qdot_0, 0) and a_0 = qddot_0. A failed instance is frozen at its last good state."""
    b = wp.tid()
    if frozen_io[b] != 0:
        return
    n = tree.n_dof
    off = 6 * n_node
    q_n = vecD()
    qd_n = vecD()
    x = vecD()
    a_star = vecD()
    for c in range(n):
        q_n[c] = q_io[b, c]
        qd_n[c] = v_io[b, off + c]
        x[c] = vdot_io[b, off + c]
        a_star[c] = (alpha_f * x[c] - alpha_m * a_io[b, off + c]) / (lie.ONE - alpha_m)
    q_p = vecD()
    qd_p = vecD()
    for c in range(n):
        an = a_io[b, off + c]
        q_p[c] = q_n[c] + h * qd_n[c] + h * h * ((lie.HALF - beta) * an + beta * a_star[c])
        qd_p[c] = qd_n[c] + h * ((lie.ONE - gamma) * an + gamma * a_star[c])
    ratio = (lie.ONE - alpha_f) / (lie.ONE - alpha_m)
    cq = h * h * beta * ratio
    cv = h * gamma * ratio
    t1 = time_io[b] + h
    lf = load_factor_in[b]
    status = int(wp.static(Status.OK.value))
    iters = int(0)
    if n > 0:
        status = int(wp.static(Status.NOT_CONVERGED.value))
        jac = scratch.jac[b]
        # the matrix of the last step is kept unless it was made for another h or needed more than 2 iterations
        stale = init != 0 or newton_iters_io[b] > 2 or scratch.jac_cq[b] != cq
        for it in range(max_iter):
            q = q_p + cq * x
            qd = qd_p + cv * x
            r = residual(tree, scratch, b, q, qd, x, t1, lf, joint_force_in, drive_target_in)
            if (it == 0 and stale) or (it > 0 and it % JACOBIAN_EVERY == 0):  # the converged x depends on r only
                jac = iteration_matrix(tree, scratch, b, q, qd, x, r, cq, cv, t1, lf, joint_force_in,
                                       drive_target_in)
                scratch.jac[b] = jac
                scratch.jac_cq[b] = cq
            dx, ok = lu_solve(jac, -r, n)
            iters = it + 1
            if ok == 0:
                status = int(wp.static(Status.SINGULAR.value))
                break
            x = x + dx
            if not wp.isfinite(wp.dot(x, x)):
                status = int(wp.static(Status.NONFINITE.value))
                break
            if converged(dx, q_p + cq * x, q_n, n, cq, atol, rtol) or init != 0:
                status = int(wp.static(Status.OK.value))
                break
    newton_iters_io[b] = iters
    if status != wp.static(Status.OK.value):
        status_io[b] = status
        frozen_io[b] = 1
        fail_time_io[b] = t1
        return
    q = q_p + cq * x
    qd = qd_p + cv * x
    residual(tree, scratch, b, q, qd, x, t1, lf, joint_force_in, drive_target_in)  # final kinematics
    write_outputs(tree, scratch, b, n_node, pose_io, v_io, vdot_io)
    for c in range(n):
        q_io[b, c] = q[c]
        v_io[b, off + c] = qd[c]
        vdot_io[b, off + c] = x[c]
        if init != 0:
            a_io[b, off + c] = x[c]
        else:
            a_io[b, off + c] = a_star[c] + ratio * x[c]
    time_io[b] = t1


@wp.kernel
def evaluate(
    # Model:
    tree: Tree,
    cq: wp.float64,
    cv: wp.float64,
    # Data in:
    q_in: wp.array2d(dtype=wp.float64),
    qd_in: wp.array2d(dtype=wp.float64),
    qdd_in: wp.array2d(dtype=wp.float64),
    time_in: wp.array(dtype=wp.float64),
    joint_force_in: wp.array2d(dtype=wp.float64),
    drive_target_in: wp.array2d(dtype=wp.vec3d),
    load_factor_in: wp.array(dtype=wp.float64),
    # Data out:
    scratch: Scratch,
    r_out: wp.array2d(dtype=wp.float64),
    mass_out: wp.array3d(dtype=wp.float64),
    jac_out: wp.array3d(dtype=wp.float64),
):
    """Residual r(q, qdot, qddot), CRBA mass matrix and iteration matrix M + cv C_t + cq K_t at given values (the
    tests check them against finite differences and an independent Lagrange model)."""
    b = wp.tid()
    n = tree.n_dof
    q = vecD()
    qd = vecD()
    x = vecD()
    for c in range(n):
        q[c] = q_in[b, c]
        qd[c] = qd_in[b, c]
        x[c] = qdd_in[b, c]
    r = residual(tree, scratch, b, q, qd, x, time_in[b], load_factor_in[b], joint_force_in, drive_target_in)
    mm = crba(tree, scratch, b)
    jac = iteration_matrix(tree, scratch, b, q, qd, x, r, cq, cv, time_in[b], load_factor_in[b], joint_force_in,
                           drive_target_in)
    for i in range(n):
        r_out[b, i] = r[i]
        for j in range(n):
            mass_out[b, i, j] = mm[i, j]
            jac_out[b, i, j] = jac[i, j]
