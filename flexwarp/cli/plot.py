"""flexwarp plot: figures of any output of the project: the .npz files (flexwarp.plots.run_plots), two-link study
folders (their tip figure redrawn, flexwarp.studies.two_link.redraw_study_figure) and sweep folders (their report
rebuilt, flexwarp.studies.sweep.report.report_from_folder)."""
from __future__ import annotations

from pathlib import Path

from flexwarp.cli import EXIT_OK
from flexwarp.cli.arg_types import nonneg_int, positive_int
from flexwarp.errors import InputError

NAME = "plot"
HELP = "plot a run file, a checkpoint, a two-link .npz, a two-link study folder or a sweep folder"
DESCRIPTION = """Trajectory plot (PNG), animation (GIF) and USD export of an output of the project: a run file of
`flexwarp run --out`, a checkpoint of `flexwarp run --checkpoint`, or a `flexwarp two-link --out` file. For the
--out-dir folder of `flexwarp two-link --study`, its tip figure (cf. the paper's Fig. 3) is redrawn from its run
files. For the output folder of `flexwarp sweep` (finished or interrupted), the sweep's report (histograms,
scatter plots, Spearman influence, summary) is rebuilt from the folder's manifest.json and results.csv (else its
finished chunks).

  flexwarp plot run.npz --out tip.png --animate four_bar.gif
  flexwarp plot ck.npz                    # writes ck.png: the recording so far
  flexwarp plot ff10.npz --out ff10.png   # a two-link run: its tip
  flexwarp plot results                   # a study folder: rewrites results/two_link_tip.png
  flexwarp plot sweep_out                 # rewrites sweep_out/report/

Exit codes: 0 ok, 2 bad input (a folder that is neither a study's nor a sweep's included)."""


def add_arguments(p):
    p.add_argument("output", help="a .npz written by `flexwarp run --out`, `flexwarp run --checkpoint` or "
                                  "`flexwarp two-link --out`, the --out-dir folder of `flexwarp two-link --study`, or "
                                  "the --out folder of `flexwarp sweep`")
    p.add_argument("--out", metavar="PATH",
                   help="PNG of the recorded frames' x, y, z against t and their paths (default: the input file name "
                        "with .png); for a study folder, the figure (default: FOLDER/two_link_tip.png); for a sweep "
                        "folder, the folder of the report's files (default: FOLDER/report; not FOLDER itself, its "
                        "chunks/ or a file name)")
    p.add_argument("--animate", metavar="FILE.gif",
                   help="GIF of the mechanism, instance 0 (run files and checkpoints; default: none)")
    p.add_argument("--instance", type=nonneg_int, default=0, metavar="I", help="instance drawn bold in the PNG")
    p.add_argument("--fps", type=positive_int, default=20, metavar="N", help="frames per second of the GIF")
    p.add_argument("--max-frames", type=positive_int, default=120, metavar="N",
                   help="frames of the GIF (the run is subsampled)")
    p.add_argument("--usd", metavar="FILE.usda",
                   help="USDA file of every node's motion, instance 0, for 3D viewers (run files and checkpoints; "
                        "default: none)")


def _outputs(args) -> dict:
    """Option -> path of every file this call writes, checked before anything is drawn."""
    from flexwarp.io.atomic import check_writable, remove_stale_temps

    png = args.out or str(Path(args.output).with_suffix(".png"))
    outs = {"--out": png, "--animate": args.animate, "--usd": args.usd}
    outs = {k: v for k, v in outs.items() if v}
    for option, path in outs.items():
        if Path(path).resolve() == Path(args.output).resolve():
            raise InputError(f"{option}: {path!r} is the input file; expected another file name")
        check_writable(path, option)
        remove_stale_temps(Path(path).parent)
    return outs


def _refuse_special(path, what: str):
    """An existing input that is not a regular file (a device, fifo or socket: np.load or a CSV reader would block
    or read without bound) is refused in one line, as `flexwarp run` does (flexwarp.io.input_files)."""
    from flexwarp.io.input_files import check_regular_file

    if Path(path).exists() and not Path(path).is_dir():
        check_regular_file(path, what)


