"""Penalty contact with static obstacles (formulation Sec. 13): signed distance of a point to a plane, sphere,
capsule or box (13.1), the C1 penalty normal force with Hunt-Crossley damping (13.2), regularised Coulomb
friction (13.3), and their tangents (13.4), added to the node rows (node and rigid-body contact spheres) or to the
element slots (line contact along a beam element's chord, Gauss points).

A contact point is the centre of a sphere of radius r; its force acts at that centre. Point parameters
`param` = (r [m], k, c [s/m], mu [-], v_s [m/s], delta_0 [m]), vec6. Storage and coefficients: see flexwarp.kernels."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.codes import ShapeKind
from flexwarp.kernels.lie import HALF, ONE, ZERO, mat66d, vec6d

wp.set_module_options({"enable_backward": False})

TINY = wp.constant(wp.float64(1e-300))


@wp.func
def shape_distance(kind: int, hw: wp.mat44d, size: wp.vec3d, p: wp.vec3d):
    """(d, n, H): signed distance of p to the obstacle surface, its gradient n (outward unit normal) and the
    Hessian H = dn/dp (13.1), world frame."""
    rm = lie.rot(hw)
    q = p - lie.pos(hw)
    eye = lie.eye3()
    d = ZERO
    n = wp.vec3d(ZERO, ZERO, ONE)
    hm = wp.mat33d()
    if kind == wp.static(ShapeKind.PLANE.value):
        n = wp.vec3d(rm[0, 2], rm[1, 2], rm[2, 2])
        d = wp.dot(n, q)
    elif kind == wp.static(ShapeKind.SPHERE.value):
        rho = wp.max(wp.length(q), TINY)
        n = q / rho
        d = rho - size[0]
        hm = (eye - wp.outer(n, n)) / rho
    elif kind == wp.static(ShapeKind.CAPSULE.value):
        a = wp.vec3d(rm[0, 2], rm[1, 2], rm[2, 2])
        t = wp.dot(q, a)
        tc = wp.clamp(t, -size[1], size[1])
        qc = q - tc * a
        rho = wp.max(wp.length(qc), TINY)
        n = qc / rho
        d = rho - size[0]
        hm = eye - wp.outer(n, n)
        if wp.abs(t) < size[1]:
            hm = hm - wp.outer(a, a)
        hm = hm / rho
    else:  # box, half extents `size`
        ql = wp.transpose(rm) * q
        ex = wp.vec3d(wp.abs(ql[0]) - size[0], wp.abs(ql[1]) - size[1], wp.abs(ql[2]) - size[2])
        out = wp.vec3d(wp.max(ex[0], ZERO), wp.max(ex[1], ZERO), wp.max(ex[2], ZERO))
        rho = wp.length(out)
        nl = wp.vec3d()
        if rho > ZERO:  # outside: distance to the nearest face, edge or corner
            act = wp.mat33d()
            for k in range(3):
                nl[k] = wp.sign(ql[k]) * out[k] / rho
                if ex[k] > ZERO:
                    act[k, k] = ONE
            d = rho
            hm = rm * ((act - wp.outer(nl, nl)) / rho) * wp.transpose(rm)
        else:  # inside: the nearest face
            km = int(0)
            if ex[1] > ex[km]:
                km = 1
            if ex[2] > ex[km]:
                km = 2
            nl[km] = wp.sign(ql[km])
            d = ex[km]
        n = rm * nl
    return d, n, hm


@wp.func
def point_force(p: wp.vec3d, pdot: wp.vec3d, kind: int, hw: wp.mat44d, size: wp.vec3d, param: vec6d):
    """(hit, f, J_p, J_v): world force on a contact sphere at p moving at pdot (13.2, 13.3) and its derivatives
    df/dp, df/dpdot (13.4); hit = 0 (and zeros) where the penetration delta = r - d is <= 0."""
    f = wp.vec3d()
    jp = wp.mat33d()
    jv = wp.mat33d()
    d, n, hm = shape_distance(kind, hw, size, p)
    delta = param[0] - d
    if delta <= ZERO:
        return 0, f, jp, jv
    k = param[1]
    c = param[2]
    mu = param[3]
    vs = param[4]
    d0 = param[5]
    fn = k * (delta - HALF * d0)  # (13.2), C1 at delta_0
    dfn = k
    if delta < d0:
        fn = HALF * k * delta * delta / d0
        dfn = k * delta / d0
    vn = wp.dot(n, pdot)
    fac = ONE - c * vn  # Hunt-Crossley dissipation (delta_dot = -n . pdot), no pull: clamped at 0
    dfac = -c
    if fac < ZERO:
        fac = ZERO
        dfac = ZERO
    fnor = fn * fac
    vt = pdot - vn * n
    s = wp.sqrt(wp.dot(vt, vt) + vs * vs)
    phi = vt / s
    f = fnor * (n - mu * phi)  # (13.3)
    # (13.4): derivatives
    hp = hm * pdot
    dfnor_dp = -(dfn * fac) * n + (fn * dfac) * hp
    dfnor_dv = (fn * dfac) * n
    dphi = (wp.identity(n=3, dtype=wp.float64) - wp.outer(phi, phi)) / s
    dvt_dp = -(vn * hm + wp.outer(n, hp))
    proj = wp.identity(n=3, dtype=wp.float64) - wp.outer(n, n)
    jp = wp.outer(n - mu * phi, dfnor_dp) + fnor * hm - (mu * fnor) * (dphi * dvt_dp)
    jv = wp.outer(n - mu * phi, dfnor_dv) - (mu * fnor) * (dphi * proj)
    return 1, f, jp, jv


@wp.kernel
def contact_nodes(
    # Model:
    cnode_node: wp.array(dtype=int),
    cnode_start: wp.array(dtype=int),
    point_obstacle: wp.array(dtype=int),
    point_offset: wp.array2d(dtype=wp.vec3d),
    point_param: wp.array2d(dtype=vec6d),
    obstacle_kind: wp.array(dtype=int),
    obstacle_pose: wp.array2d(dtype=wp.mat44d),
    obstacle_size: wp.array2d(dtype=wp.vec3d),
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    v_in: wp.array2d(dtype=wp.float64),
    res_scale: wp.float64,
    k_scale: wp.float64,
    c_scale: wp.float64,
    # Data in/out (node rows, after kernels.nodes):
    resid_io: wp.array2d(dtype=wp.float64),
    diag_io: wp.array2d(dtype=mat66d),
):
    """Contact spheres fixed to a node at body-frame offsets c: force f at p = x + R c, body wrench
    F = [R^T f; c x R^T f] subtracted from the node residual; K = -dF/dxi, C = -dF/dv (13.4)."""
    ic, b = wp.tid()
    if active_in[b] == 0:
        return
    node = cnode_node[ic]
    h = pose_in[b, node]
    rm = lie.rot(h)
    rt = wp.transpose(rm)
    r0 = 6 * node
    u = wp.vec3d(v_in[b, r0], v_in[b, r0 + 1], v_in[b, r0 + 2])
    w = wp.vec3d(v_in[b, r0 + 3], v_in[b, r0 + 4], v_in[b, r0 + 5])
    res = vec6d()
    kk = mat66d()
    cc = mat66d()
    for j in range(cnode_start[ic], cnode_start[ic + 1]):
        o = point_obstacle[j]
        c = point_offset[b % point_offset.shape[0], j]
        vc = u + wp.cross(w, c)
        hit, f, jp, jv = point_force(lie.pos(h) + rm * c, rm * vc, obstacle_kind[o],
                                     obstacle_pose[b % obstacle_pose.shape[0], o],
                                     obstacle_size[b % obstacle_size.shape[0], o],
                                     point_param[b % point_param.shape[0], j])
        if hit == 1:
            fb = rt * f
            ct = lie.skew(c)
            res = res - lie.twist(fb, wp.cross(c, fb))
            a = rt * jp * rm
            bv = rt * jv * rm
            # dfb/dxi = [A, -A c~ - Bv vc~ + fb~], dfb/dv = [Bv, -Bv c~]; F = [I; c~] fb
            dl = -(a * ct) - bv * lie.skew(vc) + lie.skew(fb)
            kk = kk - lie.blocks66(a, dl, ct * a, ct * dl)
            cc = cc - lie.blocks66(bv, -(bv * ct), ct * bv, -(ct * bv * ct))
    for k in range(6):
        resid_io[b, r0 + k] = resid_io[b, r0 + k] + res_scale * res[k]
    diag_io[node, b] = diag_io[node, b] + k_scale * (kk * tan_in[b, node]) + c_scale * cc


@wp.func
def lin_block(a: wp.mat33d, b: wp.mat33d):
    """6x6 block [[a, b], [0, 0]] (a force on the node origin has no moment row)."""
    return lie.blocks66(a, b, wp.mat33d(), wp.mat33d())


@wp.kernel
def contact_elements(
    # Model:
    elem_node: wp.array2d(dtype=int),
    celem_elem: wp.array(dtype=int),
    celem_start: wp.array(dtype=int),
    point_obstacle: wp.array(dtype=int),
    point_s: wp.array(dtype=wp.float64),
    point_weight: wp.array2d(dtype=wp.float64),
    point_param: wp.array2d(dtype=vec6d),
    obstacle_kind: wp.array(dtype=int),
    obstacle_pose: wp.array2d(dtype=wp.mat44d),
    obstacle_size: wp.array2d(dtype=wp.vec3d),
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    tan_in: wp.array2d(dtype=mat66d),
    v_in: wp.array2d(dtype=wp.float64),
    res_scale: wp.float64,
    k_scale: wp.float64,
    c_scale: wp.float64,
    # Data in/out (element slots, after the beam element kernels):
    eres_io: wp.array2d(dtype=vec6d),
    ediag_io: wp.array2d(dtype=mat66d),
    offd_io: wp.array2d(dtype=mat66d),
):
    """Line contact along the chord of an element: Gauss points p = (1 - s) x_A + s x_B, each with weight
    W = w_g L / 2 (13.5); node A gets (1 - s) W f, node B s W f at its origin."""
    ic, b = wp.tid()
    if active_in[b] == 0:
        return
    e = celem_elem[ic]
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    ha = pose_in[b, na]
    hb = pose_in[b, nb]
    ra = lie.rot(ha)
    rb = lie.rot(hb)
    ua = wp.vec3d(v_in[b, 6 * na], v_in[b, 6 * na + 1], v_in[b, 6 * na + 2])
    ub = wp.vec3d(v_in[b, 6 * nb], v_in[b, 6 * nb + 1], v_in[b, 6 * nb + 2])
    xa = lie.pos(ha)
    xb = lie.pos(hb)
    va = ra * ua
    vb = rb * ub
    fa = wp.vec3d()
    fb = wp.vec3d()
    # world-frame sums of w_i w_j J over the points (i, j in {A, B})
    paa = wp.mat33d()
    pab = wp.mat33d()
    pba = wp.mat33d()
    pbb = wp.mat33d()
    vaa = wp.mat33d()
    vab = wp.mat33d()
    vba = wp.mat33d()
    vbb = wp.mat33d()
    for j in range(celem_start[ic], celem_start[ic + 1]):
        o = point_obstacle[j]
        s = point_s[j]
        wt = point_weight[b % point_weight.shape[0], j]
        hit, f, jp, jv = point_force((ONE - s) * xa + s * xb, (ONE - s) * va + s * vb, obstacle_kind[o],
                                     obstacle_pose[b % obstacle_pose.shape[0], o],
                                     obstacle_size[b % obstacle_size.shape[0], o],
                                     point_param[b % point_param.shape[0], j])
        if hit == 1:
            wa = (ONE - s) * wt
            wb = s * wt
            fa = fa + wa * f
            fb = fb + wb * f
            paa = paa + (wa * (ONE - s)) * jp
            pab = pab + (wa * s) * jp
            pba = pba + (wb * (ONE - s)) * jp
            pbb = pbb + (wb * s) * jp
            vaa = vaa + (wa * (ONE - s)) * jv
            vab = vab + (wa * s) * jv
            vba = vba + (wb * (ONE - s)) * jv
            vbb = vbb + (wb * s) * jv
    rat = wp.transpose(ra)
    rbt = wp.transpose(rb)
    fab = rat * fa
    fbb = rbt * fb
    eres_io[2 * e, b] = eres_io[2 * e, b] - res_scale * lie.twist(fab, wp.vec3d())
    eres_io[2 * e + 1, b] = eres_io[2 * e + 1, b] - res_scale * lie.twist(fbb, wp.vec3d())
    # K_ij = -[R_i^T P_ij R_j, -R_i^T V_ij R_j u_j~ + delta_ij (R_i^T f_i)~], C_ij = -[R_i^T V_ij R_j, 0] (13.4)
    sa = lie.skew(ua)
    sb = lie.skew(ub)
    kaa = -lin_block(rat * paa * ra, -(rat * vaa * ra * sa) + lie.skew(fab))
    kab = -lin_block(rat * pab * rb, -(rat * vab * rb * sb))
    kba = -lin_block(rbt * pba * ra, -(rbt * vba * ra * sa))
    kbb = -lin_block(rbt * pbb * rb, -(rbt * vbb * rb * sb) + lie.skew(fbb))
    z = wp.mat33d()
    ta = tan_in[b, na]
    tb = tan_in[b, nb]
    ediag_io[2 * e, b] = ediag_io[2 * e, b] + k_scale * (kaa * ta) - c_scale * lin_block(rat * vaa * ra, z)
    offd_io[2 * e, b] = offd_io[2 * e, b] + k_scale * (kab * tb) - c_scale * lin_block(rat * vab * rb, z)
    offd_io[2 * e + 1, b] = offd_io[2 * e + 1, b] + k_scale * (kba * ta) - c_scale * lin_block(rbt * vba * ra, z)
    ediag_io[2 * e + 1, b] = ediag_io[2 * e + 1, b] + k_scale * (kbb * tb) - c_scale * lin_block(rbt * vbb * rb, z)


@wp.kernel
def node_point_forces(
    # Model:
    point_node: wp.array(dtype=int),
    point_obstacle: wp.array(dtype=int),
    point_offset: wp.array2d(dtype=wp.vec3d),
    point_param: wp.array2d(dtype=vec6d),
    obstacle_kind: wp.array(dtype=int),
    obstacle_pose: wp.array2d(dtype=wp.mat44d),
    obstacle_size: wp.array2d(dtype=wp.vec3d),
    # Data in:
    pose_in: wp.array2d(dtype=wp.mat44d),
    v_in: wp.array2d(dtype=wp.float64),
    # Data out:
    force_out: wp.array2d(dtype=wp.vec3d),
):
    """World force (13.2, 13.3) on each node contact sphere (reporting)."""
    j, b = wp.tid()
    node = point_node[j]
    h = pose_in[b, node]
    rm = lie.rot(h)
    r0 = 6 * node
    u = wp.vec3d(v_in[b, r0], v_in[b, r0 + 1], v_in[b, r0 + 2])
    w = wp.vec3d(v_in[b, r0 + 3], v_in[b, r0 + 4], v_in[b, r0 + 5])
    o = point_obstacle[j]
    c = point_offset[b % point_offset.shape[0], j]
    hit, f, jp, jv = point_force(lie.pos(h) + rm * c, rm * (u + wp.cross(w, c)), obstacle_kind[o],
                                 obstacle_pose[b % obstacle_pose.shape[0], o],
                                 obstacle_size[b % obstacle_size.shape[0], o],
                                 point_param[b % point_param.shape[0], j])
    force_out[b, j] = f


@wp.kernel
def element_point_forces(
    # Model:
    elem_node: wp.array2d(dtype=int),
    point_elem: wp.array(dtype=int),
    point_obstacle: wp.array(dtype=int),
    point_s: wp.array(dtype=wp.float64),
    point_weight: wp.array2d(dtype=wp.float64),
    point_param: wp.array2d(dtype=vec6d),
    obstacle_kind: wp.array(dtype=int),
    obstacle_pose: wp.array2d(dtype=wp.mat44d),
    obstacle_size: wp.array2d(dtype=wp.vec3d),
    # Data in:
    pose_in: wp.array2d(dtype=wp.mat44d),
    v_in: wp.array2d(dtype=wp.float64),
    # Data out:
    force_out: wp.array2d(dtype=wp.vec3d),
):
    """World force W f (13.5) of each Gauss point of the element line contacts (reporting)."""
    j, b = wp.tid()
    e = point_elem[j]
    na = elem_node[e, 0]
    nb = elem_node[e, 1]
    ha = pose_in[b, na]
    hb = pose_in[b, nb]
    s = point_s[j]
    va = lie.rot(ha) * wp.vec3d(v_in[b, 6 * na], v_in[b, 6 * na + 1], v_in[b, 6 * na + 2])
    vb = lie.rot(hb) * wp.vec3d(v_in[b, 6 * nb], v_in[b, 6 * nb + 1], v_in[b, 6 * nb + 2])
    o = point_obstacle[j]
    hit, f, jp, jv = point_force((ONE - s) * lie.pos(ha) + s * lie.pos(hb), (ONE - s) * va + s * vb,
                                 obstacle_kind[o], obstacle_pose[b % obstacle_pose.shape[0], o],
                                 obstacle_size[b % obstacle_size.shape[0], o],
                                 point_param[b % point_param.shape[0], j])
    force_out[b, j] = point_weight[b % point_weight.shape[0], j] * f


@wp.func
def reversal_limit(p: wp.vec3d, pdot: wp.vec3d, dpdot: wp.vec3d, kind: int, hw: wp.mat44d, size: wp.vec3d,
                   param: vec6d):
    """Largest fraction of a Newton step that keeps a sliding contact point from reversing its slip past the
    regularisation zone in one iteration (Sec. 13.4): (|v_t| + v_s) / |dv_t| where the step would land at
    v_t' with v_t' . v_t < 0 and |v_t'| > v_s; 1 otherwise."""
    if param[3] <= ZERO:
        return ONE
    d, n, hm = shape_distance(kind, hw, size, p)
    if param[0] - d <= ZERO:
        return ONE
    vs = param[4]
    vt = pdot - wp.dot(n, pdot) * n
    dvt = dpdot - wp.dot(n, dpdot) * n
    vt1 = vt + dvt
    if wp.dot(vt1, vt) < ZERO and wp.length(vt1) > vs and wp.length(vt) > vs:
        return (wp.length(vt) + vs) / wp.length(dvt)
    return ONE


