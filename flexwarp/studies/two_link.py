"""The main job: the seed paper's two-link arm, one run or the step-size study (RR, RF, FR, FF, FF2, FF5, FF10;
formulation Sec. 7), with its time table beside the paper's Table II."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.io.atomic import check_writable, remove_stale_temps, savez, write_text
from flexwarp.io.common_fields import BATCH, T_END
from flexwarp.io.schema import check_option
from flexwarp.kernels.codes import status_text
from flexwarp.labels import ModelLabel, parse_label
from flexwarp.provenance import device_name, git_commit
from flexwarp.scenes import TwoLinkSpec, tip_positions, two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions
from flexwarp.solver.options import solver_field
from flexwarp.solver.rigid_tree import make_solver  # issue 16: joint coordinates

# rho_inf = 0.5: every model of the grid converges at h = 1e-1 (see bench/RESULTS.md); 0.9 fails for FF there
DEFAULT_RHO_INF = 0.5
DEFAULT_T_END = 2 * math.pi

# the seed paper's Table II [s] (i7-4910MQ); only the values quoted in formulation Sec. 7.1
PAPER_TABLE2 = {
    (1e-2, "RR"): 14.26, (1e-2, "RF"): 15.64, (1e-2, "FR"): 15.71, (1e-2, "FF"): 15.46, (1e-2, "FF2"): 17.18,
    (1e-2, "FF5"): 19.04, (1e-2, "FF10"): 21.86, (1e-3, "RR"): 149.12, (1e-3, "FF10"): 198.41,
    (1e-1, "RR"): 1.75, (1e-1, "FF10"): 2.30,
}
STUDY_MODELS = ("RR", "RF", "FR", "FF", "FF2", "FF5", "FF10")
STUDY_STEPS = (1e-3, 1e-2, 1e-1)
FIGURE_STEP = 1e-2  # the paper's Fig. 3 shows RR, RF, FR, FF at this step
FIGURE_MODELS = ("RR", "RF", "FR", "FF")
TABLE_NAME, FIGURE_NAME = "two_link_table.md", "two_link_tip.png"


def run_file_name(label: str, dt: float) -> str:
    """File of one study run: two_link_<model>_h<h>.npz."""
    return f"two_link_{label}_h{dt:g}.npz"


def model_label(model: str, elements: int | None = None, option: str = "--model") -> ModelLabel:
    """The model of `model` (RR, RF5, ...) and `elements` (per flexible link; None: the label's count, else 1).
    A count in the label and a different `elements` is a conflict (InputError)."""
    lab = parse_label(model, option)
    if elements is None:
        return lab
    if any(ch.isdigit() for ch in str(model)) and lab.elements != elements:
        raise InputError(f"{option} {model!r} says {lab.elements} element(s) per flexible link, --elements says "
                         f"{elements}; give one of them")
    return ModelLabel(lab.kinds, int(elements))


@dataclass
class TwoLinkResult:
    """One run of `batch` identical arms, every step recorded."""

    t: np.ndarray  # (T,) [s]
    tip: np.ndarray  # (B, T, 3) [m], inertial frame
    q: np.ndarray  # (B, T, 2) [rad], joint angles
    status: np.ndarray  # (B,) solver status
    fail_time: np.ndarray  # (B,) [s] or NaN
    newton_iters: np.ndarray  # (T-1,) mean Newton iterations per step
    wall_s: float  # steady-state wall time of the run (after warm-up) [s]
    warmup_s: float  # kernel compile/load + first step [s]
    label: str
    dt: float  # [s]
    rho_inf: float = DEFAULT_RHO_INF
    drive: str = "rest-to-rest"
    inertia: str = "lumped"
    device: str = "cpu"

    def save(self, path):
        """Writes the run whole to `path` (".npz" appended when missing, as np.savez does)."""
        path = str(path)
        if not path.endswith(".npz"):
            path += ".npz"
        savez(path, t=self.t, tip=self.tip, q=self.q, status=self.status, fail_time=self.fail_time,
              newton_iters=self.newton_iters, wall_s=self.wall_s, warmup_s=self.warmup_s, label=self.label,
              dt=self.dt, rho_inf=self.rho_inf, drive=self.drive, inertia=self.inertia, device=self.device)

    @classmethod
    def load(cls, path) -> TwoLinkResult:
        """A saved run; raises KeyError for a file written before the run's settings were stored."""
        with np.load(path) as z:
            return cls(z["t"], z["tip"], z["q"], z["status"], z["fail_time"], z["newton_iters"], float(z["wall_s"]),
                       float(z["warmup_s"]), str(z["label"]), float(z["dt"]), float(z["rho_inf"]), str(z["drive"]),
                       str(z["inertia"]), str(z["device"]))

    def failures(self):
        """[(instance, status text, failure time [s])] of the instances that failed."""
        return [(i, status_text(s), float(ft)) for i, (s, ft) in enumerate(zip(self.status, self.fail_time)) if s != 0]

    def settings_text(self) -> str:
        """The run's own settings, for figure titles."""
        return (f"h = {self.dt:g} s, t_end = {self.t[-1]:.4g} s, rho_inf = {self.rho_inf:g}, {self.drive} drive, "
                f"{self.inertia} inertia, batch {self.tip.shape[0]}")


def _warm_up(builder, opts, batch, device, coordinates="nodal") -> float:
    """Compiles or loads the kernels on a throwaway copy, so that the timed run is steady state; returns seconds."""
    t0 = time.perf_counter()
    model, state = builder.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, opts) if coordinates == "nodal" else make_solver(model, opts, coordinates)
    sim.initialize(state)
    sim.step(state)
    wp.synchronize()
    return time.perf_counter() - t0