def _check_sweep_inputs(folder):
    """The files a sweep report reads: manifest.json, results.csv and the chunk files."""
    folder = Path(folder)
    for name in ("manifest.json", "results.csv"):
        _refuse_special(folder / name, "sweep file")
    if (folder / "chunks").is_dir():
        for p in sorted((folder / "chunks").iterdir()):
            _refuse_special(p, "sweep chunk file")


FILE_SUFFIXES = (".png", ".gif", ".jpg", ".pdf", ".svg", ".npz", ".csv", ".json", ".usda", ".toml")
"""Suffixes that make --out a file name, not the folder a sweep's report needs."""


def _report_dir(args) -> Path | None:
    """The folder of a sweep's rebuilt report (None: FOLDER/report), refused if it is not sensible."""
    for option in ("animate", "usd"):
        if getattr(args, option):
            raise InputError(f"--{option}: {args.output!r} is a sweep folder, which holds no node poses to draw; "
                             "expected a run file or a checkpoint")
    if args.out is None:
        return None
    out, folder = Path(args.out), Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {args.out!r} is a file; for a sweep folder expected a folder for the report")
    if out.suffix.lower() in FILE_SUFFIXES:
        raise InputError(f"--out: {args.out!r} is a file name; for a sweep folder expected a folder for the report "
                         f"(default {str(folder / 'report')!r})")
    if out.resolve() in (folder.resolve(), (folder / "chunks").resolve()):
        raise InputError(f"--out: {args.out!r} is the sweep folder or its chunks/; expected another folder for the "
                         f"report (default {str(folder / 'report')!r})")
    return out


def _plot_sweep(args) -> int:
    from flexwarp.io.atomic import remove_stale_temps
    from flexwarp.studies.sweep.report import report_from_folder

    _check_sweep_inputs(args.output)
    report_dir = _report_dir(args)
    remove_stale_temps(report_dir if report_dir is not None else Path(args.output) / "report")
    rep = report_from_folder(args.output, report_dir, "--out" if args.out else "report folder")
    print(rep["summary"])
    print(f"wrote {rep['report_dir']}/ ({', '.join(rep['files'])}) from {rep['source']}")
    return EXIT_OK


def _is_study_folder(folder) -> bool:
    from flexwarp.studies.two_link import TABLE_NAME, study_files

    return (Path(folder) / TABLE_NAME).exists() or bool(study_files(folder))


def _plot_study(args) -> int:
    from flexwarp.io.atomic import remove_stale_temps
    from flexwarp.studies.two_link import FIGURE_NAME, redraw_study_figure, study_files

    for option in ("--usd", "--animate"):
        if getattr(args, option[2:]):
            raise InputError(f"{option}: {args.output!r} is a two-link study folder, whose runs hold no node poses")
    for p in study_files(args.output).values():
        _refuse_special(p, "study run file")
    remove_stale_temps((Path(args.out) if args.out else Path(args.output) / FIGURE_NAME).parent)
    path, labels = redraw_study_figure(args.output, args.out)
    print(f"wrote {path} ({', '.join(labels)})")
    return EXIT_OK


def run(args) -> int:
    from flexwarp.io.run_files import read_output
    from flexwarp.plots.run_plots import animate_run, plot_run

    if Path(args.output).is_dir():
        if not (Path(args.output) / "manifest.json").exists() and _is_study_folder(args.output):
            return _plot_study(args)
        return _plot_sweep(args)
    _refuse_special(args.output, "input")
    data = read_output(args.output)
    for option, key in (("--usd", "draw_node_names"), ("--animate", "draw_elem_node")):
        if getattr(args, option[2:]) and not ("pose0" in data and key in data):
            raise InputError(f"{option}: {args.output!r} ({data['kind']} file) holds no node poses to draw; expected "
                             "a run file or a checkpoint")
    outs = _outputs(args)
    plot_run(data, outs["--out"], args.instance)
    msg = f"wrote {outs['--out']}"
    if args.usd:
        from flexwarp.io.usd import export_usda

        export_usda(args.usd, data["t"], data["pose0"], data["draw_node_names"])
        msg += f" and {args.usd}"
    if args.animate:
        n = animate_run(data, args.animate, fps=args.fps, max_frames=args.max_frames)
        msg += f" and {args.animate} ({n} frames)"
    print(msg)
    return EXIT_OK
