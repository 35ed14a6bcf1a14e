"""Warp device names given on the command line, checked before any work starts."""
from __future__ import annotations

from flexwarp.errors import InputError


def check_device(name: str, option: str = "--device") -> str:
    """Returns the device name, or raises InputError naming the devices this machine has."""
    import warp as wp

    try:
        wp.get_device(name)
    except (ValueError, RuntimeError):
        have = ", ".join(d.alias for d in wp.get_devices())
        raise InputError(f"{option} {name!r} is not available on this machine (devices: {have})") from None
    return name
