"""Small helpers that read, add and slice 6-vectors in the flat per-instance arrays of the solver."""
import warp as wp

from flexwarp.kernels.lie import mat66d, vec6d

wp.set_module_options({"enable_backward": False})


@wp.func
def read6(x: wp.array2d(dtype=wp.float64), b: int, i0: int):
    """x[b, i0:i0 + 6] as a vec6d."""
    return vec6d(x[b, i0], x[b, i0 + 1], x[b, i0 + 2], x[b, i0 + 3], x[b, i0 + 4], x[b, i0 + 5])


@wp.func
def matrow(m: mat66d, k: int):
    """Row k of a 6x6 matrix as a vec6d."""
    return vec6d(m[k, 0], m[k, 1], m[k, 2], m[k, 3], m[k, 4], m[k, 5])


@wp.func
def add6(x: wp.array2d(dtype=wp.float64), b: int, i0: int, v: vec6d):
    """x[b, i0:i0 + 6] += v, atomically (several joints may load one node)."""
    for k in range(6):
        wp.atomic_add(x, b, i0 + k, v[k])
