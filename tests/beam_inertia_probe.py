"""Test-only kernels that expose flexwarp.kernels.consistent_inertia to NumPy."""
import numpy as np
import warp as wp

from flexwarp.kernels import consistent_inertia
from flexwarp.kernels.lie import mat66d, vec6d

# no loop unrolling: cold compile ~5 s instead of ~20 s on CPU (results identical)
wp.set_module_options({"enable_backward": False, "max_unroll": 1})


@wp.func
def _put(out: wp.array3d(dtype=wp.float64), i: int, r0: int, c0: int, m: mat66d):
    for r in range(6):
        for c in range(6):
            out[i, r0 + r, c0 + c] = m[r, c]


@wp.kernel
def probe_inertia(
    d_in: wp.array(dtype=vec6d),
    length: wp.array(dtype=wp.float64),
    mcs_in: wp.array(dtype=mat66d),
    v_in: wp.array2d(dtype=wp.float64),
    a_in: wp.array2d(dtype=wp.float64),
    f_out: wp.array2d(dtype=wp.float64),
    m_out: wp.array3d(dtype=wp.float64),
    c_out: wp.array3d(dtype=wp.float64),
):
    i = wp.tid()
    va = vec6d()
    vb = vec6d()
    aa = vec6d()
    ab = vec6d()
    for k in range(6):
        va[k] = v_in[i, k]
        vb[k] = v_in[i, k + 6]
        aa[k] = a_in[i, k]
        ab[k] = a_in[i, k + 6]
    fa, fb, m_aa, m_ab, m_ba, m_bb, c_aa, c_ab, c_ba, c_bb = consistent_inertia.consistent_inertia(
        d_in[i], length[i], mcs_in[i], va, vb, aa, ab
    )
    for k in range(6):
        f_out[i, k] = fa[k]
        f_out[i, k + 6] = fb[k]
    _put(m_out, i, 0, 0, m_aa)
    _put(m_out, i, 0, 6, m_ab)
    _put(m_out, i, 6, 0, m_ba)
    _put(m_out, i, 6, 6, m_bb)
    _put(c_out, i, 0, 0, c_aa)
    _put(c_out, i, 0, 6, c_ab)
    _put(c_out, i, 6, 0, c_ba)
    _put(c_out, i, 6, 6, c_bb)


@wp.kernel
def probe_section(
    sig_in: wp.array(dtype=wp.float64),
    d_in: wp.array(dtype=vec6d),
    v_in: wp.array2d(dtype=wp.float64),
    q_out: wp.array3d(dtype=wp.float64),
    qdv_out: wp.array(dtype=vec6d),
):
    i = wp.tid()
    va = vec6d()
    vb = vec6d()
    for k in range(6):
        va[k] = v_in[i, k]
        vb[k] = v_in[i, k + 6]
    qa, qb, qdv = consistent_inertia.section_velocity(sig_in[i], d_in[i], va, vb)
    _put(q_out, i, 0, 0, qa)
    _put(q_out, i, 0, 6, qb)
    qdv_out[i] = qdv


def _f64(x, shape):
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), shape))


def run_inertia(device, d, length, mcs, v, a):
    """d (n,6), length (n,), mcs (n,6,6), v and a (n,12) -> f (n,12), M (n,12,12), C_T (n,12,12)."""
    d = np.atleast_2d(d)
    n = d.shape[0]
    f = wp.zeros((n, 12), dtype=wp.float64, device=device)
    m = wp.zeros((n, 12, 12), dtype=wp.float64, device=device)
    c = wp.zeros((n, 12, 12), dtype=wp.float64, device=device)
    wp.launch(
        probe_inertia,
        dim=n,
        inputs=[
            wp.array(_f64(d, (n, 6)), dtype=vec6d, device=device),
            wp.array(_f64(length, (n,)), dtype=wp.float64, device=device),
            wp.array(_f64(mcs, (n, 6, 6)), dtype=mat66d, device=device),
            wp.array(_f64(v, (n, 12)), dtype=wp.float64, device=device),
            wp.array(_f64(a, (n, 12)), dtype=wp.float64, device=device),
        ],
        outputs=[f, m, c],
        device=device,
    )
    return f.numpy().copy(), m.numpy().copy(), c.numpy().copy()


def run_section(device, sig, d, v):
    """sig (n,), d (n,6), v (n,12) -> Q (n,6,12), Qdot v (n,6)."""
    sig = np.atleast_1d(np.asarray(sig, dtype=np.float64))
    n = sig.shape[0]
    q = wp.zeros((n, 6, 12), dtype=wp.float64, device=device)
    qdv = wp.zeros(n, dtype=vec6d, device=device)
    wp.launch(
        probe_section,
        dim=n,
        inputs=[
            wp.array(sig, dtype=wp.float64, device=device),
            wp.array(_f64(d, (n, 6)), dtype=vec6d, device=device),
            wp.array(_f64(v, (n, 12)), dtype=wp.float64, device=device),
        ],
        outputs=[q, qdv],
        device=device,
    )
    return q.numpy().copy(), qdv.numpy().copy()