class _HostView:
    """numpy() of a state array as tip_positions reads it: a zero-copy view made once on the CPU (its launches
    are synchronous, so the view holds the last step's values), a fresh copy per refresh elsewhere."""

    def __init__(self, array):
        self.array = array
        self.view = array.numpy()

    def numpy(self):
        return self.view


class _HostViews:
    """The state arrays a run records after every step (pose, q, newton_iters) on the host."""

    def __init__(self, state):
        self.on_cpu = wp.get_device(state.pose.device).is_cpu
        self.pose = _HostView(state.pose)
        self._q, self._iters = _HostView(state.q), _HostView(state.newton_iters)

    def refresh(self):
        if not self.on_cpu:
            for v in (self.pose, self._q, self._iters):
                v.view = v.array.numpy()

    @property
    def q(self):
        return self._q.view

    @property
    def newton_iters(self):
        return self._iters.view


def _progress_bar(progress, n_steps, label):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=n_steps, desc=label, unit="step", leave=False)


def _check_run_input(dt, t_end, batch):
    """The run's inputs against their declarations (flexwarp.solver.SOLVER_FIELDS, flexwarp.io.common_fields)."""
    check_option(solver_field("dt"), dt, "--dt")
    check_option(T_END, t_end, "--t-end")
    check_option(BATCH, batch, "--batch")


DEFAULT_INERTIA_TANGENT = solver_field("inertia_tangent").default


def run(model="FF", elements=None, dt=1e-2, t_end=DEFAULT_T_END, drive="rest-to-rest", rho_inf=DEFAULT_RHO_INF,
        batch=1, device="cpu", inertia="lumped", progress=False, max_iter=25, coordinates="nodal",
        inertia_tangent=DEFAULT_INERTIA_TANGENT) -> TwoLinkResult:
    """Simulates `batch` identical two-link arms and records tip and joint angles at every step. model: a label
    (RR, RF, FR, FF, optionally with the element count, e.g. FF10); elements: per flexible link (None: the label's);
    coordinates: "nodal" (GeneralizedAlpha) or "joint" (RR only: flexwarp.solver.rigid_tree, formulation Sec. 15);
    inertia_tangent: SolverOptions.inertia_tangent (consistent inertia: "mass_gyro", its default, or "exact")."""
    from flexwarp.drive_law import drive_law

    _check_run_input(dt, t_end, batch)
    lab = model_label(model, elements)
    spec = TwoLinkSpec(model=lab.kinds, elements=lab.elements, drive=drive, inertia=inertia)
    builder, hd = two_link(spec)
    n_steps = int(round(t_end / dt))
    opts = SolverOptions(dt=dt, rho_inf=rho_inf, max_iter=max_iter, inertia_tangent=inertia_tangent)
    warmup = _warm_up(builder, opts, batch, device, coordinates)
    model_, state = builder.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model_, opts) if coordinates == "nodal" else make_solver(model_, opts, coordinates)
    tips = np.zeros((batch, n_steps + 1, 3))
    elbow = np.zeros((batch, n_steps + 1))
    step_iters = np.zeros((batch, n_steps), dtype=np.int64)
    bar = _progress_bar(progress, n_steps, str(lab))
    try:
        t0 = time.perf_counter()
        sim.initialize(state)
        host = _HostViews(state)
        tips[:, 0] = tip_positions(host, hd)
        for k in range(n_steps):
            sim.step(state)
            host.refresh()
            tips[:, k + 1] = tip_positions(host, hd)
            elbow[:, k + 1] = host.q[:, 0]
            step_iters[:, k] = host.newton_iters
            if bar is not None:
                bar.update()
        wp.synchronize()
        wall = time.perf_counter() - t0
    finally:
        if bar is not None:
            bar.close()
    iters = step_iters.mean(axis=0)  # the mean over instances of integer counts: exact in any order
    t = np.arange(n_steps + 1) * dt
    j1 = builder.joints[hd.joint1]  # the driven joint: its angle is the drive law the kernel applied (Sec. 4.4)
    q1 = drive_law(j1.drive, j1.drive_params[0], t)[0]
    q = np.stack([np.broadcast_to(q1, (batch, n_steps + 1)), elbow], axis=-1)
    return TwoLinkResult(t, tips, q, state.status.numpy().copy(), state.fail_time.numpy().copy(), iters, wall,
                         warmup, str(lab), dt, rho_inf, drive, inertia, device)


