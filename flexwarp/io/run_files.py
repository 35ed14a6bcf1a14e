"""The .npz files of scene runs: run files (``flexwarp run --out``), checkpoints (``--checkpoint``), and the one
reader ``read_output`` that ``flexwarp plot`` uses for every .npz output the project writes (run files,
checkpoints, ``flexwarp two-link --out`` files; a sweep's folder is read by flexwarp.studies.sweep.files). Files
are written whole (flexwarp.io.atomic)."""
from __future__ import annotations

import hashlib
import json

import numpy as np

from flexwarp.errors import InputError
from flexwarp.io.atomic import savez

CHECKPOINT_FORMAT = "flexwarp-checkpoint-1"
RUN_KEYS = ("t", "positions", "frames", "pose0")
"""Keys every run file has."""
TWO_LINK_KEYS = ("t", "tip", "q", "status", "label", "dt")
"""Keys of a `flexwarp two-link --out` file: t (T,) [s], tip (B, T, 3) [m], q (B, T, 2) [rad], status (B,)."""


def write_npz(path, arrays: dict, what: str):
    """Writes arrays to `path` whole; a failure is an InputError naming the option `what`."""
    try:
        savez(path, **arrays)
    except OSError as e:
        raise InputError(f"{what}: cannot write {str(path)!r}: {e.strerror or e}") from None


def read_npz(path, missing: str, unreadable: str) -> dict:
    """All arrays of an .npz file; a missing or unreadable file is an InputError ("<missing> does not exist",
    "<unreadable> (<reason>)")."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputError(f"{missing} does not exist") from None
    except IsADirectoryError:
        raise InputError(f"{unreadable} (a directory)") from None
    except (OSError, ValueError, EOFError) as e:
        raise InputError(f"{unreadable} ({e})") from None


def scene_fingerprint(builder) -> str:
    """SHA-256 of the instance's topology, parameters and initial state (what a checkpoint must match)."""
    h = hashlib.sha256()
    h.update(json.dumps(builder.topology(), sort_keys=True, default=str).encode())
    for dct in (builder.instance_arrays(), builder.initial_state_arrays()):
        for k in sorted(dct):
            h.update(k.encode())
            h.update(np.ascontiguousarray(dct[k], dtype=np.float64).tobytes())
    return h.hexdigest()


def write_checkpoint(path, state: dict, step: int, settings: dict, fingerprint: str, batch: int, device,
                     recording: dict | None = None, every: int = 1, described: dict | None = None):
    """Writes the full State (State.to_numpy(), as state_<field>), the step index and time, the solver settings
    (JSON, with t_end), the scene fingerprint, batch and device, the recording so far (rec_<key>) and what a
    plot needs to name and draw it (`described`: frames, name, draw_<key>)."""
    data = {f"state_{k}": v for k, v in state.items()}
    data.update(format=np.array(CHECKPOINT_FORMAT), step=np.array(step), time=np.array(step * settings["dt"]),
                fingerprint=np.array(fingerprint), batch=np.array(batch), device=np.array(str(device)),
                solver=np.array(json.dumps(settings, sort_keys=True)), every=np.array(every))
    if recording is not None:
        data.update({f"rec_{k}": v for k, v in recording.items()})
    data.update(described or {})
    write_npz(path, data, "--checkpoint")


def _checkpoint_fields(data: dict) -> dict:
    data["solver"] = json.loads(str(data["solver"]))
    data["state"] = {k[6:]: v for k, v in data.items() if k.startswith("state_")}
    data["rec"] = {k[4:]: v for k, v in data.items() if k.startswith("rec_")}
    return data


def read_checkpoint(path) -> dict:
    """A checkpoint's arrays plus solver (dict), state (State fields) and rec (the recording so far)."""
    data = read_npz(path, f"--resume: checkpoint {str(path)!r}",
                    f"--resume: {str(path)!r} is not a readable .npz checkpoint")
    if str(data.get("format", "")) != CHECKPOINT_FORMAT:
        raise InputError(f"--resume: {str(path)!r} is not a flexwarp checkpoint (format {str(data.get('format'))!r}, "
                         f"expected {CHECKPOINT_FORMAT!r})")
    return _checkpoint_fields(data)


def _run_of_checkpoint(data: dict) -> dict:
    """A checkpoint's recording in the layout of a run file (frame names and drawing if it stores them)."""
    ck = _checkpoint_fields(data)
    rec = ck["rec"]
    if "positions" not in rec:
        raise InputError("the checkpoint holds no recording to plot")
    dt = float(ck["solver"]["dt"])
    n_frames = rec["positions"].shape[2]
    out = dict(t=rec["step"] * dt, step=rec["step"], positions=rec["positions"], rotations=rec["rotations"],
               newton_iters=rec["newton_iters"], pose0=rec["pose0"], status=ck["state"].get("status"),
               frames=ck.get("frames", np.array([f"frame{i}" for i in range(n_frames)])), dt=np.array(dt),
               name=np.array(f"{str(ck.get('name', 'checkpoint'))} (checkpoint at t = {float(ck['time']):g} s)"),
               batch=ck["batch"])
    out.update({k: v for k, v in ck.items() if k.startswith("draw_")})
    return out


def _run_of_two_link(data: dict) -> dict:
    """A two-link file as a run of one frame, the tip."""
    tip = data["tip"]
    return dict(t=data["t"], positions=tip[:, :, None, :], frames=np.array(["tip"]), status=data["status"],
                name=np.array(str(data["label"])), dt=data["dt"], batch=np.array(tip.shape[0]), q=data["q"])


def read_output(path) -> dict:
    """Any .npz output of flexwarp as the arrays of a run file: t, positions (B, T, F, 3), frames, name, dt, and
    where the file has them pose0 and draw_* (node poses and topology, for animations). kind: "run",
    "checkpoint" or "two-link"."""
    label = f"{str(path)!r}"
    data = read_npz(path, label, f"{label} is not a readable .npz file")
    if str(data.get("format", "")) == CHECKPOINT_FORMAT:
        return {**_run_of_checkpoint(data), "kind": "checkpoint"}
    if all(k in data for k in RUN_KEYS):
        return {**data, "kind": "run"}
    if all(k in data for k in TWO_LINK_KEYS):
        return {**_run_of_two_link(data), "kind": "two-link"}
    raise InputError(f"{label} holds none of the outputs flexwarp writes: expected a run file (`flexwarp run --out`), "
                     f"a checkpoint or a `flexwarp two-link --out` file (keys {sorted(data)[:8]})")

