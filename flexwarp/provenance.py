"""Where a result came from: the git commit of the checkout and the device that computed it."""
from __future__ import annotations

import os
import platform
import subprocess

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def git_commit(short: bool = True) -> str:
    """$FLEXWARP_COMMIT where it is set (a copied tree, as on the device machine, can carry a .git of another
    commit), else the commit of the checkout flexwarp runs from ("+dirty" if it has changes), else "unknown"."""
    if os.environ.get("FLEXWARP_COMMIT"):
        return os.environ["FLEXWARP_COMMIT"]
    fallback = "unknown"
    try:
        rev = subprocess.run(["git", "rev-parse", "--short" if short else "--verify", "HEAD"], cwd=_ROOT,
                             capture_output=True, text=True, timeout=10)
        if rev.returncode != 0:
            return fallback
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=_ROOT,
                               capture_output=True, text=True, timeout=10)
        return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return fallback


def device_name(device: str = "cpu") -> str:
    """Human name of a Warp device: "cpu (x86_64)" or the CUDA card's name."""
    import warp as wp

    d = wp.get_device(device)
    if d.is_cuda:
        return f"{d.alias} ({d.name})"
    return f"cpu ({platform.machine()})"
