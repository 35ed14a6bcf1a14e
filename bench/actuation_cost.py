"""What tendons and rest-strain inputs cost per step (issue 13): a clamped silicone arm of 20 elements under
gravity, stepped by GeneralizedAlpha at h = 1e-2, without actuation, with four straight tendons at 90 degrees, and
with curvature inputs on every element. Prints one table (device, commit, batch, settings); compile time is
excluded (warm-up steps before timing).

    python bench/actuation_cost.py [--device cuda:0] [--batch 1 64 1024] [--steps 50]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np
import warp as wp

from flexwarp.actuation import set_strain_input, set_tendon_tension
from flexwarp.builder import SceneBuilder
from flexwarp.provenance import device_name, git_commit
from flexwarp.runtime import init_warp
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions

SILICONE = Material(E=1.0e6, nu=0.45, rho=1100.0)
ROD = Section.circle(0.02)


def arm(kind: str, elements: int = 20) -> SceneBuilder:
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    beam = b.add_beam((0, 0, 0), (0.4, 0, 0), elements, ROD, SILICONE)
    b.add_joint("rigid", None, beam.first)
    if kind == "tendons":
        for k in range(4):
            a = k * math.pi / 2
            b.add_tendon(beam, offset=(0.008 * math.cos(a), 0.008 * math.sin(a)))
    elif kind == "curvature":
        b.add_rest_strain(beam, components=("kappa_y", "kappa_z"), per_element=True)
    return b


def time_step(kind: str, batch: int, steps: int, device: str) -> tuple[float, float, int]:
    model, state = arm(kind).finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2))
    sim.initialize(state)  # at rest, inputs 0 (a moment at t = 0 on near-massless rotations: see formulation Sec. 11)
    rng = np.random.default_rng(0)
    if kind == "tendons":
        set_tendon_tension(model, state, rng.uniform(0.0, 3.0, (batch, 4)))
    elif kind == "curvature":
        set_strain_input(model, state, rng.uniform(-2.0, 2.0, (batch, model.n_strain_input)))
    for _ in range(5):  # compile and capture
        sim.step(state)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(state)
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / steps, float(state.newton_iters.numpy().mean()), int(state.frozen.numpy().sum())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 64])
    p.add_argument("--steps", type=int, default=50)
    args = p.parse_args(argv)
    init_warp()
    print(f"device {device_name(args.device)}, commit {git_commit()}, 20 elements, h = 1e-2, {args.steps} steps")
    print("| batch | actuation | ms / step | instance-steps / s | Newton iterations | failed |")
    print("|---:|---|---:|---:|---:|---:|")
    for batch in args.batch:
        for kind in ("none", "tendons", "curvature"):
            t, it, failed = time_step(kind, batch, args.steps, args.device)
            print(f"| {batch} | {kind} | {t * 1e3:.3f} | {batch / t:.3g} | {it:.1f} | {failed} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
