"""flexwarp run: simulate a TOML scene file and record its frames (flexwarp.studies.scene_run)."""
from __future__ import annotations

import math
import shlex
import time
from pathlib import Path

from flexwarp.cli import EXIT_FAILED, EXIT_OK
from flexwarp.cli.arg_types import nonneg_float, nonneg_int, positive_float, positive_int
from flexwarp.errors import InputError
from flexwarp.io.devices import check_device

NAME = "run"
HELP = "simulate a TOML scene file and record its frames"
DESCRIPTION = """Simulate --batch copies of a TOML scene file (docs/scene_format.md) and record the poses of its
[record] frames.

  flexwarp run examples/scenes/four_bar.toml --out run.npz --batch 8
  flexwarp run arm.toml --t-end 60 --checkpoint ck.npz --checkpoint-every 500   # Ctrl-C keeps ck.npz
  flexwarp run arm.toml --resume ck.npz --out run.npz       # t_end, dt, batch, device from the checkpoint
  flexwarp run arm.toml --batch 4096 --check                # validate the scene and the run's sizes only

Exit codes: 0 ok, 2 bad input, 3 an instance failed (the others ran on), 130 interrupted."""


def add_arguments(p):
    resumed = "or the checkpoint's with --resume"
    p.add_argument("scene", help="scene file (.toml), see docs/scene_format.md")
    p.add_argument("--out", metavar="FILE.npz",
                   help="output .npz: t (T,) [s], positions (B,T,F,3) [m], rotations (B,T,F,3,3), status (B,), ... "
                        "(default: not written)")
    p.add_argument("--batch", type=positive_int, metavar="N",
                   help=f"instances simulated together (default: 1, {resumed})")
    p.add_argument("--device", metavar="DEVICE", help=f"Warp device: cpu, cuda:0, ... (default: cpu, {resumed})")
    p.add_argument("--dt", type=positive_float, metavar="H",
                   help=f"time step [s] (default: the scene's [solver] dt, {resumed})")
    p.add_argument("--t-end", type=nonneg_float, metavar="T",
                   help=f"end time [s] (default: the scene's [solver] t_end, {resumed})")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--check", action="store_true",
                   help="only validate: read the scene and check the run's sizes (steps, memory at --batch on "
                        "--device; limits in flexwarp.io.budget), then stop without simulating")
    p.add_argument("--checkpoint", metavar="FILE.npz",
                   help="checkpoint .npz of the full state, written at the end, every --checkpoint-every steps and "
                        "on Ctrl-C (default: not written)")
    p.add_argument("--checkpoint-every", type=nonneg_int, default=0, metavar="N",
                   help="steps between checkpoints (0: only at the end and on Ctrl-C)")
    p.add_argument("--resume", metavar="FILE.npz",
                   help="continue from this checkpoint: same scene and solver settings; dt, t_end, batch and device "
                        "default to the checkpoint's (default: start at t = 0)")


def _prepare(args):
    """Everything refused before the run starts: device, output paths (stale temporary files there removed)."""
    from flexwarp.io.atomic import check_writable, remove_stale_temps
    from flexwarp.io.input_files import check_regular_file
    from flexwarp.io.run_files import read_checkpoint

    if args.resume is not None:
        check_regular_file(args.resume, "--resume: checkpoint")  # a fifo or device would block np.load
    device = args.device
    if device is None and args.resume is not None:
        device = str(read_checkpoint(args.resume)["device"])
    device = check_device(device or "cpu")
    for option, path in (("--out", args.out), ("--checkpoint", args.checkpoint)):
        if path is not None:
            check_writable(path, option)
            remove_stale_temps(Path(path).parent)
    if args.out and any(other and Path(other).resolve() == Path(args.out).resolve()
                        for other in (args.checkpoint, args.resume)):
        raise InputError(f"--out: {args.out!r} is also the checkpoint; expected another file name")
    if args.checkpoint_every and not args.checkpoint:
        raise InputError("--checkpoint-every: expected --checkpoint FILE too (where the checkpoints go)")
    return device


