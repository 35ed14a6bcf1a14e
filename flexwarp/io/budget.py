"""Size limits checked before memory is taken (issue 17): model size, memory of Model + State + Workspace (+
recordings), the constraint border and the step count, each refused in one line that names what is too big and the
environment variable that allows it.

| limit | default | allow more with |
|---|---|---|
| memory of a model (batch included) and its recording | the device's memory (RAM for cpu) | FLEXWARP_MAX_MEMORY_GB |
| nodes of one instance | 20000 | FLEXWARP_MAX_NODES |
| joint constraint rows + coordinates nz (a dense block: nz^2 memory, nz^3 work) | 1200 | FLEXWARP_MAX_CONSTRAINTS |
| steps of a run (t_end / dt) | 10^8 | FLEXWARP_MAX_STEPS |

The memory estimate counts the arrays of flexwarp.builder.make_state, flexwarp.solver.Workspace and the structured
(or dense) linear solver from the counts alone, so it is known before finalize allocates anything.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

from flexwarp.errors import InputError

MEMORY_ENV, NODES_ENV, CONSTRAINTS_ENV, STEPS_ENV = ("FLEXWARP_MAX_MEMORY_GB", "FLEXWARP_MAX_NODES",
                                                     "FLEXWARP_MAX_CONSTRAINTS", "FLEXWARP_MAX_STEPS")
DEFAULT_MAX_NODES = 20_000
DEFAULT_MAX_CONSTRAINTS = 1200
DEFAULT_MAX_STEPS = 10**8
GB = 1e9

_M44, _M66, _V6, _F = 128, 288, 48, 8  # bytes of mat44d, mat66d, vec6d, float64


def _env_number(name: str, default, integer: bool):
    raw = os.environ.get(name)
    if raw is None:
        return default
    try:
        v = float(raw)
    except ValueError:
        v = float("nan")
    if not (v > 0 and math.isfinite(v)) or (integer and v != int(v)):
        raise InputError(f"{name}: expected a positive {'integer' if integer else 'number'}, got {raw!r}")
    return int(v) if integer else v


def max_nodes() -> int:
    return _env_number(NODES_ENV, DEFAULT_MAX_NODES, True)


def max_constraints() -> int:
    return _env_number(CONSTRAINTS_ENV, DEFAULT_MAX_CONSTRAINTS, True)


def max_steps() -> int:
    return _env_number(STEPS_ENV, DEFAULT_MAX_STEPS, True)


def device_memory_bytes(device="cpu") -> int:
    """Memory of a Warp device: its total memory for a GPU, the machine's RAM for the CPU."""
    name = str(device)
    if name.startswith("cuda"):
        try:
            import warp as wp

            return int(wp.get_device(name).total_memory)
        except Exception:  # noqa: BLE001 - an unavailable device is reported by check_device
            pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 16 * 2**30


def max_memory_bytes(device="cpu") -> tuple[float, str]:
    """(limit [bytes], where it comes from)."""
    gb = _env_number(MEMORY_ENV, None, False)
    if gb is not None:
        return gb * GB, f"{MEMORY_ENV}={gb:g}"
    return float(device_memory_bytes(device)), f"the memory of device {str(device)!r}"


@dataclass(frozen=True)
class Counts:
    """Sizes of one instance."""

    n_node: int
    n_elem: int = 0
    n_joint: int = 0
    n_jcoord: int = 0

    @property
    def nz(self) -> int:
        """Joint coordinates + constraint rows: the dense border of the iteration matrix."""
        return self.n_jcoord + 6 * self.n_joint

    @property
    def n(self) -> int:
        return 6 * self.n_node + self.nz

    def text(self) -> str:
        return f"{self.n_node} nodes, {self.n_elem} elements, {self.n_joint} joints"

    @staticmethod
    def of_builder(b) -> "Counts":
        return Counts(len(b.node_pose), len(b.elements), len(b.joints), sum(j.ncoord for j in b.joints))


