"""Where the chunks of a sweep run, with retries: the local backend (one worker thread per Warp device, or with
workers > 1 one worker process per core, spawned, each with its own Warp runtime) and the Ray backend (one task per
chunk). Results do not depend on the backend, the devices, the workers or the chunk size.

All report each chunk through ``emit(kind, chunk, rows, errors)`` ("ok" or "failed") in the calling thread; a
chunk that raises is retried up to `retries` times (locally possibly on another device), then reported failed.
"""
from __future__ import annotations

import contextlib
import dataclasses
import queue
import signal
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
    parallelism use worker processes (run_processes) or the Ray backend."""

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


# ---------------------------------------------------------------------------------------------
# Process backend: one worker process per core (spawn), each with its own Warp runtime and CPU device
# ---------------------------------------------------------------------------------------------

_ONE_THREAD = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def default_workers() -> int:
    """Cores this process may use (sched_getaffinity where the OS has it)."""
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def _process_main(wid, job, device, cache_dir, tasks, results, go, fault_hook):
    """Worker process: its own Warp runtime (same kernel cache), then _serve."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the workers
    import warp as wp

    from flexwarp.runtime import init_warp

    if cache_dir:
        wp.config.kernel_cache_dir = cache_dir
    init_warp()
    _serve(wid, job, device, tasks, results, go, fault_hook)


def _serve(wid, job, device, tasks, results, go, fault_hook, stop=None):
    """Loads every module the run needs (one step of one sample; worker 0 first, so that a cold kernel cache is
    compiled once; the others load it after `go`), then runs the chunks handed to it until it gets None."""
    if wid:
        go.wait()
    _warmup(job, [device])
    if not wid:
        go.set()
    results.put(("ready", wid, None, None, None))
    while True:
        task = tasks.get()
        if task is None:
            return
        c, attempt = task
        try:
            rows = job.run(c, device, fault_hook, attempt, stop=stop)
        except ChunkCancelled:
            return
        except Exception as e:  # noqa: BLE001 - every chunk failure is retried and reported by the parent
            results.put(("error", wid, c, attempt, f"{type(e).__name__}: {e}"))
            continue
        results.put(("ok", wid, c, attempt, rows))


class _Pool:
    """The parent's side of the workers: worker 0 is a thread of this process (Warp is loaded here already), workers
    1 .. n-1 are processes; which chunk each one runs, restarts of crashed processes."""

    def __init__(self, job, devices, workers, fault_hook):
        import multiprocessing as mp

        import warp as wp

        self.ctx = mp.get_context("spawn")
        self.job, self.devices, self.fault_hook = job, devices, fault_hook
        self.cache_dir = wp.config.kernel_cache_dir
        self.results = self.ctx.Queue()
        self.go = self.ctx.Event()
        self.stop_local = threading.Event()
        self.procs, self.tasks, self.current, self.ready = {}, {0: queue.Queue()}, {0: None}, set()
        for wid in range(1, workers):
            self.start(wid)
        self.local = threading.Thread(target=_serve, name="flexwarp-sweep-0", daemon=True,
                                      args=(0, job, self.device(0), self.tasks[0], self.results, self.go, fault_hook,
                                            self.stop_local))
        self.local.start()

    def wids(self) -> list:
        return [0, *self.procs]

    def device(self, wid):
        return self.devices[wid % len(self.devices)]

    def start(self, wid):
        import os

        self.tasks[wid] = self.ctx.Queue()
        self.current[wid] = None
        self.ready.discard(wid)
        saved = {k: os.environ.get(k) for k in _ONE_THREAD}
        os.environ.update({k: "1" for k in _ONE_THREAD})  # one core per worker: no BLAS threads in the children
        main = threading.current_thread() is threading.main_thread()
        if main:  # the child starts with SIGINT ignored (inherited): Ctrl-C is the parent's to handle
            old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            p = self.ctx.Process(target=_process_main, name=f"flexwarp-sweep-{wid}", daemon=True,
                                 args=(wid, self.job, self.device(wid), self.cache_dir, self.tasks[wid],
                                       self.results, self.go, self.fault_hook))
            p.start()
        finally:
            if main:
                signal.signal(signal.SIGINT, old_int)
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.procs[wid] = p

    def dead(self) -> list:
        """Workers that exited: (wid, the task they held or None, exit code)."""
        return [(w, self.current[w], p.exitcode) for w, p in self.procs.items() if p.exitcode is not None]

    def stop(self, graceful):
        if not graceful:
            self.stop_local.set()
        for q in self.tasks.values():
            q.put(None)
        self.local.join()
        for p in self.procs.values():
            p.join(timeout=10 if graceful else 0.1)
            if p.is_alive():
                p.terminate()
                p.join(timeout=5)
        self.results.close()
        for w, q in self.tasks.items():
            if w:
                q.close()


def run_processes(job: Job, todo, devices, workers, retries, fault_hook, emit):
    """`workers` workers pull chunks one at a time, as the local threads do: a thread of this process and
    workers - 1 processes (spawn context), each with its own Warp runtime (worker i on devices[i % len(devices)]).
    A chunk that raises, or whose worker process dies, is retried up to `retries` times (a dead process is
    replaced), then reported failed. Chunks are emitted in this process, so the chunk files are written here as
    before; an interrupt stops the workers and propagates."""
    pending = [(c, 0, []) for c in todo]
    pool = _Pool(job, devices, min(workers, len(todo)), fault_hook)
    left = len(todo)

    def hand_out(w):
        if w in pool.ready and pool.current[w] is None and pending:
            pool.current[w] = pending.pop(0)
            pool.tasks[w].put(pool.current[w][:2])

    def failed(task, err):
        nonlocal left
        c, attempt, errors = task
        errors = errors + [f"attempt {attempt + 1} {err}"]
        if attempt < retries:
            pending.append((c, attempt + 1, errors))
        else:
            left -= 1
            emit("failed", c, None, errors)

    graceful = False
    try:
        while left:
            try:
                kind, w, c, attempt, payload = pool.results.get(timeout=0.2)
            except queue.Empty:
                kind = None
            if kind is None:
                for w, task, code in pool.dead():
                    if w not in pool.ready:
                        raise RuntimeError(f"sweep worker process {w} exited with code {code} before it started "
                                           "(its error is above; a script that runs a sweep with workers needs "
                                           "an `if __name__ == '__main__':` guard)")
                    if task is not None:
                        failed(task, f"on {pool.device(w)}: worker process exited with code {code}")
                    pool.start(w)
            elif kind == "ready":
                pool.ready.add(w)
            else:
                task = pool.current[w]
                if task is None or task[:2] != (c, attempt):
                    continue  # a late message of a task already counted as lost
                pool.current[w] = None
                if kind == "ok":
                    left -= 1
                    emit("ok", c, payload, task[2])
                else:
                    failed(task, f"on {pool.device(w)} (worker process): {payload}")
            for w in pool.wids():
                hand_out(w)
        graceful = True
    finally:
        pool.stop(graceful)
