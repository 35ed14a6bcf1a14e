"""Array backends of the derivative passes (docs/derivatives_adjoint.md §7): NumPy on the host (default), or torch
on the model's device (`Rollout(..., backend="torch")`), which keeps the per-step dense matrices where Warp
assembled them (zero-copy `wp.to_torch`) and solves them batched there (cuSOLVER on a GPU).

Both give the same small set of operations; records, outputs and inputs stay NumPy and are converted at the edges.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp.errors import InputError

BACKENDS = ("numpy", "torch")


class NumpyBackend:
    name = "numpy"

    def from_warp(self, a):
        return a.numpy().copy()

    def asarray(self, x):
        return np.asarray(x, dtype=np.float64)

    def to_numpy(self, x):
        return np.asarray(x)

    def zeros(self, shape):
        return np.zeros(shape)

    def empty(self, shape):
        return np.empty(shape)

    def zeros_like(self, x):
        return np.zeros_like(x)

    def empty_like(self, x):
        return np.empty_like(x)

    def eye(self, n, batch):
        return np.broadcast_to(np.eye(n), (batch, n, n)).copy()

    def matmul(self, a, b):
        return np.matmul(a, b)

    def mt(self, a):
        """Batched transpose of the last two axes."""
        return np.swapaxes(a, -1, -2)

    def permute(self, a, axes):
        return np.transpose(a, axes)

    def solve(self, a, b):
        return np.linalg.solve(a, b)

    def stack(self, xs, axis):
        return np.stack(xs, axis=axis)

    def index(self, idx):
        return np.asarray(idx, dtype=np.int64)


class TorchBackend(NumpyBackend):
    name = "torch"

    def __init__(self, device):
        import torch

        self.torch = torch
        self.device = wp.device_to_torch(wp.get_device(device))

    def _t(self, x):
        return self.torch.as_tensor(x, dtype=self.torch.float64, device=self.device)

    def from_warp(self, a):
        return wp.to_torch(a).clone()

    def asarray(self, x):
        if isinstance(x, self.torch.Tensor):
            return x.to(self.device, self.torch.float64)
        return self._t(np.ascontiguousarray(np.asarray(x, dtype=np.float64)))

    def to_numpy(self, x):
        return x.detach().cpu().numpy() if isinstance(x, self.torch.Tensor) else np.asarray(x)

    def zeros(self, shape):
        return self.torch.zeros(shape, dtype=self.torch.float64, device=self.device)

    def empty(self, shape):
        return self.torch.empty(shape, dtype=self.torch.float64, device=self.device)

    def zeros_like(self, x):
        return self.torch.zeros_like(x)

    def empty_like(self, x):
        return self.torch.empty_like(x)

    def eye(self, n, batch):
        return self.torch.eye(n, dtype=self.torch.float64, device=self.device).expand(batch, n, n).clone()

    def matmul(self, a, b):
        return self.torch.matmul(a, b)

    def mt(self, a):
        return a.transpose(-1, -2)

    def permute(self, a, axes):
        return a.permute(*axes)

    def solve(self, a, b):
        return self.torch.linalg.solve(a, b)

    def stack(self, xs, axis):
        return self.torch.stack(list(xs), dim=axis)

    def index(self, idx):
        return self.torch.as_tensor(np.asarray(idx, dtype=np.int64), device=self.device)


def make_backend(name: str, device):
    """The backend called `name` ("numpy" or "torch") for arrays of a model on `device`."""
    if name == "numpy":
        return NumpyBackend()
    if name == "torch":
        try:
            return TorchBackend(device)
        except ImportError:
            raise InputError("backend 'torch' needs PyTorch (pip install flexwarp[torch])") from None
    raise InputError(f"backend must be one of {BACKENDS}, got {name!r}")
