"""run_sweep: a sweep from its config to results.csv and the report, resumable chunk by chunk."""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from flexwarp.errors import InputError
from flexwarp.io.schema import check_option
from flexwarp.studies.sweep.backends import (
    default_devices,
    default_workers,
    device_list,
    import_ray,
    run_local,
    run_processes,
    run_ray,
)
from flexwarp.studies.sweep.chunk import Job
from flexwarp.studies.sweep.config import SweepConfig
from flexwarp.studies.sweep.fields import DEFAULT_CHUNK, DEFAULT_RETRIES, TOP
from flexwarp.studies.sweep.files import (
    check_output,
    column_names,
    finished_chunks,
    merged_rows,
    start_output,
    write_chunk,
    write_failures,
    write_results,
)
from flexwarp.studies.sweep.report import influence, summary_text, write_report
from flexwarp.studies.sweep.specs import check_samples

BACKENDS = ("local", "ray")


@dataclass
class SweepResult:
    out_dir: Path
    rows: list  # one dict per sample, sorted by id
    failed: dict = field(default_factory=dict)  # chunk -> list of error strings (chunk never succeeded)
    retried: dict = field(default_factory=dict)  # chunk -> errors of attempts before it succeeded
    computed_chunks: list = field(default_factory=list)
    skipped_chunks: list = field(default_factory=list)
    elapsed: float = 0.0
    influence: dict = field(default_factory=dict)
    config: SweepConfig | None = None

    def summary(self) -> str:
        return summary_text(self.rows, self.config.param_names, self.influence, self.elapsed)

    @property
    def ok(self) -> bool:
        """No chunk failed (instances may have: see failed_instances)."""
        return not self.failed

    @property
    def failed_instances(self) -> list:
        """Sample ids whose solver status is not 0 (chunk failures included)."""
        return [r["sample"] for r in self.rows if r["status"] != 0]


@dataclass
class _Plan:
    """What a run needs, all checked before anything is written."""

    config: SweepConfig
    chunk: int
    chunk_arg: int | None
    retries: int
    devices: list | str | None
    workers: int = 1


def _check_workers(workers, backend) -> int:
    """--workers: an integer >= 0 (0: one per core), local backend only."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise InputError(f"--workers: expected an integer >= 0 (0: one per core), got {workers!r}")
    if workers != 1 and backend != "local":
        raise InputError(f"--workers {workers}: worker processes belong to the local backend (ray: --ray-address)")
    return workers or default_workers()


def _plan(config, backend, chunk, retries, devices, workers=1) -> _Plan:
    if isinstance(config, (str, Path)):
        config = SweepConfig.load(config)
    elif isinstance(config, dict):
        config = SweepConfig.from_dict(config)
    if backend not in BACKENDS:
        raise InputError(f"--backend must be one of {list(BACKENDS)}, got {backend!r}")
    chunk_arg = chunk
    check_option(TOP["chunk"], chunk, "--chunk")
    check_option(TOP["retries"], retries, "--retries")
    workers = _check_workers(workers, backend)
    chunk = chunk or config.chunk or DEFAULT_CHUNK
    if retries is None:
        retries = config.retries if config.retries is not None else DEFAULT_RETRIES
    if backend == "local":
        devices = device_list(devices) if devices is not None else default_devices()
    else:
        import_ray()
        devices = devices if isinstance(devices, str) or devices is None else ",".join(devices)
        if devices is not None and "," in devices:
            raise InputError("backend 'ray': give one --device for the tasks (or 'auto')")
    return _Plan(config, chunk, chunk_arg, retries, devices, workers)


def _run_chunks(plan, job, todo, backend, emit, fault_hook, ray_address, ray_num_gpus, ray_num_cpus):
    if not todo:
        return
    if backend == "local" and plan.workers > 1:
        run_processes(job, todo, plan.devices, plan.workers, plan.retries, fault_hook, emit)
    elif backend == "local":
        run_local(job, todo, plan.devices, plan.retries, fault_hook, emit)
    else:
        gpus = ray_num_gpus if ray_num_gpus is not None else 0.0
        run_ray(job, todo, plan.retries, fault_hook, emit, ray_address, plan.devices or "auto", gpus, ray_num_cpus)


def run_sweep(config: SweepConfig | dict | str | Path, out_dir, resume=False, backend="local", chunk=None,
              devices=None, quiet=False, retries=None, report=True, ray_address=None, ray_num_gpus=None,
              ray_num_cpus=None, on_chunk_done=None, fault_hook=None, log=None, workers=1) -> SweepResult:
    """Runs (or resumes) a sweep into out_dir (docs/sweep_format.md).

    Everything (config, options, devices, the output folder, every sample) is checked before anything runs.
    devices: local backend Warp devices (one worker each; default every CUDA device, else ["cpu"]); for Ray the
      device inside each task ("auto": cuda:0 if the task got a GPU). workers: N > 1 local workers, one core each (a
      thread of this process and N - 1 spawned processes; 1: the threads above; 0: one per core), worker i on
      devices[i % len(devices)]; fault_hook must then be picklable (a module-level function).
      on_chunk_done(chunk, rows): called after a chunk file is durably written (raising there aborts the sweep, as
      a kill would). fault_hook(chunk, attempt):
      called before each chunk attempt inside the worker (tests inject failures with it).
    An interrupt (KeyboardInterrupt) propagates after the workers stopped; finished chunk files are kept.
    """
    t0 = time.perf_counter()
    log = log or (lambda msg: print(msg, file=sys.stderr))
    plan = _plan(config, backend, chunk, retries, devices, workers)
    config, out = plan.config, Path(out_dir)
    chunk = check_output(out, config, resume, plan.chunk_arg, plan.chunk)
    job = Job(config, chunk)
    check_samples(config, job.values)
    columns = column_names(config)
    start_output(out, config, job)
    done_rows, todo = finished_chunks(out, job, columns)
    result = SweepResult(out, [], skipped_chunks=sorted(done_rows), config=config)
    n_done = sum(len(r) for r in done_rows.values())
    if done_rows and not quiet:
        log(f"resume: {len(done_rows)} of {job.n_chunks} chunks ({n_done} samples) already done")

    from tqdm import tqdm

    bar = tqdm(total=job.n, initial=n_done, unit="sample", desc="sweep", disable=quiet, file=sys.stderr,
               dynamic_ncols=True)

    def emit(kind, c, rows, errors):
        if kind == "ok":
            write_chunk(out, c, columns, rows)
            done_rows[c] = rows
            result.computed_chunks.append(c)
            if errors:
                result.retried[c] = errors
                log(f"chunk {c} succeeded after {len(errors)} failed attempt(s): {errors[-1]}")
        else:
            result.failed[c] = errors
            log(f"chunk {c} FAILED after {len(errors)} attempt(s) (samples {job.ids(c)[0]}..{job.ids(c)[-1]}): "
                f"{errors[-1]}")
        bar.update(len(job.ids(c)))
        bar.set_postfix(failed_chunks=len(result.failed), refresh=False)
        if kind == "ok" and on_chunk_done is not None:
            on_chunk_done(c, rows)

    try:
        _run_chunks(plan, job, todo, backend, emit, fault_hook, ray_address, ray_num_gpus, ray_num_cpus)
    finally:
        bar.close()
    result.rows = merged_rows(config, job, done_rows, result.failed)
    write_results(out, config, result.rows)
    write_failures(out, result.failed, result.retried)
    result.influence = write_report(out, config, result.rows) if report else influence(result.rows,
                                                                                         config.param_names)
    result.elapsed = time.perf_counter() - t0
    return result
