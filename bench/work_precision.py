"""Work-precision of the two-link models: tip-trajectory error against a converged reference vs cost.

Models RR, RF, FR, FF with 1, 2, 5, 10, 20 elements per flexible link; steps 1e-1 ... 1e-4 s; rho_inf 0.5 and 0.9;
lumped and consistent beam inertia. Error = max over the sample times t_k in [0, T] (every max(h, 0.01) s) of
|tip(t_k) - tip_ref(t_k)| (T = 1 s by default: the passive elbow is chaotic over long horizons, so the reference
stays meaningful only over short ones). Reference = FF40 (40 elements per link), consistent inertia, h = 1e-4 s,
rho_inf = 0.5; its own convergence is measured against FF40 at h = 2e-4 s (time) and FF20 at h = 1e-4 s (space).
Cost = steady-state wall time per instance-step (first step, compile and graph capture excluded; one instance
unless --batch), and per simulated second (= per step / h). Runs are cached (flexwarp.advise cache, JSON keyed by
the settings), so a rerun only measures what is missing; `flexwarp advise` reads the same cache.

Writes <prefix>.png (error vs time per instance-step and vs time per simulated second, Pareto front marked),
<prefix>_convergence.png (error vs h per model), <prefix>.csv (every point) and <prefix>.md (device, commit,
settings, reference convergence, Pareto front; also printed), with <prefix> = bench/out/work_precision by default.
--record FILE also appends the markdown to FILE (e.g. bench/RESULTS.md, by hand).

  python bench/work_precision.py --quick   # 120 points, ~1.5 min on a 2-core CPU (+ ~1 min reference, first time)
  python bench/work_precision.py           # full grid, 620 points: ~7 min on the same CPU (measured)
"""
from __future__ import annotations

import argparse
import csv
import io
import math
import os
import sys
import textwrap
import time

import numpy as np

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:  # use the checkout this script lives in, whatever is installed
    sys.path.insert(0, _ROOT)

import flexwarp  # noqa: F401, E402  (sets the Warp log level)
from flexwarp.io.atomic import check_writable, savefig, write_text  # noqa: E402
from flexwarp.labels import parse_label  # noqa: E402
from flexwarp.provenance import device_name, git_commit  # noqa: E402
from flexwarp.studies.advise import DEFAULT_REFERENCE, Cache, Candidate, check_reference, measure, parse_reference  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "out")

FULL = dict(labels=["RR"] + [f"{m}{n}" for m in ("RF", "FR", "FF") for n in (1, 2, 5, 10, 20)],
            steps=[1e-1, 5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4], rhos=[0.5, 0.9],
            inertias=["lumped", "consistent"])
QUICK = dict(labels=["RR", "RF1", "RF5", "FR1", "FR5", "FF1", "FF2", "FF5", "FF10"],
             steps=[1e-1, 2e-2, 1e-2, 2e-3, 1e-3], rhos=[0.5, 0.9], inertias=["lumped", "consistent"],
             consistent_only=["FF2", "FF5", "FF10"])


def label_key(label: str):
    """(link kinds, elements) of a model label: the sort order and colour family of the charts."""
    lab = parse_label(label)
    return lab.kinds, lab.elements


def grid(spec):
    out = []
    for lab in spec["labels"]:
        kinds = parse_label(lab).kinds
        for inertia in spec["inertias"]:
            if kinds == "RR" and inertia != "lumped":
                continue
            if inertia == "consistent" and "consistent_only" in spec and lab not in spec["consistent_only"]:
                continue
            for h in spec["steps"]:
                for rho in spec["rhos"]:
                    out.append(Candidate.of_label(lab, h, rho, inertia))
    return out