def run(args) -> int:
    from flexwarp.io.scene_loader import load_scene
    from flexwarp.studies.scene_run import RunInterrupted, run_scene

    args.started = time.time()
    device = _prepare(args)
    scene = load_scene(args.scene)
    if args.resume is None:
        summary = _check_sizes(args, scene, device)
        if args.check:
            print(summary)
            return EXIT_OK
    elif args.check:
        raise InputError("--check: validates a run from t = 0; expected no --resume")
    try:
        res = run_scene(scene, batch=args.batch, device=device, dt=args.dt, t_end=args.t_end,
                        progress=not args.quiet, checkpoint=args.checkpoint, checkpoint_every=args.checkpoint_every,
                        resume=args.resume)
    except RunInterrupted as e:
        args.stopped = e
        raise
    if args.out:
        res.save(args.out)
    print(res.summary())
    for line in res.failure_lines():
        print(line)
    if args.out:
        print(f"wrote {args.out}: positions {res.positions.shape}, rotations {res.rotations.shape}")
    return EXIT_FAILED if res.failed else EXIT_OK


def _check_sizes(args, scene, device) -> str:
    """Refuses a run whose step count, model or recording does not fit (flexwarp.io.budget) before anything is
    allocated; returns a one-line summary of the sizes."""
    from flexwarp.io import budget

    builder, record, spec = scene
    dt = spec.dt if args.dt is None else args.dt
    t_end = spec.t_end if args.t_end is None else args.t_end
    flags = "/".join(f for f, v in (("--dt", args.dt), ("--t-end", args.t_end)) if v is not None)
    steps = budget.check_steps(t_end, dt, flags or f"{args.scene}: solver.dt")
    batch = args.batch or 1
    counts = budget.Counts.of_builder(builder)
    records = steps // record.every + 2
    rec = budget.recording_bytes(batch, records, len(record.nodes)) + records * counts.n_node * 128
    what = f"{'--batch ' + str(batch) + ': ' if args.batch else ''}{args.scene} ({counts.text()})"
    budget.check_model(counts, batch, device, what)
    parts = {**budget.model_bytes(counts, batch), "recording": rec}
    budget.check_memory(parts, device, f"{args.scene}: record.every = {record.every}: the recording of {records} "
                                       f"steps x {len(record.nodes)} frames x batch {batch} with the model")
    total = sum(parts.values())
    return (f"{args.scene}: ok: {counts.text()}, {steps} steps of {dt:g} s, batch {batch}: about "
            f"{total / budget.GB:.3g} GB on {device}")


def resume_command(args, checkpoint) -> str:
    """The command line that continues an interrupted run from `checkpoint` (its settings come from it)."""
    words = ["flexwarp", "run", args.scene, "--resume", str(checkpoint)]
    if args.checkpoint:
        words += ["--checkpoint", args.checkpoint]
    if args.checkpoint_every:
        words += ["--checkpoint-every", str(args.checkpoint_every)]
    if args.out:
        words += ["--out", args.out]
    if args.quiet:
        words.append("--quiet")
    return " ".join(shlex.quote(w) for w in words)


def _resumable(args):
    """(checkpoint, time [s]) to resume from after an interrupt: the one written when the run stopped, else one
    written earlier in this run (--checkpoint-every), else the --resume file; None if there is none."""
    import numpy as np

    stopped = getattr(args, "stopped", None)
    if stopped is not None and stopped.checkpoint:
        return stopped.checkpoint, stopped.time
    started = getattr(args, "started", math.inf)
    for path, fresh in ((args.checkpoint, True), (args.resume, False)):
        p = Path(path) if path else None
        if p is not None and p.is_file() and (not fresh or p.stat().st_mtime >= started):
            try:
                with np.load(p) as z:
                    return path, float(z["time"])
            except (OSError, ValueError, KeyError):
                continue
    return None


def interrupted(args) -> str:
    found = _resumable(args)
    if found is None:
        return "nothing was saved (run with --checkpoint FILE to be able to resume)"
    path, t = found
    return f"{path} holds the run up to t = {t:g} s; resume with: {resume_command(args, path)}"
