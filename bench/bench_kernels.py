"""Kernel-level throughput: beam residual+tangent evaluations per second and structured Newton solves per
second against batch size (two-link FF system, h = 1e-3 iteration matrix). The warm-up (initialisation and a
first step, which compile or load every kernel) is timed apart from the steady state. Prints a markdown table
headed by the device, commit and settings and writes it to --out (default bench/out/bench_kernels_<device>.md).

  python bench/bench_kernels.py --device cuda:0 --batches 1024,16384,65536
"""
import argparse
import os
import sys
import time

import warp as wp

import flexwarp  # noqa: F401
from flexwarp.errors import InputError
from flexwarp.io.atomic import check_writable, write_text
from flexwarp.kernels import beam_element
from flexwarp.provenance import device_name, git_commit
from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions, assemble, linear_solve

OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")


def timed(fn, reps, device):
    """Mean time of `reps` calls after a first, untimed one [s]."""
    fn()
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / reps


def bench_batch(batch, elements, reps, device):
    b, _ = two_link(model="FF", elements=elements)
    model, state = b.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-3, use_graphs=False))
    t0 = time.perf_counter()
    sim.initialize(state)
    sim.step(state)  # compiles or loads every kernel
    wp.synchronize_device(device)
    warm = time.perf_counter() - t0
    ws = sim.ws
    ws.active.fill_(1)
    f = wp.float64
    s = sim.s

    def beam():
        wp.launch(beam_element.beam_elements, dim=(model.n_elem, batch),
                  inputs=[model.elem_node, model.elem_length, model.elem_d0, model.elem_stiffness, ws.active,
                          ws.pose, ws.tan, f(s), f(s)],
                  outputs=[ws.eres, ws.ediag, ws.offd], device=device)

    def asm():
        assemble(model, ws, state, ws.pose, ws.tan, ws.q, ws.v, ws.vdot, ws.lam, s, s, s * sim.beta_p,
                 s * sim.gamma_p, time_offset=1e-3)

    def solve():
        linear_solve(model, ws, "structured")

    t_beam = timed(beam, reps, device)
    t_asm = timed(asm, reps, device)
    # the structured solve destroys its input: re-assemble inside the timed region and subtract assembly
    t_both = timed(lambda: (asm(), solve()), reps, device)
    t_solve = max(t_both - t_asm, 1e-9)
    return (f"| {batch} | {batch * model.n_elem / t_beam:.4g} | {t_beam * 1e6:.1f} | {batch / t_solve:.4g} | "
            f"{t_solve * 1e6:.1f} | {t_asm * 1e6:.1f} | {warm:.2f} |")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu", help="Warp device")
    p.add_argument("--batches", default="1,64,1024", help="comma-separated batch sizes")
    p.add_argument("--elements", type=int, default=10, help="beam elements per link of the FF arm")
    p.add_argument("--reps", type=int, default=10, help="timed repetitions after the first call")
    p.add_argument("--out", help="markdown table to write (default bench/out/bench_kernels_<device>.md)")
    a = p.parse_args(argv)
    out = a.out or os.path.join(OUT_DIR, f"bench_kernels_{a.device.replace(':', '')}.md")
    check_writable(out, "--out")
    wp.init()
    head = (f"### bench_kernels: {device_name(a.device)}, commit {git_commit()}, warp {wp.__version__}, "
            f"{time.strftime('%Y-%m-%d')}\n\n"
            f"FF{a.elements} (two links), h = 1e-3 iteration matrix, batches {a.batches}, {a.reps} timed calls after "
            "an untimed one; warm-up = initialisation and first step (compile/load), float64.\n\n"
            "| batch | beam evals/s | us per beam launch | structured solves/s | us per solve launch | "
            "assembly (all kernels) us | warm-up [s] |\n"
            "|---|---|---|---|---|---|---|\n")
    print(head, end="")
    lines = []
    for batch in [int(x) for x in a.batches.split(",")]:
        line = bench_batch(batch, a.elements, a.reps, a.device)
        print(line, flush=True)
        lines.append(line)
    write_text(out, head + "\n".join(lines) + "\n")
    print(f"\ntable: {out}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except InputError as e:
        print(f"bench_kernels: {e}", file=sys.stderr)
        sys.exit(2)
