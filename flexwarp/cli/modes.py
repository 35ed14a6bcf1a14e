"""flexwarp modes: natural frequencies and mode shapes of a TOML scene at its initial pose or at its static
equilibrium (flexwarp.derivatives.modes)."""
from __future__ import annotations

import json

import numpy as np

from flexwarp.cli import EXIT_OK
from flexwarp.cli.arg_types import positive_int

NAME = "modes"
HELP = "natural frequencies and mode shapes of a scene (at its pose or its static equilibrium)"
DESCRIPTION = """Natural frequencies [Hz] and mode shapes of a TOML scene's constrained system (driven joints held
at their values at t = 0, damping left out), at the initial pose or, with --static, at the static equilibrium
(docs/derivatives.md).

  flexwarp modes examples/scenes/two_link.toml --static --count 6
  flexwarp modes arm.toml --static --json modes.json

Rigid-body (zero-frequency) modes are counted and left out unless --include-rigid; a negative frequency marks an
unstable equilibrium. Exit codes: 0 ok, 2 bad input."""


def add_arguments(p):
    p.add_argument("scene", help="scene file (.toml), see docs/scene_format.md")
    p.add_argument("--count", type=positive_int, default=6, metavar="K", help="modes listed")
    p.add_argument("--static", action="store_true", help="solve the static equilibrium first (under gravity and "
                   "the scene's loads, driven coordinates held)")
    p.add_argument("--load-steps", type=positive_int, default=4, metavar="N", help="load steps of --static")
    p.add_argument("--include-rigid", action="store_true", help="list the rigid-body modes too")
    p.add_argument("--json", metavar="FILE.json",
                   help="write frequencies, omega^2, mode shapes and labels as JSON (default: not written)")
    p.add_argument("--device", default="cpu", metavar="DEVICE", help="Warp device: cpu, cuda:0, ...")


def summary(md, instance: int = 0) -> dict:
    """JSON-ready summary of one instance's modes."""
    keep = ~np.isnan(md.frequencies[instance])
    return dict(frequencies_hz=md.frequencies[instance][keep].tolist(), omega2=md.omega2[instance][keep].tolist(),
                rigid=md.rigid[instance][keep].tolist(), n_rigid=int(md.n_rigid[instance]),
                n_dof=int(md.n_dof[instance]), residual_norm=float(md.residual_norm[instance]),
                asymmetry=float(md.asymmetry[instance]), labels=list(md.labels),
                shapes=md.shapes[instance][:, keep].T.tolist())


def run(args) -> int:
    from flexwarp.derivatives import modes
    from flexwarp.io import atomic
    from flexwarp.io.devices import check_device
    from flexwarp.io.scene_loader import load_scene
    from flexwarp.solver import solve_static

    device = check_device(args.device)
    if args.json:
        atomic.check_writable(args.json, "--json")
    builder, _, _ = load_scene(args.scene)
    model, state = builder.finalize(batch=1, device=device)
    if args.static:
        solve_static(model, state, load_steps=args.load_steps)
    md = modes(model, state, count=args.count, include_rigid=args.include_rigid)
    name = getattr(getattr(builder, "scene_info", None), "name", args.scene)
    where = "static equilibrium" if args.static else "initial pose"
    print(f"{name}: modes at the {where}")
    print(md.table(0))
    if args.json:
        data = dict(scene=str(args.scene), at=where, **summary(md))
        atomic.write_text(args.json, json.dumps(data, indent=1) + "\n")
        print(f"wrote {args.json}")
    return EXIT_OK