def _resumed(path: Path, label, dt, rho_inf, drive, device) -> TwoLinkResult | None:
    """The run saved at `path` if it was made with these settings (and the study's t_end), else None."""
    if not path.is_file():
        return None
    try:
        res = TwoLinkResult.load(path)
    except (OSError, KeyError, ValueError):
        return None
    same = (res.label, res.dt, res.rho_inf, res.drive, res.inertia, res.device) == (
        label, dt, rho_inf, drive, "lumped", device)
    return res if same and len(res.t) == int(round(DEFAULT_T_END / dt)) + 1 else None


# the kernel modules a two-link run launches (beam_element: flexible links only), in the order flexwarp.compile_ahead
# builds them: the smallest first (its thread builds the precompiled header that the others reuse), then an order
# that, on two threads, has every module of the study at about the same time (bench/cold_start.py's account)
KERNEL_MODULES = ("nodes", "linear_solvers", "joints", "beam_element", "generalized_alpha")


def kernel_modules(labels) -> list[str]:
    """The kernel modules (dotted names) that runs of the models `labels` launch."""
    flexible = any("F" in parse_label(lab).kinds for lab in labels)
    return [f"flexwarp.kernels.{n}" for n in KERNEL_MODULES if labels and (flexible or n != "beam_element")]


def _compile_ahead(labels, device, threads):
    """CompileAhead of the runs' kernel modules on a CPU device (elsewhere, or with nothing to run, one that does
    nothing)."""
    from flexwarp.compile_ahead import CompileAhead

    on_cpu = wp.get_device(device).is_cpu
    return CompileAhead(kernel_modules(labels) if on_cpu else [], device, threads)