def pareto(points):
    """Indices of the points not dominated in (cost, error) (lower is better in both)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def plot(rows, ref_info, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == 0 and r["err_tip_m"] > 0]
    labels = sorted({r["label"] for r in ok}, key=label_key)
    fam = {"RR": "Purples", "RF": "Reds", "FR": "Greens", "FF": "Blues"}
    shade = {1: 0.5, 2: 0.62, 5: 0.74, 10: 0.86, 20: 0.98}
    color = {lab: plt.get_cmap(fam[label_key(lab)[0]])(shade.get(label_key(lab)[1], 0.9)) for lab in labels}
    fig, axes = plt.subplots(1, 2, figsize=(14, 6.2), sharey=True)
    for ax, key, xlabel in ((axes[0], "per_step_s", "wall time per instance-step [s]"),
                            (axes[1], "cost_s", "wall time per simulated second per instance [s]")):
        for r in ok:
            filled = r["inertia"] == "lumped"
            ax.loglog(r[key], r["err_tip_m"], "o" if r["rho_inf"] == 0.5 else "s", ms=5,
                      mfc=color[r["label"]] if filled else "none", mec=color[r["label"]], alpha=0.85)
        pts = [(r[key], r["err_tip_m"]) for r in ok]
        front = pareto(pts)
        fx, fy = [pts[i][0] for i in front], [pts[i][1] for i in front]
        ax.step(fx, fy, "k-", where="post", lw=1.2, label="Pareto front")
        for i in front if key == "cost_s" else []:
            r = ok[i]
            ax.annotate(f"{r['label']} h={r['dt']:g}" + (" c" if r["inertia"] == "consistent" else "")
                        + f" rho={r['rho_inf']:g}", (pts[i][0], pts[i][1]), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
        for v in ref_info.values():
            ax.axhline(v, color="grey", ls=":", lw=1)
        ax.set_xlabel(xlabel)
        ax.grid(True, which="both", alpha=0.25)
    axes[0].set_ylabel("max |tip - tip_ref| over [0, T] [m]")
    for lab in labels:
        axes[1].plot([], [], "o", color=color[lab], label=lab)
    axes[1].plot([], [], "o", color="k", mfc="none", label="open: consistent inertia")
    axes[1].plot([], [], "s", color="k", label="square: rho_inf 0.9 (circle 0.5)")
    axes[1].plot([], [], ":", color="grey", label="reference's own error (time, space)")
    axes[1].legend(fontsize=7, ncol=2, loc="lower left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    savefig(fig, path, dpi=130)
    plt.close(fig)


def plot_convergence(rows, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), sharey=True)
    for ax, inertia in zip(axes, ("lumped", "consistent")):
        sel = [r for r in rows if r["status"] == 0 and r["inertia"] == inertia and r["rho_inf"] == 0.5]
        labels = sorted({r["label"] for r in sel}, key=label_key)
        fam = {"RR": ("Purples", ":"), "RF": ("Reds", "--"), "FR": ("Greens", "-."), "FF": ("Blues", "-")}
        shade = {1: 0.45, 2: 0.58, 5: 0.71, 10: 0.84, 20: 0.98}
        for lab in labels:
            pts = sorted((r["dt"], r["err_tip_m"]) for r in sel if r["label"] == lab)
            kinds, elements = label_key(lab)
            cmap, ls = fam[kinds]
            ax.loglog(*zip(*pts), marker="o", ls=ls, ms=3, color=plt.get_cmap(cmap)(shade.get(elements, 0.9)),
                      label=lab)
        hs = np.array([1e-3, 1e-1])
        ax.loglog(hs, 5.0 * hs**2, "k--", lw=0.8, label="slope 2")
        ax.set_title(f"{inertia} inertia, rho_inf 0.5" + (" (RR has no beams)" if inertia == "lumped" else ""))
        ax.set_xlabel("h [s]")
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=7, ncol=2)
    axes[0].set_ylabel("max |tip - tip_ref| over [0, T] [m]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    savefig(fig, path, dpi=130)
    plt.close(fig)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="reduced grid (a few minutes on a 2-core CPU)")
    p.add_argument("--t-end", type=float, default=1.0, help="horizon T [s] (default 1)")
    p.add_argument("--device", default="cpu", help="Warp device (default cpu)")
    p.add_argument("--batch", type=int, default=1, help="instances per run (default 1)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes for the reference and its convergence runs when not cached (default 1)")
    p.add_argument("--reference", help="LABEL:DT[:INERTIA[:RHO]], default FF40:1e-4:consistent:0.5")
    p.add_argument("--cache", help="advise cache JSON (default ~/.cache/flexwarp/advise.json or $FLEXWARP_CACHE)")
    p.add_argument("--prefix", default=os.path.join(OUT, "work_precision"),
                   help="output path prefix (default bench/out/work_precision)")
    p.add_argument("--record", default="", help="markdown file to append the table to (default: none)")
    p.add_argument("--time-budget", type=float, default=math.inf, help="stop measuring new points after this many s")
    return p.parse_args(argv)


def measure_grid(cands, ref, cache, a, start, echo):
    """One row per candidate measured within the time budget; (rows, number not measured)."""
    rows = []
    for i, c in enumerate(cands):
        if time.perf_counter() - start > a.time_budget:
            print(f"time budget reached: {len(cands) - i} points not measured", flush=True)
            return rows, len(cands) - i
        e = measure(c, a.t_end, ref, cache, device=a.device, batch=a.batch, echo=echo)
        rows.append(dict(label=c.label, model=c.model, elements=c.elements, inertia=c.inertia, dt=c.dt,
                         rho_inf=c.rho_inf, status=e["status"], fail_time=e["fail_time"],
                         err_tip_m=e["errors"]["tip"], err_tip_z_m=e["errors"]["tip_z"],
                         err_elbow_rad=e["errors"]["elbow"], per_step_s=e["per_step_s"], cost_s=e["cost_s"],
                         newton_iters=e["newton_iters"], steps=e["steps"], device=e["device_name"], commit=e["commit"]))
    return rows, 0


def mark_pareto(rows):
    """Sets pareto_cost / pareto_step (1 on the front of error vs cost per simulated s / per step); returns the
    indices of the cost front."""
    ok_idx = [i for i, r in enumerate(rows) if r["status"] == 0]
    front_cost = {ok_idx[j] for j in pareto([(rows[i]["cost_s"], rows[i]["err_tip_m"]) for i in ok_idx])}
    front_step = {ok_idx[j] for j in pareto([(rows[i]["per_step_s"], rows[i]["err_tip_m"]) for i in ok_idx])}
    for i, r in enumerate(rows):
        r["pareto_cost"] = int(i in front_cost)
        r["pareto_step"] = int(i in front_step)
    return front_cost


def write_csv(path, rows):
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()), lineterminator="\r\n")
    w.writeheader()
    w.writerows(rows)
    write_text(path, buf.getvalue())


def reference_text(ref, chk, ref_info):
    return (f"reference {ref.describe()}; its own tip error: " +
            ", ".join(f"{k} {v * 1e3:.3g} mm ({chk[k]['candidate'].split(' (')[0]}, "
                      f"h = {chk[k]['candidate'].split('h = ')[1].split(' s')[0]} s)" for k, v in ref_info.items()))


def settings_markdown(a, spec, rows, skipped, dev, commit, ref_txt):
    import warp as wp

    n_fail = sum(r["status"] != 0 for r in rows)
    rel = lambda suffix: os.path.relpath(a.prefix + suffix, os.path.dirname(HERE))  # noqa: E731
    return [f"\n### work_precision{' --quick' if a.quick else ''}: {dev}, commit {commit}, warp {wp.__version__}, "
            f"{time.strftime('%Y-%m-%d')}\n",
            f"Two-link arm (drive q1 = t - sin t, passive elbow, gravity), T = {a.t_end:g} s, batch {a.batch}; "
            f"{len(rows)} points ({n_fail} failed{f', {skipped} not measured (time budget)' if skipped else ''}): "
            f"models {', '.join(spec['labels'])}; h = {', '.join(f'{h:g}' for h in spec['steps'])} s; "
            f"rho_inf {', '.join(f'{r:g}' for r in spec['rhos'])}; inertia {', '.join(spec['inertias'])}"
            + (f" (consistent only for {', '.join(spec['consistent_only'])})" if "consistent_only" in spec else "")
            + ".",
            f"Error = max over t_k in [0, T] (every max(h, 0.01) s) of |tip - tip_ref|; {ref_txt}. "
            "Cost = steady-state wall time (first step, compile and capture excluded; fastest of up to 5 repeats for "
            f"short runs). Every point: `{rel('.csv')}`; chart `{rel('.png')}`.\n"]


def results_markdown(rows, front_cost):
    md = ["Pareto front (error vs wall time per simulated second):\n",
          "| model | inertia | h [s] | rho_inf | tip error [mm] | tip z error [mm] | elbow error [rad] "
          "| us per instance-step | s per simulated s | Newton it/step |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted((rows[i] for i in front_cost), key=lambda r: r["cost_s"]):
        md.append(f"| {r['label']} | {r['inertia']} | {r['dt']:g} | {r['rho_inf']:g} | {r['err_tip_m'] * 1e3:.4g} | "
                  f"{r['err_tip_z_m'] * 1e3:.4g} | {r['err_elbow_rad']:.3g} | {r['per_step_s'] * 1e6:.1f} | "
                  f"{r['cost_s']:.4g} | {r['newton_iters']:.2f} |")
    md += ["", "Cheapest point meeting each tip tolerance:\n",
           "| tolerance [mm] | model | inertia | h [s] | rho_inf | tip error [mm] | s per simulated s |",
           "|---|---|---|---|---|---|---|"]
    for tol in (50.0, 10.0, 5.0, 1.0, 0.1):
        sel = [r for r in rows if r["status"] == 0 and r["err_tip_m"] * 1e3 <= tol]
        if sel:
            r = min(sel, key=lambda r: r["cost_s"])
            md.append(f"| {tol:g} | {r['label']} | {r['inertia']} | {r['dt']:g} | {r['rho_inf']:g} | "
                      f"{r['err_tip_m'] * 1e3:.4g} | {r['cost_s']:.4g} |")
        else:
            md.append(f"| {tol:g} | none | | | | | |")
    fails = [r for r in rows if r["status"] != 0]
    if fails:
        md.append("\nFailed points (Newton did not converge / non-finite / singular): " + ", ".join(
            f"{r['label']}{' c' if r['inertia'] == 'consistent' else ''} h={r['dt']:g} rho={r['rho_inf']:g} "
            f"(t={r['fail_time']:g} s)" for r in fails) + ".")
    return md


def main(argv=None):
    a = parse_args(argv)
    from flexwarp.runtime import init_warp

    init_warp()
    for suffix in (".csv", ".png", "_convergence.png", ".md"):
        check_writable(a.prefix + suffix, "--prefix")
    ref = parse_reference(a.reference) if a.reference else DEFAULT_REFERENCE
    spec = QUICK if a.quick else FULL
    cache = Cache(a.cache)
    echo = lambda s: print(s, flush=True)  # noqa: E731
    start = time.perf_counter()
    chk = check_reference(ref, a.t_end, cache, device=a.device, echo=echo, workers=a.workers)
    ref_info = {k: v["errors"]["tip"] for k, v in chk.items()}
    print("reference self-convergence (tip):", {k: f"{v * 1e3:.3g} mm" for k, v in ref_info.items()}, flush=True)
    rows, skipped = measure_grid(grid(spec), ref, cache, a, start, echo)
    front_cost = mark_pareto(rows)
    write_csv(a.prefix + ".csv", rows)
    dev, commit = device_name(a.device), git_commit()
    ref_txt = reference_text(ref, chk, ref_info)
    title = (f"Two-link work-precision ({'quick' if a.quick else 'full'} grid), T = {a.t_end:g} s, {dev}, "
             f"batch {a.batch}, commit {commit}\n" + "\n".join(textwrap.wrap(ref_txt, 150)))
    plot(rows, ref_info, a.prefix + ".png", title)
    plot_convergence(rows, a.prefix + "_convergence.png", title)
    text = "\n".join(settings_markdown(a, spec, rows, skipped, dev, commit, ref_txt)
                     + results_markdown(rows, front_cost)) + "\n"
    print(text)
    write_text(a.prefix + ".md", text)
    if a.record:
        with open(a.record, "a") as f:
            f.write(text)
    print(f"wrote {a.prefix}.png, {a.prefix}_convergence.png, {a.prefix}.csv, {a.prefix}.md"
          f"{', appended to ' + a.record if a.record else ''} in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
