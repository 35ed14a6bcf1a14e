"""Cost of trajectory derivatives against the forward run (issue 14 item 7): the adjoint gradient of a tip-tracking
cost over every step's inputs and P parameters, and the forward sensitivities to P parameters, each divided by the
time of the plain forward run (initialize, then GeneralizedAlpha.step with graphs replayed) of the same model,
batch and steps; each time is the fastest of --repeat runs.

Targets: gradient / forward <= 3; sensitivities / forward <= 1 + 0.5 P. Model: the FF two-link arm (quarter turn
of joint 1, passive damped elbow), parameters: the sectional stiffness, the elbow damping, the payload, the link
mass density scale (the first P of them). Prints a markdown table headed by device, commit and settings and writes
it to --out (bench_gradients_<device>.md, .json). Compile time (one warm-up call of each path on a short run) is
reported apart from the steady-state times.

  python bench/bench_gradients.py --device cpu --batches 1,64 --steps 50
  python bench/bench_gradients.py --device cuda:0 --batches 1,4096 --steps 100 --out DIR
  python bench/bench_gradients.py --device cpu --batches 1,64 --dense     # the dense reference path
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import warp as wp

import flexwarp  # noqa: F401  (sets the Warp log level)
from flexwarp.derivatives import NodePoint, Param, Rollout, TrackingCost, sensitivities, vjp
from flexwarp.errors import InputError
from flexwarp.io.atomic import check_writable, write_text
from flexwarp.provenance import device_name, git_commit
from flexwarp.scenes.two_link_arm import TwoLinkSpec, two_link
from flexwarp.solver import GeneralizedAlpha, SolverOptions

OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")
WARM_STEPS = 3


def build(batch, elements, device):
    b, hd = two_link(TwoLinkSpec(model="FF", elements=elements, drive="rest-to-rest", drive_amplitude=math.pi / 2,
                                 drive_duration=2.0, joint_damping=0.05, payload=0.5))
    model, state = b.finalize(batch=batch, device=device)
    return model, state, hd


def parameters(model, hd, count):
    damp = np.zeros((model.n_joint, 3))
    damp[hd.joint2, 0] = 1.0
    all_params = [Param.scale("elem_stiffness", name="stiffness"), Param.direction("elbow_damping",
                  joint_damping=damp), Param.payload(hd.tip_node, tuple(hd.tip_offset)),
                  Param.scale("node_mass", name="mass")]
    return all_params[:count]


def timed(fn, repeat=1):
    """(fastest of `repeat` wall times [s], last result)."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        wp.synchronize()
        best = min(best, time.perf_counter() - t0)
    return best, out


def forward_time(model, state, options, steps, repeat):
    sim = GeneralizedAlpha(model, options)
    st = state.copy()
    sim.initialize(st)
    for _ in range(WARM_STEPS):
        sim.step(st)
    wp.synchronize()

    def run():
        st.assign(state)
        sim.initialize(st)
        for _ in range(steps):
            sim.step(st)
    return timed(run, repeat)[0]


def case(batch, args, options):
    model, state, hd = build(batch, args.elements, args.device)
    row = dict(batch=batch, n=model.n, steps=args.steps)
    row["forward_s"] = forward_time(model, state, options, args.steps, args.repeat)
    outputs = [NodePoint(hd.tip_node, tuple(hd.tip_offset))]
    target = np.array([0.0, 3.0, 0.0])
    cost = TrackingCost(target)
    # adjoint: every step's inputs (elbow force) and P parameters
    ro = Rollout(model, options, outputs=outputs, params=parameters(model, hd, args.params),
                 checkpoint=args.checkpoint)
    if args.dense:
        ro.jac.set_structured(False)
    row["path"] = "block" if ro.jac.structured else "dense"
    warm_s, _ = timed(lambda: vjp(ro, *_run_and_cost(ro, state, cost, WARM_STEPS)))
    grad_s, (gu, gth, _) = timed(lambda: vjp(ro, *_run_and_cost(ro, state, cost, args.steps)), args.repeat)
    row.update(n_inputs=ro.n_inputs, n_params=ro.n_params, gradient_s=grad_s, gradient_warm_s=warm_s,
               gradient_ratio=grad_s / row["forward_s"])
    sens = {}
    for p in args.sens_params:
        rs = Rollout(model, options, outputs=outputs, params=parameters(model, hd, p))
        if args.dense:
            rs.jac.set_structured(False)
        timed(lambda rs=rs: sensitivities(rs, state, steps=WARM_STEPS))
        t, _ = timed(lambda rs=rs: sensitivities(rs, state, steps=args.steps), args.repeat)
        sens[p] = dict(seconds=t, ratio=t / row["forward_s"], target=1 + 0.5 * p)
    row["sensitivities"] = sens
    assert np.all(np.isfinite(gu)) and np.all(np.isfinite(gth))
    return row


