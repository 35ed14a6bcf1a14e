"""Figures of a control study: closed-loop tip paths against the target, in-plane tip deflection over time with
the bound, and a GIF of the arms (matplotlib, pillow), all written through flexwarp.io.atomic."""
from __future__ import annotations

import numpy as np

from flexwarp.control.closed_loop import deflection
from flexwarp.io import atomic


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_study(results: dict, task, l1: float, l2: float, path, plant: int = 0) -> None:
    """Tip paths (x, y) with the target, and |deflection| over time, for every method (plant `plant`)."""
    plt = _plt()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.5))
    tr0 = next(iter(results.values()))[0]
    ax0.plot(tr0.target[:, 0], tr0.target[:, 1], "k--", lw=1.5, label="target")
    ax0.plot(*tr0.target[-1, :2], "k*", ms=12)
    for name, (tr, _) in results.items():
        ax0.plot(tr.tip[:, plant, 0], tr.tip[:, plant, 1], lw=1.2, label=name)
        d = np.linalg.norm(deflection(tr, l1, l2)[:, plant], axis=-1)
        ax1.plot(tr.t, 1e3 * d, lw=1.0, label=name)
    ax1.axhline(1e3 * task.bound, color="r", ls=":", label="bound")
    ax0.set(xlabel="x [m]", ylabel="y [m]", title=f"tip path ({task.kind})", aspect="equal")
    ax1.set(xlabel="t [s]", ylabel="in-plane tip deflection [mm]", title="deflection from the rigid pose")
    ax0.legend(fontsize=7)
    ax1.legend(fontsize=7)
    fig.tight_layout()
    atomic.savefig(fig, path, dpi=110)
    plt.close(fig)


def animate_study(results: dict, l1: float, l2: float, path, fps: int = 10, plant: int = 0) -> None:
    """GIF: each method's rigid arm at its joint angles (line) and its true tip (dot), the target (star)."""
    import io

    from PIL import Image

    plt = _plt()
    tr0 = next(iter(results.values()))[0]
    dt = tr0.t[1] - tr0.t[0]
    stride = max(int(round(1.0 / (fps * dt))), 1)
    frames = range(0, tr0.t.size, stride)
    fig, ax = plt.subplots(figsize=(5, 5))
    reach = l1 + l2
    ax.set(xlim=(-reach, reach), ylim=(-reach, reach), aspect="equal", xlabel="x [m]", ylabel="y [m]")
    lines, dots = [], []
    for name in results:
        (ln,) = ax.plot([], [], "-o", lw=2, ms=3, label=name)
        (dt_,) = ax.plot([], [], "o", color=ln.get_color(), ms=6)
        lines.append(ln)
        dots.append(dt_)
    (tgt,) = ax.plot([], [], "k*", ms=12, label="target")
    title = ax.set_title("")
    ax.legend(fontsize=7, loc="lower left")

    def draw(i):
        for (tr, _), ln, dot in zip(results.values(), lines, dots):
            j = min(i, tr.t.size - 1)
            q1, q12 = tr.q[j, plant, 0], tr.q[j, plant, 0] + tr.q[j, plant, 1]
            xs = [0, l1 * np.cos(q1), l1 * np.cos(q1) + l2 * np.cos(q12)]
            ys = [0, l1 * np.sin(q1), l1 * np.sin(q1) + l2 * np.sin(q12)]
            ln.set_data(xs, ys)
            dot.set_data([tr.tip[j, plant, 0]], [tr.tip[j, plant, 1]])
        tgt.set_data([tr0.target[i, 0]], [tr0.target[i, 1]])
        title.set_text(f"t = {tr0.t[i]:.2f} s")
        return lines + dots + [tgt, title]

    images = []
    for i in frames:
        draw(i)
        fig.canvas.draw()
        images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3]).convert("P"))
    plt.close(fig)
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    atomic.write_bytes(path, buf.getvalue())