@wp.kernel
def friction_step_limit(
    # Model:
    elem_node: wp.array2d(dtype=int),
    npoint_node: wp.array(dtype=int),
    npoint_obstacle: wp.array(dtype=int),
    npoint_offset: wp.array2d(dtype=wp.vec3d),
    npoint_param: wp.array2d(dtype=vec6d),
    epoint_elem: wp.array(dtype=int),
    epoint_obstacle: wp.array(dtype=int),
    epoint_s: wp.array(dtype=wp.float64),
    epoint_param: wp.array2d(dtype=vec6d),
    obstacle_kind: wp.array(dtype=int),
    obstacle_pose: wp.array2d(dtype=wp.mat44d),
    obstacle_size: wp.array2d(dtype=wp.vec3d),
    n_npoint: int,
    n_epoint: int,
    n_unknown: int,
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    v_in: wp.array2d(dtype=wp.float64),
    rate: wp.float64,
    # Data in/out:
    sol_io: wp.array2d(dtype=wp.float64),
):
    """Scales the Newton step of an instance (damped Newton) so that no sliding contact point reverses its slip
    beyond the regularisation zone in one iteration (Sec. 13.4); its velocities change by rate * dx."""
    b = wp.tid()
    if active_in[b] == 0:
        return
    sigma = ONE
    op = obstacle_pose.shape[0]
    osz = obstacle_size.shape[0]
    for j in range(n_npoint):
        node = npoint_node[j]
        h = pose_in[b, node]
        rm = lie.rot(h)
        r0 = 6 * node
        c = npoint_offset[b % npoint_offset.shape[0], j]
        u = wp.vec3d(v_in[b, r0], v_in[b, r0 + 1], v_in[b, r0 + 2])
        w = wp.vec3d(v_in[b, r0 + 3], v_in[b, r0 + 4], v_in[b, r0 + 5])
        du = wp.vec3d(sol_io[b, r0], sol_io[b, r0 + 1], sol_io[b, r0 + 2])
        dw = wp.vec3d(sol_io[b, r0 + 3], sol_io[b, r0 + 4], sol_io[b, r0 + 5])
        o = npoint_obstacle[j]
        sigma = wp.min(sigma, reversal_limit(lie.pos(h) + rm * c, rm * (u + wp.cross(w, c)),
                                             rate * (rm * (du + wp.cross(dw, c))), obstacle_kind[o],
                                             obstacle_pose[b % op, o], obstacle_size[b % osz, o],
                                             npoint_param[b % npoint_param.shape[0], j]))
    for j in range(n_epoint):
        e = epoint_elem[j]
        na = elem_node[e, 0]
        nb = elem_node[e, 1]
        ha = pose_in[b, na]
        hb = pose_in[b, nb]
        s = epoint_s[j]
        ra = lie.rot(ha)
        rb = lie.rot(hb)
        va = ra * wp.vec3d(v_in[b, 6 * na], v_in[b, 6 * na + 1], v_in[b, 6 * na + 2])
        vb = rb * wp.vec3d(v_in[b, 6 * nb], v_in[b, 6 * nb + 1], v_in[b, 6 * nb + 2])
        da = ra * wp.vec3d(sol_io[b, 6 * na], sol_io[b, 6 * na + 1], sol_io[b, 6 * na + 2])
        db = rb * wp.vec3d(sol_io[b, 6 * nb], sol_io[b, 6 * nb + 1], sol_io[b, 6 * nb + 2])
        o = epoint_obstacle[j]
        sigma = wp.min(sigma, reversal_limit((ONE - s) * lie.pos(ha) + s * lie.pos(hb), (ONE - s) * va + s * vb,
                                             rate * ((ONE - s) * da + s * db), obstacle_kind[o],
                                             obstacle_pose[b % op, o], obstacle_size[b % osz, o],
                                             epoint_param[b % epoint_param.shape[0], j]))
    if sigma < ONE:
        for i in range(n_unknown):
            sol_io[b, i] = sigma * sol_io[b, i]


