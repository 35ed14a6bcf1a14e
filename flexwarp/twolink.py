"""The main job: the seed paper's two-link study (RR, RF, FR, FF, FF2, FF5, FF10; formulation Sec. 7)."""
from __future__ import annotations

import math
import os
import subprocess
import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.scenes import TwoLinkSpec, tip_positions, two_link
from flexwarp.kernels.codes import STATUS_TEXT as STATUS_NAMES
from flexwarp.solver import GeneralizedAlpha, SolverOptions

# rho_inf = 0.5: every model of the grid converges at h = 1e-1 (see bench/RESULTS.md); 0.9 fails for FF there
DEFAULT_RHO_INF = 0.5

# the seed paper's Table II [s] (i7-4910MQ); only the values quoted in formulation Sec. 7.1
PAPER_TABLE2 = {
    (1e-2, "RR"): 14.26, (1e-2, "RF"): 15.64, (1e-2, "FR"): 15.71, (1e-2, "FF"): 15.46, (1e-2, "FF2"): 17.18,
    (1e-2, "FF5"): 19.04, (1e-2, "FF10"): 21.86, (1e-3, "RR"): 149.12, (1e-3, "FF10"): 198.41,
    (1e-1, "RR"): 1.75, (1e-1, "FF10"): 2.30,
}
STUDY_MODELS = [("RR", 1), ("RF", 1), ("FR", 1), ("FF", 1), ("FF", 2), ("FF", 5), ("FF", 10)]
STUDY_STEPS = [1e-3, 1e-2, 1e-1]


def label(model, elements):
    return model if model in ("RR", "RF", "FR") or elements == 1 else f"{model}{elements}"


def drive_angle(t, spec: TwoLinkSpec):
    """Joint-1 angle of the drive law (NumPy mirror of the kernel's drive_eval)."""
    t = np.asarray(t, dtype=np.float64)
    if spec.drive == "constant":
        return t.copy()
    a, T = spec.drive_amplitude, spec.drive_duration
    return np.where(t < T, a * (t / T - np.sin(2 * np.pi * t / T) / (2 * np.pi)), a)


@dataclass
class TwoLinkResult:
    t: np.ndarray  # (T,) [s]
    tip: np.ndarray  # (B, T, 3) [m], inertial frame
    q: np.ndarray  # (B, T, 2) [rad], joint angles
    status: np.ndarray  # (B,) solver status
    fail_time: np.ndarray  # (B,) [s] or NaN
    newton_iters: np.ndarray  # (T-1,) mean Newton iterations per step
    wall_s: float  # steady-state wall time of the run (after warm-up) [s]
    warmup_s: float  # kernel compile/load + first step [s]
    label: str
    dt: float

    def save(self, path):
        np.savez(path, t=self.t, tip=self.tip, q=self.q, status=self.status, fail_time=self.fail_time,
                 newton_iters=self.newton_iters, wall_s=self.wall_s, warmup_s=self.warmup_s, label=self.label,
                 dt=self.dt)

    def failures(self):
        return [(i, STATUS_NAMES.get(int(s), str(s)), float(ft))
                for i, (s, ft) in enumerate(zip(self.status, self.fail_time)) if s != 0]


