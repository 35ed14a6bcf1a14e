"""USD export of a run's motion as plain-text USDA (no pxr dependency): one Xform per node with time-sampled
`xformOp:transform`, and a small sphere under each so that viewers (usdview, Omniverse, Blender) show it.

USD composes row vectors, so the stored matrix is the transpose of flexwarp's column-vector H = [[R, p], [0, 1]].
"""
from __future__ import annotations

import re

import numpy as np

from flexwarp.io.atomic import write_text


def _ident(name: str, used: set) -> str:
    s = re.sub(r"[^A-Za-z0-9_]", "_", name) or "node"
    if s[0].isdigit():
        s = "n_" + s
    base, k = s, 1
    while s in used:
        s, k = f"{base}_{k}", k + 1
    used.add(s)
    return s


def _matrix(h: np.ndarray) -> str:
    m = h.T
    return "( " + ", ".join("(" + ", ".join(f"{v:.9g}" for v in row) + ")" for row in m) + " )"


def export_usda(path, t, poses, names, fps=None, radius=0.01):
    """Writes poses (T, nn, 4, 4) [m] of nodes `names` at times t (T,) [s] to a .usda file. Time codes are
    step indices; timeCodesPerSecond makes them play at simulation speed."""
    t = np.asarray(t, dtype=float)
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 4 or poses.shape[0] != t.shape[0] or poses.shape[2:] != (4, 4):
        raise ValueError(f"poses must be (T, nn, 4, 4) with T = len(t); got {poses.shape} and {t.shape}")
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    tcps = fps or (1.0 / dt if dt > 0 else 24.0)
    used: set = set()
    out = ["#usda 1.0", "(", '    defaultPrim = "World"', "    metersPerUnit = 1", '    upAxis = "Z"',
           "    startTimeCode = 0", f"    endTimeCode = {len(t) - 1}", f"    timeCodesPerSecond = {tcps:.9g}", ")", "",
           'def Xform "World"', "{"]
    for i, name in enumerate(names):
        ident = _ident(str(name), used)
        out.append(f'    def Xform "{ident}"')
        out.append("    {")
        out.append("        matrix4d xformOp:transform.timeSamples = {")
        out.extend(f"            {k}: {_matrix(poses[k, i])}," for k in range(len(t)))
        out.append("        }")
        out.append('        uniform token[] xformOpOrder = ["xformOp:transform"]')
        out.append('        def Sphere "marker"')
        out.append("        {")
        out.append(f"            double radius = {radius:.9g}")
        out.append("        }")
        out.append("    }")
    out.append("}")
    write_text(path, "\n".join(out) + "\n")
    return path


def read_usda_transforms(path, prim):
    """Reads back the time-sampled transforms of one prim (for tests): dict time code -> 4x4 (column-vector)."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    m = re.search(rf'def Xform "{re.escape(prim)}"\s*\{{\s*matrix4d xformOp:transform\.timeSamples = \{{(.*?)\n\s*\}}',
                  text, re.S)
    if not m:
        raise KeyError(prim)
    samples = {}
    for line in m.group(1).strip().splitlines():
        k, rest = line.split(":", 1)
        nums = [float(x) for x in re.findall(r"[-+0-9.eE]+", rest)]
        samples[int(k)] = np.array(nums).reshape(4, 4).T
    return samples