# ---- static line-search guard (Sec. 13.6) ----
@wp.func
def trial_point_ok(p0: wp.vec3d, p1: wp.vec3d, kind: int, hw: wp.mat44d, size: wp.vec3d, r: wp.float64):
    """1 where a point may move from p0 to p1 in one static Newton iteration (Sec. 13.6): its signed distance
    changes by no more than its radius r, and no point of the straight path p0 -> p1 (8 samples) puts its centre
    inside the obstacle (d < 0, penetration > r) deeper than it started."""
    d0, n0, h0 = shape_distance(kind, hw, size, p0)
    d1, n1, h1 = shape_distance(kind, hw, size, p1)
    ok = int(1)
    if wp.abs(d1 - d0) > r:
        ok = 0
    for k in range(8):
        t = wp.float64(k + 1) / wp.float64(8.0)
        dk, nk, hk = shape_distance(kind, hw, size, p0 + t * (p1 - p0))
        if dk < ZERO and dk < d0:
            ok = 0
    return ok


@wp.kernel
def static_trial_contact_check(
    # Model:
    elem_node: wp.array2d(dtype=int),
    npoint_node: wp.array(dtype=int),
    npoint_obstacle: wp.array(dtype=int),
    npoint_offset: wp.array2d(dtype=wp.vec3d),
    npoint_param: wp.array2d(dtype=vec6d),
    epoint_elem: wp.array(dtype=int),
    epoint_obstacle: wp.array(dtype=int),
    epoint_s: wp.array(dtype=wp.float64),
    epoint_param: wp.array2d(dtype=vec6d),
    obstacle_kind: wp.array(dtype=int),
    obstacle_pose: wp.array2d(dtype=wp.mat44d),
    obstacle_size: wp.array2d(dtype=wp.vec3d),
    n_npoint: int,
    n_epoint: int,
    # Data in:
    active_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    trial_pose_in: wp.array2d(dtype=wp.mat44d),
    # Data out:
    ok_out: wp.array(dtype=int),
):
    """ok_out[b] = 1 where every contact point of instance b passes trial_point_ok from the state's poses to the
    trial poses of a static line search (Sec. 13.6), else 0 (inactive instances: 1)."""
    b = wp.tid()
    ok = int(1)
    if active_in[b] == 0:
        ok_out[b] = ok
        return
    op = obstacle_pose.shape[0]
    osz = obstacle_size.shape[0]
    for j in range(n_npoint):
        node = npoint_node[j]
        c = npoint_offset[b % npoint_offset.shape[0], j]
        h0 = pose_in[b, node]
        h1 = trial_pose_in[b, node]
        o = npoint_obstacle[j]
        ok = wp.min(ok, trial_point_ok(lie.pos(h0) + lie.rot(h0) * c, lie.pos(h1) + lie.rot(h1) * c,
                                       obstacle_kind[o], obstacle_pose[b % op, o], obstacle_size[b % osz, o],
                                       npoint_param[b % npoint_param.shape[0], j][0]))
    for j in range(n_epoint):
        e = epoint_elem[j]
        na = elem_node[e, 0]
        nb = elem_node[e, 1]
        s = epoint_s[j]
        o = epoint_obstacle[j]
        ok = wp.min(ok, trial_point_ok((ONE - s) * lie.pos(pose_in[b, na]) + s * lie.pos(pose_in[b, nb]),
                                       (ONE - s) * lie.pos(trial_pose_in[b, na]) + s * lie.pos(trial_pose_in[b, nb]),
                                       obstacle_kind[o], obstacle_pose[b % op, o], obstacle_size[b % osz, o],
                                       epoint_param[b % epoint_param.shape[0], j][0]))
    ok_out[b] = ok
