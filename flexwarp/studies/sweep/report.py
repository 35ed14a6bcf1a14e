"""The report of a sweep: Spearman influence of every parameter on every metric, the printed summary, and
report/ (histograms.png, scatter.png, influence.png, influence.csv), axes labelled with units; written by the
sweep itself, or rebuilt from a sweep folder by report_from_folder (`flexwarp plot DIR`)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexwarp.io import atomic
from flexwarp.studies.sweep.config import SweepConfig
from flexwarp.studies.sweep.fields import BASE
from flexwarp.studies.sweep.files import csv_text, read_folder
from flexwarp.studies.sweep.metrics import METRIC_NAMES, METRICS, Column


def influence(rows, params, metrics=METRIC_NAMES) -> dict:
    """Spearman rank correlation of every metric with every parameter over the samples with status 0
    ({param: {metric: rho}}; NaN where a column is constant or fewer than 3 values are finite)."""
    from scipy.stats import spearmanr

    ok = [r for r in rows if r["status"] == 0]
    out = {}
    for p in params:
        x = np.array([r[p] for r in ok], dtype=np.float64)
        out[p] = {}
        for m in metrics:
            y = np.array([r[m] for r in ok], dtype=np.float64)
            sel = np.isfinite(x) & np.isfinite(y)
            if sel.sum() < 3 or np.ptp(x[sel]) == 0 or np.ptp(y[sel]) == 0:
                out[p][m] = math.nan
            else:
                out[p][m] = float(spearmanr(x[sel], y[sel]).statistic)
    return out


def summary_text(rows, params, infl, elapsed=None) -> str:
    """Counts, min / median / max of every metric (status 0 samples) with its unit, and the influence ranking."""
    n = len(rows)
    st = np.array([r["status"] for r in rows])
    lines = [f"sweep: {n} samples, {int((st == 0).sum())} ok, {int((st > 0).sum())} solver failures, "
             f"{int((st < 0).sum())} in failed chunks" + (f", {elapsed:.1f} s" if elapsed is not None else "")]
    lines.append(f"{'metric':<16}{'unit':>6}{'min':>12}{'median':>12}{'max':>12}{'NaN':>6}")
    for m in METRICS:
        v = np.array([r[m.name] for r in rows if r["status"] == 0], dtype=np.float64)
        f = v[np.isfinite(v)]
        head = f"{m.name:<16}{m.unit:>6}"
        if f.size:
            lines.append(f"{head}{f.min():>12.4g}{np.median(f):>12.4g}{f.max():>12.4g}{v.size - f.size:>6d}")
        else:
            lines.append(f"{head}{'-':>12}{'-':>12}{'-':>12}{v.size:>6d}")
    if params:
        ranked = sorted(params, key=lambda p: -np.nanmax(np.abs([infl[p][m] for m in METRIC_NAMES] + [0.0])))
        lines.append("parameter influence (Spearman rank correlation, ranked by max |rho|):")
        lines.append(f"{'param':<16}" + "".join(f"{m[:15]:>16}" for m in METRIC_NAMES))
        for p in ranked:
            lines.append(f"{p:<16}" + "".join(f"{infl[p][m]:>16.3f}" for m in METRIC_NAMES))
    return "\n".join(lines)


def _param_label(p: str) -> str:
    return Column(p, BASE[p].unit, "").label


def _figure(**kw):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(layout="constrained", **kw)
    FigureCanvasAgg(fig)
    return fig


def _histograms(path, col):
    fig = _figure(figsize=(3.2 * len(METRICS), 2.8))
    for i, m in enumerate(METRICS):
        ax = fig.add_subplot(1, len(METRICS), i + 1)
        v = col(m.name)
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=max(5, min(30, int(np.sqrt(v.size)) + 1)), color="tab:blue", alpha=0.8)
        ax.set_title(f"{m.name} ({v.size} finite)", fontsize=8)
        ax.set_xlabel(m.label, fontsize=7)
        ax.set_ylabel("samples" if i == 0 else "", fontsize=7)
        ax.tick_params(labelsize=7)
    atomic.savefig(fig, path, dpi=90)


def _scatter(path, col, params, infl):
    fig = _figure(figsize=(2.4 * len(params), 2.0 * len(METRICS)))
    for i, m in enumerate(METRICS):
        for j, p in enumerate(params):
            ax = fig.add_subplot(len(METRICS), len(params), i * len(params) + j + 1)
            ax.scatter(col(p), col(m.name), s=6, alpha=0.7)
            ax.set_title(f"rho = {infl[p][m.name]:.2f}", fontsize=7)
            ax.tick_params(labelsize=6)
            if i == len(METRICS) - 1:
                ax.set_xlabel(_param_label(p), fontsize=7)
            if j == 0:
                ax.set_ylabel(m.label, fontsize=7)
    atomic.savefig(fig, path, dpi=80)


def _influence_map(path, params, infl):
    fig = _figure(figsize=(1.2 * len(METRICS) + 2, 0.45 * len(params) + 1.5))
    ax = fig.add_subplot(1, 1, 1)
    mat = np.array([[infl[p][m] for m in METRIC_NAMES] for p in params])
    im = ax.imshow(np.nan_to_num(mat), cmap="coolwarm", vmin=-1, vmax=1, aspect="auto")
    ax.set_xticks(range(len(METRICS)), [m.label for m in METRICS], rotation=30, ha="right", fontsize=7)
    ax.set_yticks(range(len(params)), [_param_label(p) for p in params], fontsize=7)
    for (a, b), v in np.ndenumerate(mat):
        ax.text(b, a, "nan" if not np.isfinite(v) else f"{v:.2f}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax, label="Spearman rho [-]")
    atomic.savefig(fig, path, dpi=90)


REPORT_FILES = ("histograms.png", "scatter.png", "influence.png", "influence.csv")
"""Files of report/ (scatter.png and influence.png only when the sweep samples parameters)."""


def write_report(out_dir, config: SweepConfig, rows, report_dir=None) -> dict:
    """Histograms, metric-vs-parameter scatter plots and the Spearman influence table (PNG, CSV) in report_dir
    (default out_dir/report); returns the influence {param: {metric: rho}}."""
    rep = Path(report_dir) if report_dir is not None else Path(out_dir) / "report"
    rep.mkdir(parents=True, exist_ok=True)
    atomic.remove_stale_temps(rep)
    params = config.param_names
    infl = influence(rows, params)
    ok = [r for r in rows if r["status"] == 0]

    def col(name):
        return np.array([r[name] for r in ok], dtype=np.float64)

    _histograms(rep / "histograms.png", col)
    if params:
        _scatter(rep / "scatter.png", col, params, infl)
        _influence_map(rep / "influence.png", params, infl)
    atomic.write_text(rep / "influence.csv", csv_text(["param"] + list(METRIC_NAMES),
                                                     [dict(param=p, **infl[p]) for p in params]))
    return infl


def report_from_folder(out_dir, report_dir=None, what: str = "report folder") -> dict:
    """Rebuilds the report of a finished or interrupted sweep folder from what it stores: the config of
    manifest.json, the rows of results.csv (else of the finished chunk files, files.read_folder). Everything is
    read and report_dir (default out_dir/report) checked writable (errors name `what`) before a file is written.
    Returns report_dir, files (written), source (the rows' file), rows, influence and summary (the printed
    summary of `flexwarp sweep`)."""
    config, rows, source = read_folder(out_dir)
    rep = Path(report_dir) if report_dir is not None else Path(out_dir) / "report"
    atomic.check_writable(rep / "influence.csv", what)
    infl = write_report(out_dir, config, rows, rep)
    files = [f for f in REPORT_FILES if config.param_names or f in ("histograms.png", "influence.csv")]
    return dict(report_dir=rep, files=files, source=source, rows=rows, influence=infl,
                summary=summary_text(rows, config.param_names, infl))
