"""Figure of two-link runs: the tip position x, y, z of instance 0 against time (cf. the seed paper's Fig. 3)."""
from __future__ import annotations

import textwrap

from flexwarp.io.atomic import savefig


def tip_plot_title(runs: dict) -> str:
    """Title stating the runs' own settings: once when the runs share them, else per run in the legend."""
    texts = {res.settings_text() for res in runs.values()}
    names = ", ".join(runs)
    if len(texts) == 1:
        return f"Two-link arm {names}, tip position of instance 0: {texts.pop()}"
    return f"Two-link arm {names}, tip position of instance 0 (settings in the legend)"


def plot_tips(runs: dict, path, title: str | None = None):
    """Writes the tip trajectories of {label: TwoLinkResult} to the PNG `path`; title: tip_plot_title(runs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shared = len({res.settings_text() for res in runs.values()}) == 1
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for lab, res in runs.items():
        name = lab if shared else f"{lab} ({res.settings_text()})"
        for k, ax in enumerate(axes):
            ax.plot(res.t, res.tip[0, :, k], label=name)
    for k, ax in enumerate(axes):
        ax.set_ylabel(f"tip {'xyz'[k]} [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(ncol=4 if shared else 1, fontsize=None if shared else 7)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("\n".join(textwrap.wrap(title or tip_plot_title(runs), 90)), fontsize=9)
    fig.tight_layout()
    try:
        savefig(fig, path, dpi=120)
    finally:
        plt.close(fig)
