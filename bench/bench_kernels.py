"""Kernel-level throughput: beam residual+tangent evaluations per second and structured Newton solves per
second against batch size (two-link FF10 system, h = 1e-3 iteration matrix). Prints a markdown table and appends
it to --record.

  python bench/bench_kernels.py --device cuda:0 --batches 1024,16384,65536
"""
import argparse
import os
import platform
import sys
import time

import warp as wp

import flexwarp  # noqa: F401
from flexwarp.kernels import assembly
from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions, assemble, linear_solve

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_step import commit  # noqa: E402


def timed(fn, reps, device):
    fn()
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / reps


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cpu")
    p.add_argument("--batches", default="1,64,1024")
    p.add_argument("--elements", type=int, default=10)
    p.add_argument("--reps", type=int, default=10)
    p.add_argument("--record", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "RESULTS.md"))
    a = p.parse_args(argv)
    wp.init()
    dev = wp.get_device(a.device)
    devname = dev.name if dev.is_cuda else f"cpu ({platform.processor() or platform.machine()})"
    head = (f"\n### bench_kernels: {devname}, commit {commit()}, FF{a.elements} (two links), float64\n\n"
            "| batch | beam evals/s | us per beam launch | structured solves/s | us per solve launch | "
            "assembly (all kernels) us |\n|---|---|---|---|---|---|\n")
    print(head, end="")
    lines = []
    for batch in [int(x) for x in a.batches.split(",")]:
        b, _ = two_link(model="FF", elements=a.elements)
        model, state = b.finalize(batch=batch, device=a.device)
        sim = GeneralizedAlpha(model, SolverOptions(dt=1e-3, use_graphs=False))
        sim.initialize(state)
        sim.step(state)
        ws = sim.ws
        ws.active.fill_(1)
        f = wp.float64
        s = sim.s

        def beam():
            wp.launch(assembly.beam_elements, dim=(model.n_elem, batch),
                      inputs=[model.elem_node, model.elem_length, model.elem_d0, model.elem_stiffness, ws.active,
                              ws.pose, ws.tan, f(s), f(s)],
                      outputs=[ws.eres, ws.ediag, ws.offd], device=a.device)

        def asm():
            assemble(model, ws, state, ws.pose, ws.tan, ws.q, ws.v, ws.vdot, ws.lam, s, s, s * sim.beta_p,
                     s * sim.gamma_p, time_offset=1e-3)

        def solve():
            linear_solve(model, ws, "structured")

        t_beam = timed(beam, a.reps, a.device)
        t_asm = timed(asm, a.reps, a.device)
        # the structured solve destroys its input: re-assemble inside the timed region and subtract assembly
        t_both = timed(lambda: (asm(), solve()), a.reps, a.device)
        t_solve = max(t_both - t_asm, 1e-9)
        line = (f"| {batch} | {batch * model.n_elem / t_beam:.4g} | {t_beam * 1e6:.1f} | {batch / t_solve:.4g} | "
                f"{t_solve * 1e6:.1f} | {t_asm * 1e6:.1f} |")
        print(line, flush=True)
        lines.append(line)
    if a.record:
        with open(a.record, "a") as fh:
            fh.write(head + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
