"""Arguments of the environments checked at the edge (issue 17 item 4): one InputError line each, nothing silently
reinterpreted (no float seed truncated, no negative env id wrapped around, no complex action cast, no string mask
made truthy).

The one place where actions are checked is `check_action`: its `allow_grad` is the environment's switch for actions
that require grad (off by default: the simulator does not differentiate through a step).
"""
from __future__ import annotations

import math
import numbers

import numpy as np
import torch

from flexwarp.errors import InputError
from flexwarp.io.input_files import one_line
from flexwarp.io.locate import show as _show

SEED_LIMIT = 2**64
"""Seeds are integers in [0, 2^64) (torch.Generator.manual_seed and NumPy's SeedSequence take them all)."""


def show(value) -> str:
    """A value for a message, on one line (the repr of a 2-D tensor or array has line breaks)."""
    return one_line(_show(value))


class EnvClosedError(RuntimeError):
    """A call on an environment after close()."""


def _is_integer(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def check_seed(seed, name: str = "seed"):
    """None or an integer in [0, 2^64) (no bool, float, string or list); returns int or None."""
    if seed is None:
        return None
    if torch.is_tensor(seed) and seed.ndim == 0 and not seed.dtype.is_floating_point and seed.dtype != torch.bool:
        seed = int(seed.item())
    if not _is_integer(seed) or not 0 <= int(seed) < SEED_LIMIT:
        raise InputError(f"{name}: expected None or an integer in [0, 2**64), got {show(seed)} "
                         f"({type(seed).__name__})")
    return int(seed)


def check_count(name: str, value, low: int = 1) -> int:
    """An integer >= low (no bool, no float)."""
    if not _is_integer(value) or int(value) < low:
        raise InputError(f"{name}: expected an integer >= {low}, got {show(value)}")
    return int(value)


def check_real(name: str, value, low: float | None = None, open_low: bool = False, optional: bool = False):
    """A finite real number (no bool, string or complex), above `low` (exclusive when open_low)."""
    if value is None and optional:
        return None
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if open_low else value >= low
    if not ok:
        bound = "" if low is None else f" {'>' if open_low else '>='} {low:g}"
        raise InputError(f"{name}: expected {'None or ' if optional else ''}a finite number{bound}, got "
                         f"{show(value)}")
    return float(value)


def check_env_device(device):
    """The Warp device of an environment: a name ("cpu", "cuda:0"), a warp Device or a torch.device; an
    unavailable one is refused in one line naming the devices this machine has."""
    import warp as wp

    from flexwarp.io.devices import check_device

    if isinstance(device, torch.device):
        device = str(device) if device.type != "cuda" or device.index is not None else "cuda:0"
    if isinstance(device, wp.Device):
        return device
    if not isinstance(device, str):
        raise InputError(f"device: expected a device name such as 'cpu' or 'cuda:0', got {show(device)}")
    return wp.get_device(check_device(device, "device"))


def _on_device(name: str, t: torch.Tensor, device: torch.device):
    if t.device != torch.device(device):
        raise InputError(f"{name}: expected a tensor on the env's device {torch.device(device)}, got one on "
                         f"{t.device}")


def check_mask(mask, n: int, device, name: str = "reset_mask") -> torch.Tensor:
    """A bool tensor or array of shape (n,) (a tensor on the env's device); returns a bool tensor there."""
    if torch.is_tensor(mask):
        _on_device(name, mask, device)
        if mask.dtype != torch.bool:
            raise InputError(f"{name}: expected a bool tensor, got dtype {mask.dtype}")
        t = mask
    else:
        a = np.asarray(mask) if isinstance(mask, (list, tuple, np.ndarray)) else None
        if a is None or a.dtype != np.bool_:
            raise InputError(f"{name}: expected a bool tensor or array of shape ({n},), got {show(mask)}")
        t = torch.as_tensor(a, device=device)
    if tuple(t.shape) != (n,):
        raise InputError(f"{name}: expected shape ({n},), got {tuple(t.shape)}")
    return t


def check_env_ids(ids, n: int, device, name: str = "env_ids") -> torch.Tensor:
    """Distinct integer ids in 0..n-1 (an int, a list, an integer array or tensor); returns the (n,) bool mask."""
    if torch.is_tensor(ids):
        _on_device(name, ids, device)
        if ids.dtype.is_floating_point or ids.dtype.is_complex or ids.dtype == torch.bool:
            raise InputError(f"{name}: expected integer ids, got dtype {ids.dtype}")
        flat = ids.reshape(-1).cpu().tolist()
    elif _is_integer(ids):
        flat = [int(ids)]
    else:
        a = np.asarray(ids, dtype=object) if isinstance(ids, (list, tuple, np.ndarray)) else None
        if a is None or a.ndim > 1 or not all(_is_integer(x) for x in a.reshape(-1)):
            raise InputError(f"{name}: expected integer ids in 0..{n - 1}, got {show(ids)}")
        flat = [int(x) for x in a.reshape(-1)]
    bad = [i for i in flat if not 0 <= i < n]
    if bad:
        raise InputError(f"{name}: expected ids in 0..{n - 1}, got {bad[0]}")
    if len(set(flat)) != len(flat):
        raise InputError(f"{name}: expected distinct ids, got {show(flat)}")
    m = torch.zeros(n, dtype=torch.bool, device=device)
    if flat:
        m[torch.as_tensor(flat, dtype=torch.long, device=device)] = True
    return m


RESET_OPTIONS = ("reset_mask", "env_ids")


def check_options(options, n: int, device):
    """reset(options=...): None or a dict with at most one of reset_mask / env_ids; returns the bool mask or
    None (reset all)."""
    if options is None:
        return None
    if not isinstance(options, dict):
        raise InputError(f"options: expected None or a dict with {' or '.join(RESET_OPTIONS)}, got {show(options)}")
    unknown = [k for k in options if k not in RESET_OPTIONS]
    if unknown:
        raise InputError(f"options: unknown key {show(unknown[0])}; expected one of: {', '.join(RESET_OPTIONS)}")
    given = [k for k in RESET_OPTIONS if options.get(k) is not None]
    if len(given) > 1:
        raise InputError("options: expected one of reset_mask and env_ids, got both")
    if not given:
        return None
    if given[0] == "reset_mask":
        return check_mask(options["reset_mask"], n, device)
    return check_env_ids(options["env_ids"], n, device)


def check_action(action, shape: tuple, device, allow_grad: bool = False) -> torch.Tensor:
    """Actions of shape `shape` of a real floating dtype (a tensor on the env's device, an array or a list of
    floats); a tensor that requires grad only when allow_grad. Returns the tensor (not yet float64)."""
    if action is None:
        raise InputError(f"actions: expected a float tensor of shape {shape}, got None")
    if torch.is_tensor(action):
        _on_device("actions", action, device)
        if not action.dtype.is_floating_point:
            raise InputError(f"actions: expected a real floating dtype, got {action.dtype}")
        if action.requires_grad and not allow_grad:
            raise InputError("actions: expected a tensor that does not require grad (the simulator does not "
                             "differentiate through a step); pass action.detach()")
        t = action
    else:
        try:
            a = np.asarray(action)
        except (ValueError, TypeError):
            a = None
        if a is None or a.dtype.kind != "f":
            what = f"dtype {a.dtype}" if a is not None else show(action)
            raise InputError(f"actions: expected a real floating array or tensor of shape {shape}, got {what}")
        t = torch.as_tensor(a, device=device)
    if tuple(t.shape) != tuple(shape):
        raise InputError(f"actions: expected shape {tuple(shape)}, got {tuple(t.shape)}")
    return t


def check_open(env):
    """Refuses a call on a closed environment."""
    if getattr(env, "closed", False):
        raise EnvClosedError(f"{type(env).__name__} is closed: expected calls before close() (make a new env)")
