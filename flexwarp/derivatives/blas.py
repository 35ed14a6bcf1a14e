"""One BLAS thread for the derivative passes (docs/derivatives_adjoint.md §7): their many small dense solves and
products (n ~ 10^2, batched over instances) are slowest with a multithreaded OpenBLAS, 20x-100x slower on a loaded
machine. `single_thread_blas()` sets NumPy's bundled OpenBLAS to one thread for a block and restores it; where the
library is not found (another BLAS, a source build) it does nothing (then set OPENBLAS_NUM_THREADS=1)."""
from __future__ import annotations

import contextlib
import ctypes
import glob
import os

import numpy as np

_NAMES = (("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
          ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
          ("openblas_set_num_threads", "openblas_get_num_threads"))
_CACHE = {}


def _controls():
    """(set, get) of NumPy's bundled OpenBLAS thread count, or None."""
    if "controls" not in _CACHE:
        _CACHE["controls"] = None
        libs = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
        for path in sorted(glob.glob(os.path.join(libs, "*openblas*.so*"))):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for set_name, get_name in _NAMES:
                if hasattr(lib, set_name) and hasattr(lib, get_name):
                    getter = getattr(lib, get_name)
                    getter.restype = ctypes.c_int
                    _CACHE["controls"] = (getattr(lib, set_name), getter)
                    return _CACHE["controls"]
    return _CACHE["controls"]


@contextlib.contextmanager
def single_thread_blas():
    """Within the block, NumPy's OpenBLAS runs on one thread."""
    ctl = _controls()
    if ctl is None:
        yield
        return
    set_threads, get_threads = ctl
    before = int(get_threads())
    set_threads(ctypes.c_int(1))
    try:
        yield
    finally:
        set_threads(ctypes.c_int(before))