def model_bytes(c: Counts, batch: int = 1, dense: bool = False) -> dict:
    """Estimated bytes of Model + State + Workspace (+ the linear solver's scratch) for `batch` instances, by part."""
    nn, ne, nz, nq, n = c.n_node, max(c.n_elem, 1), max(c.nz, 1), 6 * c.n_node + c.n_jcoord, c.n
    per = dict(
        state=nn * _M44 + (6 * nq + 2 * n + 6 * max(c.n_joint, 1)) * _F,
        workspace=nn * (_M44 + 3 * _M66) + 2 * ne * (2 * _M66 + _V6) + (6 * nq + 4 * n) * _F,
        couplings=3 * nn * nz * _V6 + nn * (_M66 + _V6),  # cpl_col, cpl_row and the elimination's gmat
        border=nz * nz * _F,
    )
    if dense:
        per["dense matrix"] = n * n * _F
    out = {k: v * batch for k, v in per.items()}
    out["model"] = nn * 2 * _M66 + ne * 4 * _M66 + max(c.n_joint, 1) * 4 * _M44  # parameters, stored once
    return out


def recording_bytes(batch: int, records: int, frames: int) -> int:
    """A run's recording: positions (3) and rotations (9) of every frame at every recorded step."""
    return int(batch) * int(records) * int(frames) * 12 * _F


def _gb(x: float) -> str:
    return f"{x / GB:.3g} GB"


def check_memory(parts: dict, device, what: str):
    """Refuses when the parts (name -> bytes) together exceed the memory limit of `device`."""
    total = float(sum(parts.values()))
    limit, source = max_memory_bytes(device)
    if total <= limit:
        return
    top = sorted(parts.items(), key=lambda kv: -kv[1])[:2]
    biggest = ", ".join(f"{k} {_gb(v)}" for k, v in top)
    raise InputError(f"{what} needs about {_gb(total)} ({biggest}), more than {_gb(limit)} ({source}); expected a "
                     f"smaller model, batch or recording (allow it with {MEMORY_ENV}={math.ceil(total / GB * 1.2)})")


def check_counts(c: Counts, what: str):
    """Refuses an instance with more nodes or border rows than the limits."""
    if c.n_node > max_nodes():
        raise InputError(f"{what} has {c.n_node} nodes, more than {max_nodes()}; expected a smaller model (allow it "
                         f"with {NODES_ENV}={c.n_node})")
    if c.nz > max_constraints():
        raise InputError(f"{what} has {c.nz} joint constraint rows and coordinates ({c.n_joint} joints), more than "
                         f"{max_constraints()} (their dense block costs nz^2 memory and nz^3 work per Newton "
                         f"iteration); expected fewer joints (allow it with {CONSTRAINTS_ENV}={c.nz})")


def check_model(c: Counts, batch: int, device, what: str, dense: bool = False, extra: dict | None = None):
    """check_counts, then the memory of `batch` instances (and `extra` parts, e.g. a recording)."""
    if isinstance(batch, bool) or type(batch).__name__ == "bool_":  # an int to isinstance, not a batch (Q3)
        raise InputError(f"batch must be an integer >= 1, got {batch!r}")
    check_counts(c, what)
    parts = model_bytes(c, batch, dense)
    parts.update(extra or {})
    check_memory(parts, device, f"{what} at batch {batch}")


def check_steps(t_end: float, dt: float, what: str) -> int:
    """The step count round(t_end / dt), refused when it is not finite or above the limit."""
    ratio = t_end / dt if dt > 0 else math.inf
    limit = max_steps()
    if not math.isfinite(ratio) or ratio > limit:
        shown = "more than 1e308" if not math.isfinite(ratio) else f"{ratio:.3g}"
        raise InputError(f"{what}: t_end / dt = {t_end:g} / {dt:g} s gives {shown} steps, more than {limit:g}; "
                         f"expected a larger dt or a shorter t_end (allow it with {STEPS_ENV}=<steps>)")
    return int(round(ratio))
