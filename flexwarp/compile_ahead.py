"""Compiling Warp kernel modules ahead of their first launch, in background threads (cold start, issue 16 item 7).

Warp compiles a kernel module on its first launch, on the launching thread. On the CPU almost all of that is the
native compile in warp-clang, which runs with the GIL released, so another thread can simulate (or import) while it
runs. CompileAhead(names, device, threads) loads the named modules, in that order, in `threads` background threads
while the caller goes on. A launch on any other thread of a module that is still being compiled waits for it
instead of compiling it a second time (a lock per module around its Module.load, removed by close()); one that no
thread has started yet is moved to the front of the queue and waited for. The code is Warp's ordinary build (same
options, same cache entries), so results are the same with and without it; a module that fails to build in the
background is left to the first launch, which reports the error as it would without CompileAhead.

Warp builds a clang precompiled header of its runtime headers on a thread's first CPU compile (about 1.5 s of CPU
here) and keeps one per thread; the other threads here start after the first thread's first module and reuse its
header, so more threads cost no more headers. Give the smallest module first. Modules not named are compiled on
their first launch as usual.
"""
from __future__ import annotations

import importlib
import os
import threading

import warp as wp

from flexwarp.errors import InputError

THREADS_ENV = "FLEXWARP_COMPILE_THREADS"
"""Environment variable: background compile threads (0: none, compile on first launch as Warp does)."""


def default_threads() -> int:
    """$FLEXWARP_COMPILE_THREADS if set, else one per core up to 4 where there are at least 2 cores, else 0."""
    text = os.environ.get(THREADS_ENV, "").strip()
    if text:
        try:
            value = int(text)
        except ValueError:
            value = -1
        if value < 0:
            raise InputError(f"{THREADS_ENV}: expected an integer >= 0, got {text!r}")
        return value
    cores = os.cpu_count() or 1
    return min(cores, 4) if cores >= 2 else 0


def _share_pch_dir(owner: int):
    """Makes the calling thread use the precompiled-header folder of thread `owner` where that holds a finished
    header (Warp 1.19 keeps one folder per thread, runtime._pch_dirs, and builds the header on a thread's first CPU
    compile; a finished one is only read). Without one, or on another Warp, the thread keeps its own."""
    from warp._src.context import runtime

    dirs, lock = getattr(runtime, "_pch_dirs", None), getattr(runtime, "_pch_dirs_lock", None)
    if not isinstance(dirs, dict) or lock is None:
        return
    with lock:
        folder = dirs.get(owner)
        if folder is not None and any(f.endswith(".pch") for f in os.listdir(folder.name)):
            dirs.setdefault(threading.get_ident(), folder)


class CompileAhead:
    """Loads Warp modules `names` (dotted Python module names, e.g. "flexwarp.kernels.nodes") on `device` in
    `threads` background threads, in the given order. Use as a context manager or call close() when done.

    loaded_by: {name: thread name} of the thread that did each module's first load (compile or cache read);
    errors: {name: exception} of background builds that failed (the first launch then reports them)."""

    def __init__(self, names, device="cpu", threads: int | None = None):
        self.device = wp.get_device(device)
        self.names = list(dict.fromkeys(names))
        self.threads = default_threads() if threads is None else int(threads)
        self.loaded_by: dict[str, str] = {}
        self.errors: dict[str, BaseException] = {}
        self._todo = list(self.names)
        self._todo_lock = threading.Lock()
        self._stop = threading.Event()
        self._wrapped = {}
        self._done: dict[str, threading.Event] = {}
        self._workers = []
        if self.threads <= 0 or not self.names:
            self._todo = []
            return
        for name in self.names:
            importlib.import_module(name)
            self._wrap(name, wp.get_module(name))
        self._first_done = threading.Event()
        self._pch_owner = None
        self._workers = [threading.Thread(target=self._work, args=(k,), name=f"flexwarp-compile-{k}", daemon=True)
                         for k in range(min(self.threads, len(self.names)))]
        for t in self._workers:
            t.start()

    def _wrap(self, name, module):
        """Module.load of `module` behind a lock: one thread builds, the others wait for it and reuse it. A thread
        of the caller's that needs a module no background thread has started moves it to the front of the queue
        and waits for it (building it itself would first cost it a precompiled header of its own)."""
        lock = threading.Lock()
        original = module.load  # the bound method
        self._done[name] = done = threading.Event()

        def load(*args, **kwargs):
            if not done.is_set() and threading.current_thread() not in self._workers:
                with self._todo_lock:
                    if name in self._todo:
                        self._todo.remove(name)
                        self._todo.insert(0, name)
                done.wait()
            with lock:
                if name not in self.loaded_by and not module.execs:
                    self.loaded_by[name] = threading.current_thread().name
                return original(*args, **kwargs)

        module.load = load  # an instance attribute: Warp's launches call kernel.module.load(device, ...)
        self._wrapped[name] = module

    def _work(self, k):
        if k == 0:
            self._pch_owner = threading.get_ident()
        else:  # the first thread's first compile builds the precompiled header; the others then reuse it
            self._first_done.wait()
            _share_pch_dir(self._pch_owner)
        while not self._stop.is_set():
            with self._todo_lock:
                if not self._todo:
                    break
                name = self._todo.pop(0)
            try:
                wp.force_load(device=self.device, modules=[wp.get_module(name)], max_workers=0)  # as a launch would
            except Exception as e:  # noqa: BLE001 - left to the first launch, which raises it as usual
                self.errors[name] = e
            finally:
                self._done[name].set()
                if k == 0:
                    self._first_done.set()
        self._first_done.set()
        self._release()

    def _release(self):
        """Once no background thread will take them, the modules still queued are left to their first launch."""
        if self._stop.is_set() or not any(t.is_alive() for t in self._workers if t is not threading.current_thread()):
            with self._todo_lock:
                names, self._todo = self._todo, []
            for name in names:
                self._done[name].set()

    def wait(self):
        """Blocks until every background thread has finished."""
        for t in self._workers:
            t.join()

    def close(self, wait: bool = True):
        """Stops handing out modules, waits for the threads (wait=True) and removes the per-module locks."""
        self._stop.set()
        self._release()
        if wait:
            self.wait()
        for module in self._wrapped.values():
            module.__dict__.pop("load", None)
        self._wrapped = {}

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(wait=exc_type is None)
        return False
