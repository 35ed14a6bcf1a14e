"""Lie-group generalized-alpha step kernels (Bruls, Cardona, Arnold 2012; formulation Sec. 5.2): predictor,
configuration update, Newton update, convergence test, begin/end of a step, commit, and the retry of a failed
first solve from a conservative predictor (Sec. 5.6)."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.arrays import read6
from flexwarp.kernels.codes import Status
from flexwarp.kernels.lie import mat66d

wp.set_module_options({"enable_backward": False})

@wp.kernel
def predict(
    # Data in:
    active_in: wp.array(dtype=int),
    v_n_in: wp.array2d(dtype=wp.float64),
    vdot_n_in: wp.array2d(dtype=wp.float64),
    a_n_in: wp.array2d(dtype=wp.float64),
    h: wp.float64,
    alpha_m: wp.float64,
    alpha_f: wp.float64,
    gamma: wp.float64,
    beta: wp.float64,
    # Data out:
    v_out: wp.array2d(dtype=wp.float64),
    vdot_out: wp.array2d(dtype=wp.float64),
    a_star_out: wp.array2d(dtype=wp.float64),
    dq_out: wp.array2d(dtype=wp.float64),
):
    """Step 1 of Sec. 5.2: vdot = 0, a* = (alpha_f vdot_n - alpha_m a_n)/(1 - alpha_m), v and Dq predictors."""
    b, i = wp.tid()
    if active_in[b] == 0:
        return
    an = a_n_in[b, i]
    a = (alpha_f * vdot_n_in[b, i] - alpha_m * an) / (lie.ONE - alpha_m)
    vn = v_n_in[b, i]
    vdot_out[b, i] = lie.ZERO
    a_star_out[b, i] = a
    v_out[b, i] = vn + h * (lie.ONE - gamma) * an + h * gamma * a
    dq_out[b, i] = vn + h * (lie.HALF - beta) * an + h * beta * a


@wp.kernel
def retry_predict(
    # Data in:
    frozen_in: wp.array(dtype=int),
    status_in: wp.array(dtype=int),
    v_n_in: wp.array2d(dtype=wp.float64),
    vdot_n_in: wp.array2d(dtype=wp.float64),
    a_n_in: wp.array2d(dtype=wp.float64),
    h: wp.float64,
    alpha_m: wp.float64,
    alpha_f: wp.float64,
    gamma: wp.float64,
    beta: wp.float64,
    # Data out:
    v_out: wp.array2d(dtype=wp.float64),
    vdot_out: wp.array2d(dtype=wp.float64),
    a_star_out: wp.array2d(dtype=wp.float64),
    dq_out: wp.array2d(dtype=wp.float64),
    n_active_out: wp.array(dtype=int),
):
    """Sec. 5.6, (5.12): for the instances whose Newton solve of this step failed, the conservative start
    Dq = v_n, with a_(n+1), v, vdot from the same linear relations as (5.4)-(5.6). Resets the active count."""
    b, i = wp.tid()
    if b == 0 and i == 0:
        n_active_out[0] = 0
    if frozen_in[b] != 0 or status_in[b] == wp.static(Status.OK.value):
        return
    an = a_n_in[b, i]
    a = (alpha_f * vdot_n_in[b, i] - alpha_m * an) / (lie.ONE - alpha_m)
    a1 = -(lie.HALF - beta) / beta * an
    vn = v_n_in[b, i]
    a_star_out[b, i] = a
    vdot_out[b, i] = (a1 - a) * (lie.ONE - alpha_m) / (lie.ONE - alpha_f)
    v_out[b, i] = vn + h * (lie.ONE - gamma) * an + h * gamma * a1
    dq_out[b, i] = vn


@wp.kernel
def retry_begin(
    # Data in:
    frozen_in: wp.array(dtype=int),
    lam_in: wp.array2d(dtype=wp.float64),
    # Data in/out:
    active_io: wp.array(dtype=int),
    status_io: wp.array(dtype=int),
    iters_io: wp.array(dtype=int),
    iters_first_io: wp.array(dtype=int),
    lam_io: wp.array2d(dtype=wp.float64),
    n_active_io: wp.array(dtype=int),
):
    """Sec. 5.6: re-activates the instances that failed this step's first Newton solve (once per step), with
    lambda_n and a fresh iteration budget; iters_first keeps the iterations of the first attempt."""
    b = wp.tid()
    if frozen_in[b] != 0:
        return
    if status_io[b] == wp.static(Status.OK.value):
        iters_first_io[b] = 0
        return
    iters_first_io[b] = iters_io[b]
    iters_io[b] = 0
    status_io[b] = wp.static(Status.OK.value)
    active_io[b] = 1
    for i in range(lam_in.shape[1]):
        lam_io[b, i] = lam_in[b, i]
    wp.atomic_add(n_active_io, 0, 1)


@wp.kernel
def limit_retry_increment(
    # Data in:
    active_in: wp.array(dtype=int),
    iters_first_in: wp.array(dtype=int),
    n_node: int,
    max_rotation: wp.float64,
    # Data in/out:
    sol_io: wp.array2d(dtype=wp.float64),
):
    """Sec. 5.6, (5.13): in a retried solve only, the whole increment of an instance is scaled by
    min(1, max_rotation / max_i |dx_i,W|) (the node rotation increments); first attempts are untouched."""
    b = wp.tid()
    if active_in[b] == 0 or iters_first_in[b] == 0:
        return
    largest = wp.float64(0.0)
    for i in range(n_node):
        w = wp.vec3d(sol_io[b, 6 * i + 3], sol_io[b, 6 * i + 4], sol_io[b, 6 * i + 5])
        largest = wp.max(largest, wp.length(w))
    if largest > max_rotation:
        scale = max_rotation / largest
        for k in range(sol_io.shape[1]):
            sol_io[b, k] = sol_io[b, k] * scale


@wp.kernel
def configure(
    # Data in:
    active_in: wp.array(dtype=int),
    pose_n_in: wp.array2d(dtype=wp.mat44d),
    q_n_in: wp.array2d(dtype=wp.float64),
    dq_in: wp.array2d(dtype=wp.float64),
    h: wp.float64,
    n_node: int,
    # Data out:
    pose_out: wp.array2d(dtype=wp.mat44d),
    tan_out: wp.array2d(dtype=mat66d),
    q_out: wp.array2d(dtype=wp.float64),
):
    """q_{n+1} = q_n o exp(h Dq): H = H_n exp(h Dq_i), T_i = T_SE3(h Dq_i); vector coordinates q += h Dq."""
    b, i = wp.tid()
    if active_in[b] == 0:
        return
    if i < n_node:
        x = h * read6(dq_in, b, 6 * i)
        pose_out[b, i] = pose_n_in[b, i] * lie.se3_exp(x)
        tan_out[b, i] = lie.se3_tan(x)
    else:
        k = i - n_node
        q_out[b, k] = q_n_in[b, k] + h * dq_in[b, 6 * n_node + k]


@wp.kernel
def newton_update(
    # Data in:
    active_in: wp.array(dtype=int),
    sol_in: wp.array2d(dtype=wp.float64),
    h: wp.float64,
    beta_p: wp.float64,
    gamma_p: wp.float64,
    lam_scale: wp.float64,
    nq: int,
    # Data out:
    dq_out: wp.array2d(dtype=wp.float64),
    v_out: wp.array2d(dtype=wp.float64),
    vdot_out: wp.array2d(dtype=wp.float64),
    lam_out: wp.array2d(dtype=wp.float64),
):
    """Dq += dx/h, v += gamma' dx, vdot += beta' dx, lambda += dy/s (Sec. 5.2, scaled unknowns Sec. 4.3)."""
    b, i = wp.tid()
    if active_in[b] == 0:
        return
    x = sol_in[b, i]
    if i < nq:
        dq_out[b, i] = dq_out[b, i] + x / h
        v_out[b, i] = v_out[b, i] + gamma_p * x
        vdot_out[b, i] = vdot_out[b, i] + beta_p * x
    else:
        lam_out[b, i - nq] = lam_out[b, i - nq] + x * lam_scale


@wp.kernel
def convergence(
    # Data in:
    sol_in: wp.array2d(dtype=wp.float64),
    dq_in: wp.array2d(dtype=wp.float64),
    h: wp.float64,
    nq: int,
    atol: wp.float64,
    rtol: wp.float64,
    max_iter: int,
    # Data in/out:
    active_io: wp.array(dtype=int),
    status_io: wp.array(dtype=int),
    iters_io: wp.array(dtype=int),
    n_active_io: wp.array(dtype=int),
):
    """Weighted increment norm sqrt(mean (dx_i / (atol + rtol |h Dq_i|))^2) < 1 (Arnold & Hante 2017).
    Counts the instances still iterating into n_active_io[0] (reset by reset_count)."""
    b = wp.tid()
    if active_io[b] == 0:
        return
    iteration = iters_io[b]
    iters_io[b] = iteration + 1
    if status_io[b] != wp.static(Status.OK.value):
        active_io[b] = 0
        return
    s = wp.float64(0.0)
    finite = int(1)
    for i in range(nq):
        x = sol_in[b, i]
        if not wp.isfinite(x):
            finite = 0
        w = x / (atol + rtol * wp.abs(h * dq_in[b, i]))
        s = s + w * w
    for i in range(nq, sol_in.shape[1]):
        if not wp.isfinite(sol_in[b, i]):
            finite = 0
    if finite == 0:
        status_io[b] = wp.static(Status.NONFINITE.value)
        active_io[b] = 0
        return
    if wp.sqrt(s / wp.float64(nq)) < lie.ONE:
        active_io[b] = 0
    elif iteration + 1 >= max_iter:
        status_io[b] = wp.static(Status.NOT_CONVERGED.value)
        active_io[b] = 0
    else:
        wp.atomic_add(n_active_io, 0, 1)


@wp.kernel
def reset_count(
    # Data out:
    n_active_out: wp.array(dtype=int),
):
    n_active_out[0] = 0


@wp.kernel
def begin_step(
    # Data in:
    frozen_in: wp.array(dtype=int),
    lam_in: wp.array2d(dtype=wp.float64),
    q_in: wp.array2d(dtype=wp.float64),
    # Data out:
    active_out: wp.array(dtype=int),
    status_out: wp.array(dtype=int),
    iters_out: wp.array(dtype=int),
    lam_out: wp.array2d(dtype=wp.float64),
    q_out: wp.array2d(dtype=wp.float64),
    n_active_out: wp.array(dtype=int),
    iters_first_out: wp.array(dtype=int),
):
    """Activates the non-frozen instances; the predictor keeps lambda_n and q_n; no instance is retrying."""
    b = wp.tid()
    act = 1 - frozen_in[b]
    active_out[b] = act
    status_out[b] = wp.static(Status.OK.value)
    iters_out[b] = 0
    iters_first_out[b] = 0
    if b == 0:
        n_active_out[0] = 1
    for i in range(lam_in.shape[1]):
        lam_out[b, i] = lam_in[b, i]
    for i in range(q_in.shape[1]):
        q_out[b, i] = q_in[b, i]


@wp.kernel
def end_step(
    # Data in:
    status_in: wp.array(dtype=int),
    iters_in: wp.array(dtype=int),
    iters_first_in: wp.array(dtype=int),
    time_in: wp.array(dtype=wp.float64),
    h: wp.float64,
    # Data in/out (state):
    frozen_io: wp.array(dtype=int),
    status_io: wp.array(dtype=int),
    fail_time_io: wp.array(dtype=wp.float64),
    newton_iters_out: wp.array(dtype=int),
):
    """Flags and freezes the instances that failed this step (they keep their last good state); the iteration
    count includes a retried first attempt (Sec. 5.6)."""
    b = wp.tid()
    if frozen_io[b] != 0:
        return
    newton_iters_out[b] = iters_in[b] + iters_first_in[b]
    st = status_in[b]
    if st != wp.static(Status.OK.value):
        status_io[b] = st
        frozen_io[b] = 1
        fail_time_io[b] = time_in[b] + h


@wp.kernel
def commit(
    # Data in:
    status_in: wp.array(dtype=int),
    pose_in: wp.array2d(dtype=wp.mat44d),
    q_in: wp.array2d(dtype=wp.float64),
    v_in: wp.array2d(dtype=wp.float64),
    vdot_in: wp.array2d(dtype=wp.float64),
    a_star_in: wp.array2d(dtype=wp.float64),
    lam_in: wp.array2d(dtype=wp.float64),
    frozen_in: wp.array(dtype=int),
    a_coef: wp.float64,
    h: wp.float64,
    n_node: int,
    nq: int,
    # Data out (state):
    pose_out: wp.array2d(dtype=wp.mat44d),
    q_out: wp.array2d(dtype=wp.float64),
    v_out: wp.array2d(dtype=wp.float64),
    vdot_out: wp.array2d(dtype=wp.float64),
    a_out: wp.array2d(dtype=wp.float64),
    lam_out: wp.array2d(dtype=wp.float64),
    time_out: wp.array(dtype=wp.float64),
):
    """Accepts the converged iterate; a_{n+1} = a* + (1 - alpha_f)/(1 - alpha_m) vdot. Failed instances keep
    their last good state and are frozen (contained) from then on. dim = (batch, nq + nc)."""
    b, i = wp.tid()
    if frozen_in[b] != 0 or status_in[b] != wp.static(Status.OK.value):
        return
    if i < n_node:
        pose_out[b, i] = pose_in[b, i]
    if i < nq:
        if i >= 6 * n_node:
            q_out[b, i - 6 * n_node] = q_in[b, i - 6 * n_node]
        v_out[b, i] = v_in[b, i]
        vdot_out[b, i] = vdot_in[b, i]
        a_out[b, i] = a_star_in[b, i] + a_coef * vdot_in[b, i]
    else:
        lam_out[b, i - nq] = lam_in[b, i - nq]
    if i == 0:
        time_out[b] = time_out[b] + h