def _run_and_cost(ro, state, cost, steps):
    y, tape = ro.run(state, steps=steps)
    _, gy = cost(y)
    return tape, gy


def table(rows, args) -> str:
    head = (f"# Gradient cost / forward cost (issue 14 item 7)\n\ndevice: {device_name(args.device)}; commit "
            f"{git_commit()}; model FF two-link, {args.elements} elements per link, dt {args.dt:g} s, "
            f"{args.steps} steps, rho_inf 0.5, fastest of {args.repeat} runs; step Jacobians: "
            f"{rows[0].get('path', 'block')} path; adjoint over every step's inputs and "
            f"{args.params} parameters"
            f"{'' if args.checkpoint is None else f', checkpoint every {args.checkpoint} steps'}\n\n")
    sp = args.sens_params
    cols = ["batch", "n", "forward [s]", "gradient [s]", "gradient / forward (target 3)"]
    cols += [f"sens P={p} / forward (target {1 + 0.5 * p:g})" for p in sp]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        vals = [str(r["batch"]), str(r["n"]), f"{r['forward_s']:.3f}", f"{r['gradient_s']:.3f}",
                f"{r['gradient_ratio']:.1f}"]
        vals += [f"{r['sensitivities'][p]['ratio']:.1f}" for p in sp]
        lines.append("| " + " | ".join(vals) + " |")
    warm = ", ".join(f"batch {r['batch']}: {r['gradient_warm_s']:.2f} s" for r in rows)
    return head + "\n".join(lines) + f"\n\nwarm-up of the gradient path ({WARM_STEPS} steps, compile included): " \
        f"{warm}\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--batches", default="1,64", help="comma-separated batch sizes (issue 14: 1,4096)")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--dt", type=float, default=1e-2)
    ap.add_argument("--elements", type=int, default=4, help="elements per link")
    ap.add_argument("--params", type=int, default=2, help="parameters of the adjoint gradient (1..4)")
    ap.add_argument("--sens-params", default="1,2,4", help="parameter counts of the forward sensitivities")
    ap.add_argument("--checkpoint", type=int, default=None, help="adjoint checkpoint interval (default: store all)")
    ap.add_argument("--repeat", type=int, default=3, help="timings are the fastest of this many runs")
    ap.add_argument("--dense", action="store_true", help="time the dense reference path of the step Jacobians "
                    "instead of the block path (docs/derivatives.md Sec. 5)")
    ap.add_argument("--out", default=OUT_DIR, help="output directory")
    args = ap.parse_args(argv)
    try:
        batches = [int(x) for x in args.batches.split(",")]
        args.sens_params = [int(x) for x in args.sens_params.split(",")]
        if not all(b >= 1 for b in batches) or not all(1 <= p <= 4 for p in args.sens_params + [args.params]):
            raise ValueError
    except ValueError:
        print("bench_gradients: --batches: integers >= 1; --params, --sens-params: integers in 1..4", file=sys.stderr)
        return 2
    from flexwarp.runtime import init_warp

    init_warp()
    tag = args.device.replace(":", "")
    md_path = os.path.join(args.out, f"bench_gradients_{tag}.md")
    try:
        check_writable(md_path, "--out")
    except InputError as e:
        print(f"bench_gradients: {e}", file=sys.stderr)
        return 2
    options = SolverOptions(dt=args.dt, rho_inf=0.5)
    rows = []
    for b in batches:
        rows.append(case(b, args, options))
        print(f"batch {b}: done", flush=True)
    text = table(rows, args)
    print(text)
    write_text(md_path, text)
    write_text(os.path.join(args.out, f"bench_gradients_{tag}.json"),
               json.dumps(dict(device=device_name(args.device), commit=git_commit(), rows=rows,
                               settings=dict(steps=args.steps, dt=args.dt, elements=args.elements,
                                             params=args.params, checkpoint=args.checkpoint)), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
