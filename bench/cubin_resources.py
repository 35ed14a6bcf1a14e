"""Registers and local memory per thread of flexwarp's CUDA kernels, without a GPU: each module is compiled ahead of
time for an architecture (wp.compile_aot_module, NVRTC inside Warp's native library; no driver needed) to a cubin,
and the per-kernel attributes are read from its ELF .nv.info sections (EIATTR_REGCOUNT: registers per thread;
EIATTR_FRAME_SIZE / EIATTR_MIN_STACK_SIZE: the local-memory frame per thread, where spilled registers and arrays
indexed at run time live). A frame > 0 in a kernel of 6x6 blocks means local-memory traffic per instance.

  python bench/cubin_resources.py --arch 90 --out bench/out/cubin_resources_sm90.md
"""
from __future__ import annotations

import argparse
import importlib
import struct
import sys
import tempfile
import time

import warp as wp

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp.io.atomic import check_writable, write_text
from flexwarp.provenance import git_commit

MODULES = ("linear_solvers", "beam_element", "nodes", "joints", "generalized_alpha", "block_solve")
ATTRS = {0x11: "frame", 0x12: "min_stack", 0x23: "max_stack", 0x2F: "regs"}  # EIATTR_* with (symbol, value)


def _sections(data):
    shoff = struct.unpack_from("<Q", data, 0x28)[0]
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x3A)
    secs = []
    for i in range(shnum):
        name, typ, _, _, off, size, link, info, _, _ = struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize)
        secs.append(dict(name=name, type=typ, off=off, size=size, link=link, info=info))
    strtab = secs[shstrndx]["off"]
    for s in secs:
        s["name"] = _cstr(data, strtab + s["name"])
    return secs


def _cstr(data, off):
    return data[off:data.index(b"\0", off)].decode()


def cubin_kernels(path):
    """{kernel symbol: {"regs", "frame", "min_stack", "max_stack"}} of a cubin (ELF64, little-endian)."""
    data = open(path, "rb").read()
    if data[:4] != b"\x7fELF" or data[4] != 2:
        raise ValueError(f"{path}: not an ELF64 cubin")
    secs = _sections(data)
    symtab = next(s for s in secs if s["type"] == 2)
    strtab = secs[symtab["link"]]["off"]
    syms = [_cstr(data, strtab + struct.unpack_from("<I", data, symtab["off"] + 24 * j)[0])
            for j in range(symtab["size"] // 24)]
    out = {}
    for s in secs:
        if not s["name"].startswith(".nv.info"):
            continue
        o, end = s["off"], s["off"] + s["size"]
        while o < end:
            fmt, attr = data[o], data[o + 1]
            if fmt == 4:  # EIFMT_SVAL: u16 size, payload
                size = struct.unpack_from("<H", data, o + 2)[0]
                payload, o = data[o + 4:o + 4 + size], o + 4 + size
            else:  # EIFMT_NVAL (no value) or BVAL/HVAL (2 bytes)
                payload, o = b"", o + (4 if fmt in (2, 3) else 2)
            if attr in ATTRS and len(payload) == 8:
                sym, val = struct.unpack("<II", payload)
                out.setdefault(syms[sym], {})[ATTRS[attr]] = val
    return {k: v for k, v in out.items() if k.endswith("_cuda_kernel_forward")}


def variant_modules():
    """(label, Warp module) of the issue-16 variant kernels (their own modules, some with their own launch bounds)."""
    from flexwarp.kernels import beam_element, linear_solvers

    out = {}
    for kernel, _ in linear_solvers.STRUCTURED_VARIANTS.values():
        out.setdefault(kernel.module.name, kernel.module)
    out[beam_element.beam_elements_cols.module.name] = beam_element.beam_elements_cols.module
    return [(name.replace("flexwarp.kernels.", "") if name.startswith("flexwarp.") else "(own module)", mod)
            for name, mod in out.items()]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arch", type=int, default=90, help="CUDA compute capability (90 = H100)")
    p.add_argument("--modules", default=",".join(MODULES), help="flexwarp.kernels modules (short names)")
    p.add_argument("--no-variants", action="store_true", help="leave out the issue-16 variant modules")
    p.add_argument("--out", help="markdown table to write")
    a = p.parse_args(argv)
    if a.out:
        check_writable(a.out, "--out")
    wp.init()
    lines = []
    mods = []
    for name in a.modules.split(","):
        try:
            mods.append((name, importlib.import_module(f"flexwarp.kernels.{name}")))
        except ModuleNotFoundError:
            p.error(f"--modules: no module flexwarp.kernels.{name} (give names such as nodes,joints)")
    if not a.no_variants:
        mods += variant_modules()
    with tempfile.TemporaryDirectory() as tmp:
        for name, mod in mods:
            t0 = time.perf_counter()
            path = wp.compile_aot_module(mod, arch=a.arch, module_dir=tmp, use_ptx=False)[0]
            dt = time.perf_counter() - t0
            for sym, v in sorted(cubin_kernels(path).items()):
                kernel = sym.rsplit("_", 4)[0]
                lines.append(f"| {name} | {kernel} | {v.get('regs', '-')} | {v.get('frame', 0)} | "
                             f"{v.get('min_stack', 0)} | {dt:.1f} |")
    head = (f"### cubin_resources: sm_{a.arch} (offline NVRTC, warp {wp.__version__}), commit {git_commit()}, "
            f"{time.strftime('%Y-%m-%d')}\n\n| module | kernel | registers/thread | local frame [B/thread] | "
            "min stack [B] | module compile [s] |\n|---|---|---|---|---|---|\n")
    print(head + "\n".join(lines))
    if a.out:
        write_text(a.out, head + "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
