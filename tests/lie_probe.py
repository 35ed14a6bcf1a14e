"""Test-only kernels that expose the SE(3) funcs of flexwarp.kernels.lie to NumPy."""
import warp as wp

from flexwarp.kernels import lie
from flexwarp.kernels.lie import mat66d, vec6d


@wp.kernel
def probe_lie(
    x_in: wp.array(dtype=vec6d),
    f_in: wp.array(dtype=vec6d),
    exp_out: wp.array(dtype=wp.mat44d),
    log_out: wp.array(dtype=vec6d),
    tan_out: wp.array(dtype=mat66d),
    tan_inv_out: wp.array(dtype=mat66d),
    dtinv_out: wp.array(dtype=mat66d),
    hat_out: wp.array(dtype=mat66d),
    check_out: wp.array(dtype=mat66d),
    adj_out: wp.array(dtype=mat66d),
):
    i = wp.tid()
    x = x_in[i]
    h = lie.se3_exp(x)
    exp_out[i] = h
    log_out[i] = lie.se3_log(h)
    tan_out[i] = lie.se3_tan(x)
    tan_inv_out[i] = lie.se3_tan_inv(x)
    dtinv_out[i] = lie.se3_tan_inv_t_deriv(x, f_in[i])
    hat_out[i] = lie.hat(x)
    check_out[i] = lie.check(f_in[i])
    adj_out[i] = lie.adjoint(h)


@wp.kernel
def probe_so3_log(r_in: wp.array(dtype=wp.mat33d), w_out: wp.array(dtype=wp.vec3d)):
    i = wp.tid()
    w_out[i] = lie.so3_log(r_in[i])


def run_lie(device, x, f):
    """Lie operators at twists x (n, 6) and wrenches f (n, 6) on `device`, as NumPy arrays by name."""
    n = x.shape[0]
    xs = wp.array(x, dtype=vec6d, device=device)
    fs = wp.array(f, dtype=vec6d, device=device)
    outs = [wp.zeros(n, dtype=wp.mat44d, device=device), wp.zeros(n, dtype=vec6d, device=device)]
    outs += [wp.zeros(n, dtype=mat66d, device=device) for _ in range(6)]
    wp.launch(probe_lie, dim=n, inputs=[xs, fs], outputs=outs, device=device)
    names = ["exp", "log", "tan", "tan_inv", "dtinv", "hat", "check", "adj"]
    return {k: o.numpy().copy() for k, o in zip(names, outs)}


def run_so3_log(device, r):
    """so3_log of rotations r (n, 3, 3) on `device`."""
    rs = wp.array(r, dtype=wp.mat33d, device=device)
    w = wp.zeros(r.shape[0], dtype=wp.vec3d, device=device)
    wp.launch(probe_so3_log, dim=r.shape[0], inputs=[rs], outputs=[w], device=device)
    return w.numpy().copy()
