"""Where the chunks of a sweep run, with retries: the local backend (one worker thread per Warp device) and the
Ray backend (one task per chunk). Results do not depend on the backend, the devices or the chunk size.

Both report each chunk through ``emit(kind, chunk, rows, errors)`` ("ok" or "failed") in the calling thread; a
chunk that raises is retried up to `retries` times (locally possibly on another device), then reported failed.
"""
from __future__ import annotations

import contextlib
import dataclasses
import queue
import threading

from flexwarp.errors import InputError
from flexwarp.io.devices import check_device
from flexwarp.studies.sweep.chunk import ChunkCancelled, Job, simulate_chunk


def default_devices() -> list:
    """Every CUDA device, else ["cpu"]."""
    import warp as wp

    n = wp.get_cuda_device_count()
    return [f"cuda:{i}" for i in range(n)] if n else ["cpu"]


def device_list(devices) -> list:
    """Warp device names from "cpu", "cuda:0,cuda:1" or a list; each one checked to exist here."""
    if isinstance(devices, str):
        devices = [d.strip() for d in devices.split(",") if d.strip()]
    devices = list(devices)
    if not devices:
        raise InputError("--device: the device list is empty")
    return [check_device(d) for d in devices]


class SetupLock:
    """Readers-writer lock (writers first) of the local worker threads. Warp's CPU graph capture is global to the
    process (a capture records every CPU launch of every thread), so each chunk's set-up, initialisation and first
    step (where GeneralizedAlpha captures its graphs) run exclusively; the later steps of all workers share it.
    Several CPU workers give no speed-up with the current solver (its many short launches hold the GIL): for CPU
    parallelism use the Ray backend, whose tasks are processes."""

    def __init__(self):
        self._c = threading.Condition()
        self._readers = 0
        self._writer = False
        self._waiting = 0

    @contextlib.contextmanager
    def shared(self):
        with self._c:
            while self._writer or self._waiting:
                self._c.wait()
            self._readers += 1
        try:
            yield
        finally:
            with self._c:
                self._readers -= 1
                if not self._readers:
                    self._c.notify_all()

    @contextlib.contextmanager
    def exclusive(self):
        with self._c:
            self._waiting += 1
            while self._writer or self._readers:
                self._c.wait()
            self._waiting -= 1
            self._writer = True
        try:
            yield
        finally:
            with self._c:
                self._writer = False
                self._c.notify_all()


def _warmup(job: Job, devices):
    """One step of one sample per device in the calling thread, so that every Warp module the run needs is
    imported, compiled and loaded before worker threads start."""
    cfg = dataclasses.replace(job.config, t_end=job.config.dt)
    for d in dict.fromkeys(devices):
        try:
            simulate_chunk(cfg, [0], job.values[:1], device=d)
        except Exception:  # noqa: BLE001 - a real failure shows up (retried, reported) in the chunk that hits it
            pass


def _local_worker(job, dev, tasks, results, stop, retries, fault_hook, lock):
    """Pulls chunks until the queue is empty or `stop` is set; a chunk that raises goes back to the queue."""
    import warp as wp

    while not stop.is_set():
        try:
            c, attempt, errors = tasks.get_nowait()
        except queue.Empty:
            return
        try:
            with wp.ScopedDevice(dev):
                rows = job.run(c, dev, fault_hook, attempt, lock, stop)
        except ChunkCancelled:
            return
        except Exception as e:  # noqa: BLE001 - every chunk failure is retried and reported
            errors = errors + [f"attempt {attempt + 1} on {dev}: {type(e).__name__}: {e}"]
            if attempt < retries:
                tasks.put((c, attempt + 1, errors))
            else:
                results.put(("failed", c, None, errors))
            continue
        results.put(("ok", c, rows, errors))


def run_local(job: Job, todo, devices, retries, fault_hook, emit):
    """One worker thread per device pulls chunks from a shared queue. On an interrupt (Ctrl-C in this thread)
    the workers stop between steps and the interrupt propagates; emitted chunks are kept."""
    if len(devices) > 1:
        _warmup(job, devices)
    tasks = queue.Queue()
    for c in todo:
        tasks.put((c, 0, []))
    results = queue.Queue()
    stop = threading.Event()
    lock = SetupLock() if len(devices) > 1 else None
    threads = [threading.Thread(target=_local_worker, args=(job, d, tasks, results, stop, retries, fault_hook, lock),
                                name=f"flexwarp-sweep-{d}", daemon=True) for d in devices]
    for th in threads:
        th.start()
    pending = len(todo)
    try:
        while pending:
            try:
                item = results.get(timeout=0.1)
            except queue.Empty:
                if not any(th.is_alive() for th in threads) and results.empty():
                    raise RuntimeError("sweep workers stopped with chunks left (internal error)") from None
                continue
            pending -= 1
            emit(*item)
    finally:
        stop.set()
        for th in threads:
            th.join()


def _ray_task(job, c, attempt, fault_hook, device):
    import warp as wp

    wp.config.quiet = True
    if device in (None, "auto"):
        import ray

        device = "cuda:0" if ray.get_gpu_ids() and wp.get_cuda_device_count() else "cpu"
    return job.run(c, device, fault_hook, attempt)


def import_ray():
    try:
        import ray
    except ImportError:
        raise InputError("backend 'ray' needs the ray package, which is not installed: pip install 'flexwarp[ray]' "
                         "(or use --backend local)") from None
    return ray


def run_ray(job: Job, todo, retries, fault_hook, emit, address=None, device=None, num_gpus=0.0, num_cpus=None):
    """Each chunk is a Ray task (one CPU, num_gpus GPUs); failed tasks (exceptions, crashed workers) are resubmitted
    up to `retries` times, then reported failed. A Ray instance started here is shut down at the end (also on an
    interrupt, which cancels the tasks in flight)."""
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kw = dict(address=address, ignore_reinit_error=True, log_to_driver=False)
        if address is None:
            kw.update(include_dashboard=False, num_cpus=num_cpus)
        ray.init(**kw)
        started = True
    try:
        task = ray.remote(num_cpus=1, num_gpus=num_gpus, max_retries=0)(_ray_task)
        job_ref = ray.put(job)
        inflight = {}

        def submit(c, attempt, errors):
            inflight[task.remote(job_ref, c, attempt, fault_hook, device)] = (c, attempt, errors)

        for c in todo:
            submit(c, 0, [])
        while inflight:
            done, _ = ray.wait(list(inflight), num_returns=1)
            ref = done[0]
            c, attempt, errors = inflight.pop(ref)
            try:
                rows = ray.get(ref)
            except Exception as e:  # noqa: BLE001 - RayTaskError, WorkerCrashedError, ...
                cause = getattr(e, "cause", None) or e
                errors = errors + [f"attempt {attempt + 1} (ray): {type(cause).__name__}: {str(cause).strip()[-500:]}"]
                if attempt < retries:
                    submit(c, attempt + 1, errors)
                else:
                    emit("failed", c, None, errors)
                continue
            emit("ok", c, rows, errors)
    finally:
        if started:
            ray.shutdown()
