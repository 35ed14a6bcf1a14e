"""Warp start-up for the commands: quiet, and without the "could not find CUDA driver" warning on a machine that
has no GPU (it is shown when FLEXWARP_WARP_WARNINGS=1)."""
from __future__ import annotations

import os
import sys
import tempfile

_CUDA_WARNING = "Could not find or load the NVIDIA CUDA driver"


def init_warp(show_warnings: bool | None = None):
    """wp.init() with its native stderr captured; every captured line except the CUDA-driver warning is passed on."""
    import warp as wp

    if show_warnings is None:
        show_warnings = os.environ.get("FLEXWARP_WARP_WARNINGS", "") not in ("", "0")
    wp.config.quiet = True
    if show_warnings:
        wp.init()
        return
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
    for line in text.splitlines():
        if _CUDA_WARNING not in line and line.strip():
            print(line, file=sys.stderr)