def run(model="FF", elements=1, dt=1e-2, t_end=2 * math.pi, drive="rest-to-rest", rho_inf=DEFAULT_RHO_INF, batch=1,
        device="cpu", inertia="lumped", progress=False, max_iter=25) -> TwoLinkResult:
    """Simulates `batch` identical two-link arms and records tip and joint angles at every step."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise InputError(f"--dt must be a positive number, got {dt!r}")
    if not (math.isfinite(t_end) and t_end > 0):
        raise InputError(f"--t-end must be a positive number, got {t_end!r}")
    spec = TwoLinkSpec(model=model, elements=elements, drive=drive, inertia=inertia)
    builder, hd = two_link(spec)
    n_steps = int(round(t_end / dt))
    opts = SolverOptions(dt=dt, rho_inf=rho_inf, max_iter=max_iter)
    # warm-up on a throwaway copy: compiles or loads kernels, so wall_s is steady state
    t0 = time.perf_counter()
    m_w, s_w = builder.finalize(batch=batch, device=device)
    sim_w = GeneralizedAlpha(m_w, opts)
    sim_w.initialize(s_w)
    sim_w.step(s_w)
    wp.synchronize()
    warmup = time.perf_counter() - t0
    model_, state = builder.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model_, opts)
    tips = np.zeros((batch, n_steps + 1, 3))
    elbow = np.zeros((batch, n_steps + 1))
    iters = np.zeros(n_steps)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, desc=label(model, elements), unit="step", leave=False)
    t0 = time.perf_counter()
    sim.initialize(state)
    tips[:, 0] = tip_positions(state, hd)
    for k in range(n_steps):
        sim.step(state)
        tips[:, k + 1] = tip_positions(state, hd)
        elbow[:, k + 1] = state.q.numpy()[:, 0]
        iters[k] = state.newton_iters.numpy().mean()
        if bar is not None:
            bar.update()
    wp.synchronize()
    wall = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    t = np.arange(n_steps + 1) * dt
    q = np.stack([np.broadcast_to(drive_angle(t, spec), (batch, n_steps + 1)), elbow], axis=-1)
    return TwoLinkResult(t, tips, q, state.status.numpy().copy(), state.fail_time.numpy().copy(), iters, wall,
                         warmup, label(model, elements), dt)


def git_commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=os.path.dirname(__file__), timeout=5).stdout.strip() or "unknown"
    except Exception:
        return "unknown"


def study(steps=STUDY_STEPS, models=STUDY_MODELS, out_dir="results", device="cpu", rho_inf=DEFAULT_RHO_INF,
          drive="rest-to-rest", progress=True, echo=print):
    """Runs the grid, writes table (markdown), per-run npz and the Fig. 3-style tip plot; returns rows."""
    os.makedirs(out_dir, exist_ok=True)
    rows, fig_runs = [], {}
    for h in steps:
        for m, ne in models:
            res = run(m, ne, dt=h, drive=drive, rho_inf=rho_inf, device=device, progress=progress)
            lab = label(m, ne)
            res.save(os.path.join(out_dir, f"two_link_{lab}_h{h:g}.npz"))
            paper = PAPER_TABLE2.get((h, lab))
            fails = res.failures()
            rows.append(dict(h=h, model=lab, wall_s=res.wall_s, warmup_s=res.warmup_s, paper_s=paper,
                             ratio=(paper / res.wall_s) if paper else None, iters=float(res.newton_iters.mean()),
                             zmin=float(res.tip[0, :, 2].min()), status="ok" if not fails else
                             f"failed ({fails[0][1]} at t = {fails[0][2]:.4g} s)"))
            echo(format_row(rows[-1]))
            if abs(h - 1e-2) < 1e-15 and lab in ("RR", "RF", "FR", "FF"):
                fig_runs[lab] = res
    table = format_table(rows, device)
    with open(os.path.join(out_dir, "two_link_table.md"), "w") as f:
        f.write(table)
    if fig_runs:
        plot_tips(fig_runs, os.path.join(out_dir, "two_link_tip.png"))
    return rows, table


HEADER = "| h [s] | model | flexwarp [s] | compile+first step [s] | paper Table II [s] | paper/flexwarp | Newton it/step | min tip z [m] | status |"


def format_row(r):
    paper = f"{r['paper_s']:.2f}" if r["paper_s"] else "-"
    ratio = f"{r['ratio']:.1f}x" if r["ratio"] else "-"
    return (f"| {r['h']:g} | {r['model']} | {r['wall_s']:.3f} | {r['warmup_s']:.2f} | {paper} | {ratio} | "
            f"{r['iters']:.2f} | {r['zmin']:.4f} | {r['status']} |")


def format_table(rows, device):
    import platform

    head = (f"Two-link study, one instance, t_end = 2 pi s, drive q1 = t - sin t, device {device} "
            f"({platform.processor() or platform.machine()}), commit {git_commit()}; paper: i7-4910MQ.\n\n")
    sep = "|" + "---|" * HEADER.count("|")[:-1] if False else "|" + "|".join(["---"] * (HEADER.count("|") - 1)) + "|"
    return head + HEADER + "\n" + sep + "\n" + "\n".join(format_row(r) for r in rows) + "\n"


def plot_tips(runs: dict, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for lab, res in runs.items():
        for k, ax in enumerate(axes):
            ax.plot(res.t, res.tip[0, :, k], label=lab)
    for k, ax in enumerate(axes):
        ax.set_ylabel(f"tip {'xyz'[k]} [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(ncol=4)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Two-link arm, tip position (h = 1e-2 s), cf. seed paper Fig. 3")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
