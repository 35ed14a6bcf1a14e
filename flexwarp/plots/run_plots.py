"""Figures of a recorded run (the arrays of a run file, flexwarp.io.run_files.read_output): the recorded frames'
x, y, z against t and their paths (PNG), and an animation of the mechanism (GIF). Written whole
(flexwarp.io.atomic)."""
from __future__ import annotations

import io

import numpy as np

from flexwarp.errors import InputError
from flexwarp.io.atomic import savefig, write_bytes

MAX_FAINT = 32  # instances drawn faintly beside the chosen one


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plane_of_motion(pts):
    """Indices (a, b) of the two coordinates with the largest extent of the finite points (N, 3)."""
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return 0, 1
    ext = pts.max(0) - pts.min(0)
    a, b = sorted(np.argsort(-ext)[:2])
    return int(a), int(b)


def _settings_text(data) -> str:
    dt = float(data["dt"]) if "dt" in data else float("nan")
    return f"h = {dt:g} s" if np.isfinite(dt) and dt > 0 else ""


def _time_panels(axes, t, p, frames, instance, colors):
    nb = p.shape[0]
    for c, lab in enumerate("xyz"):
        ax = axes.flat[c]
        for f, name in enumerate(frames):
            col = colors[f % len(colors)]
            for i in range(min(nb, MAX_FAINT)):
                if i != instance:
                    ax.plot(t, p[i, :, f, c], color=col, alpha=0.2, lw=0.7)
            ax.plot(t, p[instance, :, f, c], color=col, lw=1.6, label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)


def plot_run(data: dict, out, instance=0):
    """x, y, z of every recorded frame against t (instance `instance` bold, up to 32 others faint) and the paths
    in the plane of largest motion; the title names the run and its time step."""
    plt = _pyplot()
    t, p, frames = data["t"], data["positions"], [str(f) for f in data["frames"]]
    nb = p.shape[0]
    if not 0 <= instance < nb:
        raise InputError(f"--instance: expected 0..{nb - 1}, got {instance}")
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    _time_panels(axes, t, p, frames, instance, colors)
    a, b = plane_of_motion(p[instance].reshape(-1, 3))
    ax = axes.flat[3]
    for f, name in enumerate(frames):
        ax.plot(p[instance, :, f, a], p[instance, :, f, b], color=colors[f % len(colors)], label=name)
    ax.set_xlabel(f"{'xyz'[a]} [m]")
    ax.set_ylabel(f"{'xyz'[b]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.set_title("paths")
    settings = _settings_text(data)
    fig.suptitle(f"{str(data.get('name', 'run'))}: recorded frames (instance {instance} of {nb}"
                 f"{', ' + settings if settings else ''})")
    fig.tight_layout()
    try:
        savefig(fig, out, dpi=110)
    except (OSError, ValueError) as e:
        raise InputError(f"--out: cannot write {str(out)!r}: {e}") from None
    finally:
        plt.close(fig)


def mechanism_segments(pose, d):
    """Line segments of the mechanism at node poses (nn, 4, 4): beam elements, and node -> joint point lines;
    and the joint points on ground (anchors)."""
    segs, anchors = [], []
    for a, b in d["draw_elem_node"]:
        segs.append((pose[a, :3, 3], pose[b, :3, 3]))
    for j in range(len(d["draw_joint_parent"])):
        pa, pc = d["draw_joint_parent"][j], d["draw_joint_child"][j]
        hp = np.eye(4) if pa < 0 else pose[pa]
        jp = (hp @ d["draw_joint_frame_parent"][j])[:3, 3]
        jc = (pose[pc] @ d["draw_joint_frame_child"][j])[:3, 3]
        if pa >= 0:
            segs.append((pose[pa, :3, 3], jp))
        else:
            anchors.append(jp)
        segs.append((pose[pc, :3, 3], jc))
        if np.linalg.norm(jp - jc) > 1e-9:
            segs.append((jp, jc))
    return segs, anchors


def _animation_frames(data, max_frames):
    if "pose0" not in data or "draw_elem_node" not in data:
        raise InputError("--animate: the file holds no node poses and topology to draw; expected the output of "
                         "`flexwarp run --out` or a checkpoint")
    pose0 = data["pose0"]
    ok = np.all(np.isfinite(pose0.reshape(len(pose0), -1)), axis=1)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        raise InputError("--animate: the run file holds no finite poses to draw")
    if len(idx) > max_frames:
        idx = idx[np.linspace(0, len(idx) - 1, max_frames).round().astype(int)]
    return idx


def _gif_bytes(fig, draw, n, fps) -> bytes:
    """Frames draw(0..n-1) of a figure as an animated GIF (Pillow)."""
    from PIL import Image

    images = []
    for k in range(n):
        draw(k)
        fig.canvas.draw()
        images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB"))
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return buf.getvalue()


def animate_run(data: dict, out, fps=20, max_frames=120):
    """GIF of instance 0: beams, rigid links (centre of mass to joints), ground anchors and the recorded frames'
    traces, projected on the plane of largest motion. Returns the number of frames."""
    plt = _pyplot()
    from matplotlib.collections import LineCollection

    idx = _animation_frames(data, max_frames)
    pose0, t, p = data["pose0"], data["t"], data["positions"]
    all_pts = np.concatenate([pose0[idx, :, :3, 3].reshape(-1, 3), p[0][idx].reshape(-1, 3)])
    a, b = plane_of_motion(all_pts)
    lo, hi = np.nanmin(all_pts, 0), np.nanmax(all_pts, 0)
    pad = 0.08 * max(hi[a] - lo[a], hi[b] - lo[b], 1e-3)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.set_xlim(lo[a] - pad, hi[a] + pad)
    ax.set_ylim(lo[b] - pad, hi[b] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'xyz'[a]} [m]")
    ax.set_ylabel(f"{'xyz'[b]} [m]")
    ax.grid(alpha=0.3)
    lines = LineCollection([], colors="tab:blue", linewidths=2.2)
    ax.add_collection(lines)
    nodes, = ax.plot([], [], "o", color="tab:blue", ms=3)
    anchors, = ax.plot([], [], "s", color="k", ms=7)
    traces = [ax.plot([], [], lw=0.8, alpha=0.7)[0] for _ in range(p.shape[2])]
    title = ax.set_title("")
    name = str(data.get("name", "run"))

    def draw(k):
        i = idx[k]
        segs, anc = mechanism_segments(pose0[i], data)
        lines.set_segments([[(s[0][a], s[0][b]), (s[1][a], s[1][b])] for s in segs])
        nodes.set_data(pose0[i, :, :3, 3][:, a], pose0[i, :, :3, 3][:, b])
        if anc:
            anc = np.array(anc)
            anchors.set_data(anc[:, a], anc[:, b])
        for f, tr in enumerate(traces):
            tr.set_data(p[0, : i + 1, f, a], p[0, : i + 1, f, b])
        title.set_text(f"{name}   t = {t[i]:.3f} s")

    try:
        write_bytes(out, _gif_bytes(fig, draw, len(idx), fps))
    except (OSError, ValueError) as e:
        raise InputError(f"--animate: cannot write {str(out)!r}: {e}") from None
    finally:
        plt.close(fig)
    return len(idx)