def _import_pyplot():
    """The imports of flexwarp.plots.two_link_plots.plot_tips, done early."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401


def study_row(h, label, res: TwoLinkResult) -> dict:
    """One line of the study table."""
    paper = PAPER_TABLE2.get((h, label))
    fails = res.failures()
    return dict(h=h, model=label, wall_s=res.wall_s, warmup_s=res.warmup_s, paper_s=paper,
                ratio=(paper / res.wall_s) if paper else None, iters=float(res.newton_iters.mean()),
                zmin=float(res.tip[0, :, 2].min()),
                status="ok" if not fails else f"failed ({fails[0][1]} at t = {fails[0][2]:.4g} s)")


def study(steps=STUDY_STEPS, models=STUDY_MODELS, out_dir="results", device="cpu", rho_inf=DEFAULT_RHO_INF,
          drive="rest-to-rest", progress=True, echo=print, resume=False, compile_threads=None):
    """Runs the grid (one instance each, t_end = 2 pi s), writes the table (markdown), one npz per run and the
    Fig. 3-style tip plot into out_dir; returns (rows, table). resume: a run whose npz already exists with the
    same settings is read instead of run again. compile_threads: background threads that compile the kernel
    modules of the runs ahead of their first launch on the CPU (flexwarp.compile_ahead; None: its default, 0:
    none)."""
    from flexwarp.plots.two_link_plots import plot_tips, tip_plot_title

    out = Path(out_dir)
    check_writable(out / TABLE_NAME, "--out-dir")
    remove_stale_temps(out)
    grid = [(h, str(parse_label(label))) for h in steps for label in models]

    def resumed(h, label):
        return _resumed(out / run_file_name(label, h), label, h, rho_inf, drive, device) if resume else None

    with _compile_ahead([label for h, label in grid if resumed(h, label) is None], device, compile_threads):
        if any(abs(h - FIGURE_STEP) < 1e-15 for h in steps):
            _import_pyplot()  # while the kernels compile
        rows, fig_runs = [], {}
        for h, label in grid:
            res = resumed(h, label)
            if res is None:
                res = run(label, dt=h, drive=drive, rho_inf=rho_inf, device=device, progress=progress)
                res.save(out / run_file_name(label, h))
            rows.append(study_row(h, label, res))
            echo(format_row(rows[-1]))
            if abs(h - FIGURE_STEP) < 1e-15 and label in FIGURE_MODELS:
                fig_runs[label] = res
    table = format_table(rows, device, drive)
    write_text(out / TABLE_NAME, table)
    if fig_runs:
        plot_tips(fig_runs, out / FIGURE_NAME, tip_plot_title(fig_runs) + "; cf. the seed paper's Fig. 3")
    return rows, table


def study_files(out_dir) -> dict:
    """{(h, label): path} of the study runs in a folder (two_link_<model>_h<h>.npz)."""
    found = {}
    for path in Path(out_dir).glob("two_link_*_h*.npz"):
        label, _, h = path.stem[len("two_link_"):].rpartition("_h")
        try:
            found[(float(h), str(parse_label(label)))] = path
        except (ValueError, InputError):
            continue  # another file whose name only looks like a study run's
    return found


def redraw_study_figure(out_dir, path=None) -> tuple:
    """Redraws the Fig. 3-style tip figure of a study folder from its run files: RR, RF, FR, FF at h = 1e-2 where
    present, else those (or, lacking them, every run) of the finest step there is. Returns (path, labels drawn)."""
    from flexwarp.plots.two_link_plots import plot_tips, tip_plot_title

    found = study_files(out_dir)
    if not found:
        raise InputError(f"{str(out_dir)!r} holds no two_link_<model>_h<h>.npz files of `flexwarp two-link --study`")
    at_figure_step = {lab: p for (h, lab), p in found.items() if abs(h - FIGURE_STEP) < 1e-15 and lab in FIGURE_MODELS}
    if not at_figure_step:
        finest = min(h for h, _ in found)
        at_figure_step = {lab: p for (h, lab), p in found.items() if h == finest}
        if any(lab in FIGURE_MODELS for lab in at_figure_step):
            at_figure_step = {lab: p for lab, p in at_figure_step.items() if lab in FIGURE_MODELS}
    runs = {lab: TwoLinkResult.load(p) for lab, p in sorted(at_figure_step.items())}
    path = Path(path) if path is not None else Path(out_dir) / FIGURE_NAME
    check_writable(path, "--out")
    plot_tips(runs, path, tip_plot_title(runs) + "; cf. the seed paper's Fig. 3")
    return path, list(runs)


HEADER = ("| h [s] | model | flexwarp [s] | compile+first step [s] | paper Table II [s] | paper/flexwarp "
          "| Newton it/step | min tip z [m] | status |")
DRIVE_TEXT = {"rest-to-rest": "q1 = t - sin t", "constant": "q1 = t"}


def format_row(r):
    paper = f"{r['paper_s']:.2f}" if r["paper_s"] else "-"
    ratio = f"{r['ratio']:.1f}x" if r["ratio"] else "-"
    return (f"| {r['h']:g} | {r['model']} | {r['wall_s']:.3f} | {r['warmup_s']:.2f} | {paper} | {ratio} | "
            f"{r['iters']:.2f} | {r['zmin']:.4f} | {r['status']} |")


def format_table(rows, device, drive="rest-to-rest"):
    head = (f"Two-link study, one instance, t_end = 2 pi s, drive {DRIVE_TEXT.get(drive, drive)}, device "
            f"{device_name(device)}, commit {git_commit()}; paper: i7-4910MQ.\n\n")
    sep = "|" + "|".join(["---"] * (HEADER.count("|") - 1)) + "|"
    return head + HEADER + "\n" + sep + "\n" + "\n".join(format_row(r) for r in rows) + "\n"
