"""Fills a Warp kernel cache with CUDA binaries on a machine without a GPU, so that a GPU machine that is lent for
minutes spends none of them compiling (issue 16: the H100 session-5 runs loaded in 0.4 s what took 2-4 min).

Runs a Python script (with its arguments) on the CPU; every Warp module that script loads is also compiled ahead of
time for each CUDA architecture asked for (`wp.compile_aot_module`, NVRTC inside Warp's native library: no driver,
no GPU). Warp names a CUDA binary by its module's content hash and the launch's block size, so a GPU process with the
same code, the same Warp and this cache (WARP_CACHE_PATH or wp.config.kernel_cache_dir) loads the binary instead of
compiling it. Only modules the script loads are compiled: run the script with small sizes (a batch of 1, a few
steps); kernel values do not enter the hash, sizes and batch do not either.

  python bench/fill_cuda_cache.py --cache /tmp/kc --arch 90 -- bench/gpu_round2.py --device cpu --quick
  # then on the GPU machine: WARP_CACHE_PATH=/tmp/kc python bench/gpu_round2.py --device cuda:0

--arch 90 writes sm_90 cubins (H100, H200); add --ptx 75 for the PTX that Warp uses where the driver is older than
its NVRTC. A module launched with a block size other than its default (the linear-solver variants of 128 threads)
is compiled for that size too when --block-dims names it.
"""
from __future__ import annotations

import argparse
import os
import runpy
import sys
import time


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cache", required=True, help="kernel cache folder to fill (Warp adds its version folder)")
    p.add_argument("--arch", default="90", help="comma-separated CUDA architectures for cubins (90: sm_90)")
    p.add_argument("--ptx", default="", help="comma-separated architectures for PTX as well (e.g. 75)")
    p.add_argument("--block-dims", default="", help="extra comma-separated block sizes to compile every module for")
    p.add_argument("script", help="the Python script to run on the CPU, then its arguments after --")
    p.add_argument("args", nargs=argparse.REMAINDER)
    a = p.parse_args(argv)
    try:
        a.targets = [(int(x), False) for x in a.arch.split(",") if x] + [(int(x), True) for x in a.ptx.split(",") if x]
        a.blocks = [int(x) for x in a.block_dims.split(",") if x]
    except ValueError:
        p.error(f"--arch, --ptx and --block-dims take comma-separated integers, got {a.arch!r}, {a.ptx!r}, "
                f"{a.block_dims!r}")
    if not os.path.isfile(a.script):
        p.error(f"script {a.script!r} is not a file")
    if a.args[:1] == ["--"]:
        a.args = a.args[1:]
    return a


class CudaFiller:
    """Wraps Warp's Module.load: after each load on the CPU, compiles that module for every target once."""

    def __init__(self, targets, blocks=()):
        from warp._src import context

        self.context, self.targets, self.blocks = context, list(targets), list(blocks)
        self.done, self.log = set(), []
        self._original = context.Module.load

    def __enter__(self):
        filler = self

        def load(module, device, *args, **kwargs):
            result = filler._original(module, device, *args, **kwargs)
            filler.compile(module)
            return result

        self.context.Module.load = load
        return self

    def __exit__(self, *exc):
        self.context.Module.load = self._original

    def compile(self, module):
        default = module.options.get("block_dim")
        for block in [None, *self.blocks]:
            if block is not None:
                module.options["block_dim"] = block
            try:
                ident = module.get_module_identifier(block)
                if ident in self.done:
                    continue
                self.done.add(ident)
                t0 = time.perf_counter()
                for arch, ptx in self.targets:
                    self.context.compile_aot_module(module, arch=arch, use_ptx=ptx)
                self.log.append((ident, time.perf_counter() - t0, ""))
            except Exception as e:  # noqa: BLE001 - a module that does not build for CUDA is reported, not fatal
                self.log.append((module.name, 0.0, f"{type(e).__name__}: {e}"))
            finally:
                module.options["block_dim"] = default


def main(argv=None) -> int:
    a = _parse(sys.argv[1:] if argv is None else argv)
    import warp as wp

    wp.config.kernel_cache_dir = a.cache
    with CudaFiller(a.targets, a.blocks) as filler:
        sys.argv = [a.script, *a.args]
        sys.path.insert(0, os.path.dirname(os.path.abspath(a.script)))
        try:
            runpy.run_path(a.script, run_name="__main__")
        except SystemExit as e:
            if e.code not in (None, 0):
                print(f"fill_cuda_cache: {a.script} exited with {e.code}", file=sys.stderr)
    print(f"fill_cuda_cache: {len(filler.log)} module(s) for {a.targets} in {wp.config.kernel_cache_dir}",
          file=sys.stderr)
    for ident, secs, err in filler.log:
        print(f"  {ident}: {err or f'{secs:.1f} s'}", file=sys.stderr)
    return 1 if any(err for _, _, err in filler.log) else 0


if __name__ == "__main__":
    sys.exit(main())
