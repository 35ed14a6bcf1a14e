"""The files of a sweep's output folder, every one written whole through flexwarp.io.atomic:

manifest.json (config fingerprint, chunk size, commit), samples.csv (parameter table), chunks/chunk_NNNNN.csv
(one per finished chunk), results.csv (merged, one row per sample), columns.json (unit and meaning of every column
of results.csv and samples.csv), failures.json (failed or retried chunks). ``--resume`` keeps every valid chunk.
``read_folder`` reads a finished or interrupted folder back (config from manifest.json, rows) for the report.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from flexwarp.errors import InputError
from flexwarp.io import atomic
from flexwarp.provenance import git_commit
from flexwarp.studies.sweep.chunk import Job
from flexwarp.studies.sweep.config import SweepConfig
from flexwarp.studies.sweep.distributions import config_spec
from flexwarp.studies.sweep.fields import BASE
from flexwarp.studies.sweep.metrics import METRICS, Column
from flexwarp.studies.sweep.specs import sample_row

MANIFEST_VERSION = 1
STATUS_CHUNK_FAILED = -1
"""status of the rows of a chunk that failed as a whole (its error in status_name; --resume runs it again)."""

ID_COLUMNS = (Column("sample", "-", "sample id (row of samples.csv)"),
              Column("chunk", "-", "chunk the sample ran in (chunks/chunk_NNNNN.csv)"))
DERIVED_COLUMNS = {
    "d_inner": Column("d_inner", "m", "inner diameter of the tubes, d_outer - 2 wall"),
    "link_mass": Column("link_mass", "kg", "rho A (L1 + L2) of the two tubes (payload excluded)"),
}
STATUS_COLUMNS = (
    Column("status", "-", "final solver status (0 ok, 1 Newton did not converge, 2 non-finite state, 3 singular "
                          "iteration matrix; -1 the whole chunk failed, metrics NaN)"),
    Column("status_name", "", "text of the status (for -1: the chunk's error)"),
    Column("fail_time", "s", "time of the failing step (NaN if none); a failed instance's metrics cover the steps "
                             "before it"),
)


def sample_columns(config: SweepConfig) -> list:
    """Columns of samples.csv: id, sampled parameters (their declared units), parameter-derived columns."""
    params = [Column(p, BASE[p].unit, BASE[p].doc) for p in config.param_names]
    return [ID_COLUMNS[0]] + params + [DERIVED_COLUMNS[d] for d in config.derived_names]


def result_columns(config: SweepConfig) -> list:
    """Columns of results.csv (and of the chunk files), in order."""
    s = sample_columns(config)
    return s[:1] + [ID_COLUMNS[1]] + s[1:] + list(METRICS) + list(STATUS_COLUMNS)


def column_names(config: SweepConfig) -> list:
    return [c.name for c in result_columns(config)]


# ---- CSV text ----

def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # shortest round-trip repr: re-reading gives the same float
    return str(v)


def csv_text(columns, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_fmt(r[c]) for c in columns])
    return buf.getvalue()


def _parse_value(col, s):
    if col in ("sample", "chunk", "status"):
        return int(s)
    if col in ("status_name", "param"):
        return s
    try:
        return float(s)
    except ValueError:
        return s


def read_rows(path) -> list:
    """Rows (dicts) of a sweep CSV file."""
    with open(path, newline="") as f:
        return [{k: _parse_value(k, v) for k, v in r.items()} for r in csv.DictReader(f)]


def load_results(out_dir) -> dict:
    """results.csv of a sweep as columns: NumPy arrays (float, or int for sample/chunk/status), str list for
    status_name. Units: read_columns."""
    rows = read_rows(Path(out_dir) / "results.csv")
    if not rows:
        return {}
    return {k: [r[k] for r in rows] if k == "status_name" else np.array([r[k] for r in rows]) for k in rows[0]}


def read_columns(out_dir) -> dict:
    """columns.json of a sweep: {column: {"unit": ..., "meaning": ...}} in results.csv order."""
    data = json.loads((Path(out_dir) / "columns.json").read_text())
    return {c["name"]: dict(unit=c["unit"], meaning=c["meaning"]) for c in data["columns"]}


# ---- chunk files ----

def chunk_path(out: Path, c: int) -> Path:
    return out / "chunks" / f"chunk_{c:05d}.csv"


def valid_chunk(path: Path, ids: list, columns: list) -> list | None:
    """Rows of a finished chunk file, or None if it is missing, damaged or of another sweep."""
    try:
        with open(path, newline="") as f:
            header = next(csv.reader(f))
        rows = read_rows(path)
    except (OSError, StopIteration, ValueError, KeyError):
        return None
    if header != columns or [r["sample"] for r in rows] != ids:
        return None
    return rows


def write_chunk(out: Path, c: int, columns: list, rows: list):
    atomic.write_text(chunk_path(out, c), csv_text(columns, rows))


def finished_chunks(out: Path, job, columns: list) -> tuple[dict, list]:
    """{chunk: rows} of the valid chunk files, and the chunks still to run."""
    done, todo = {}, []
    for c in range(job.n_chunks):
        path = chunk_path(out, c)
        rows = valid_chunk(path, job.ids(c), columns) if path.exists() else None
        if rows is None:
            todo.append(c)
        else:
            done[c] = rows
    return done, todo


def merged_rows(config: SweepConfig, job, done_rows: dict, failed: dict) -> list:
    """Exactly one row per sample, sorted by id; a chunk without rows leaves status -1 rows (its errors in
    `failed`, else "not run"; resume recomputes it)."""
    rows = []
    for c in range(job.n_chunks):
        if c in done_rows:
            rows.extend(done_rows[c])
        else:
            rows.extend(failed_chunk_rows(config, job, c, "; ".join(failed.get(c, ["not run"]))[-300:]))
    rows.sort(key=lambda r: r["sample"])
    assert [r["sample"] for r in rows] == list(range(job.n))
    return rows


def failed_chunk_rows(config: SweepConfig, job, c: int, error: str) -> list:
    """status -1 rows (metrics NaN) of a chunk that failed as a whole: a sweep never drops a sample."""
    rows = []
    for i in job.ids(c):
        r = dict(chunk=c, **sample_row(config, i, job.values[i]))
        r.update({m.name: math.nan for m in METRICS})
        r.update(status=STATUS_CHUNK_FAILED, status_name=f"chunk failed: {error}", fail_time=math.nan)
        rows.append(r)
    return rows


# ---- the folder ----

def check_output(out: Path, config: SweepConfig, resume: bool, chunk_arg: int | None, chunk: int) -> int:
    """Checks the output folder before anything runs; returns the chunk size to use (a resumed sweep's own)."""
    manifest_path = out / "manifest.json"
    atomic.check_writable(manifest_path, "--out")
    if not manifest_path.exists():
        return chunk
    if not resume:
        raise InputError(f"{str(out)!r} already holds a sweep: pass --resume to continue it, or choose another --out")
    try:
        man = json.loads(manifest_path.read_text())
        man["chunk"] = int(man["chunk"])
    except (ValueError, KeyError, TypeError):
        raise InputError(f"{str(manifest_path)!r} is damaged; start the sweep in another --out") from None
    if man.get("fingerprint") != config.fingerprint():
        raise InputError(f"--resume: the config differs from the one the sweep in {str(out)!r} was started with")
    if chunk_arg is not None and chunk_arg != man["chunk"]:
        raise InputError(f"--resume: chunk {chunk_arg} differs from the sweep's chunk {man['chunk']}")
    return man["chunk"]


def start_output(out: Path, config: SweepConfig, job):
    """Makes the folder, removes temporary files of interrupted writers and, for a new sweep, chunk files of no
    known sweep; writes samples.csv and manifest.json (last: it marks the folder as holding this sweep)."""
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    atomic.remove_stale_temps(out)
    atomic.remove_stale_temps(out / "chunks")
    manifest_path = out / "manifest.json"
    if manifest_path.exists():
        return
    for old in (out / "chunks").glob("chunk_*.csv"):
        old.unlink()
    rows = [sample_row(config, i, v) for i, v in enumerate(job.values)]
    atomic.write_text(out / "samples.csv", csv_text([c.name for c in sample_columns(config)], rows))
    atomic.write_text(manifest_path, json.dumps(dict(
        version=MANIFEST_VERSION, fingerprint=config.fingerprint(), chunk=job.chunk, samples=job.n,
        n_chunks=job.n_chunks, commit=git_commit(), config=config.canonical()), indent=1))


def write_results(out: Path, config: SweepConfig, rows: list):
    """results.csv (one header line, one row per sample) and columns.json (units and meaning of its columns)."""
    cols = result_columns(config)
    atomic.write_text(out / "results.csv", csv_text([c.name for c in cols], rows))
    atomic.write_text(out / "columns.json", json.dumps(dict(
        table="results.csv", columns=[dict(name=c.name, unit=c.unit, meaning=c.meaning) for c in cols]), indent=1))


def write_failures(out: Path, failed: dict, retried: dict):
    """failures.json of the chunks that failed or needed retries (removed when there are none)."""
    path = out / "failures.json"
    if failed or retried:
        atomic.write_text(path, json.dumps(dict(failed={str(k): v for k, v in failed.items()},
                                                retried={str(k): v for k, v in retried.items()}), indent=1))
    elif path.exists():
        path.unlink()


# ---- reading a folder back ----

def read_manifest(out: Path) -> dict:
    """manifest.json of a sweep folder; one-line InputError naming the file if it is missing, damaged or of
    another format."""
    path = Path(out) / "manifest.json"
    if not path.is_file():
        raise InputError(f"{str(path)!r} does not exist: {str(out)!r} is not an output folder of `flexwarp sweep`")
    try:
        man = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise InputError(f"{str(path)!r} is not a readable sweep manifest ({e})") from None
    version = man.get("version") if isinstance(man, dict) else None
    if version != MANIFEST_VERSION:
        raise InputError(f"{str(path)!r} is a manifest of another format (version {version!r}, expected "
                         f"{MANIFEST_VERSION})")
    if not isinstance(man.get("config"), dict) or not isinstance(man.get("chunk"), int) or man["chunk"] < 1:
        raise InputError(f"{str(path)!r} is damaged: expected 'config' (a table) and 'chunk' (an integer >= 1)")
    return man


def manifest_config(out: Path, man: dict) -> SweepConfig:
    """The SweepConfig of a manifest's canonical config, read (and validated) like a config file."""
    path = Path(out) / "manifest.json"
    data = dict(man["config"])
    try:
        data["params"] = {k: config_spec(kind, args) for k, (kind, args) in data.get("params", {}).items()}
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise InputError(f"{str(path)!r} is damaged: 'config.params' is not the canonical form of a sweep's "
                         "parameters") from None
    return SweepConfig.from_dict(data, label=str(path))


def _rows_of_results(path: Path, columns: list) -> list:
    try:
        with open(path, newline="") as f:
            header = next(csv.reader(f), [])
        rows = read_rows(path)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise InputError(f"{str(path)!r} is not a readable results table ({e})") from None
    if header != columns:
        raise InputError(f"{str(path)!r} does not match its manifest.json: expected the columns {columns}, got "
                         f"{header}")
    return rows


def read_folder(out) -> tuple[SweepConfig, list, str]:
    """(config, rows, source) of a sweep folder: the rows of results.csv if the sweep got that far, else those of
    the finished chunk files, every unfinished chunk's samples as status -1 rows ("not run"). source says which."""
    out = Path(out)
    man = read_manifest(out)
    config = manifest_config(out, man)
    columns = column_names(config)
    if (out / "results.csv").exists():
        return config, _rows_of_results(out / "results.csv", columns), "results.csv"
    job = Job(config, man["chunk"])
    done, todo = finished_chunks(out, job, columns)
    rows = merged_rows(config, job, done, {})
    return config, rows, f"chunks/ ({len(done)} of {job.n_chunks} chunks finished, no results.csv)"
