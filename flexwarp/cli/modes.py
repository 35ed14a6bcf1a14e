"""flexwarp modes: natural frequencies and mode shapes of a TOML scene at its initial pose or at its static
equilibrium (flexwarp.derivatives.modes)."""
from __future__ import annotations

import json
import sys

import numpy as np

from flexwarp.cli import EXIT_FAILED, EXIT_OK
from flexwarp.cli.arg_types import positive_int
from flexwarp.errors import InputError

NAME = "modes"
HELP = "natural frequencies and mode shapes of a scene (at its pose or its static equilibrium)"
DESCRIPTION = """Natural frequencies [Hz] and mode shapes of a TOML scene's constrained system (driven joints held
at their values at t = 0, damping left out), at the initial pose or, with --static, at the static equilibrium
(docs/derivatives.md).

  flexwarp modes examples/scenes/two_link.toml --static --count 6
  flexwarp modes arm.toml --static --json modes.json
  flexwarp modes arm.toml --static --damped      # also complex eigenvalues and damping ratios

Rigid-body (zero-frequency) modes are counted and left out unless --include-rigid; a negative frequency marks an
unstable equilibrium. A scene with a free coordinate (a passive spherical joint can always spin about the vertical)
has no isolated equilibrium: --static fails there (exit code 3); --hold passive solves it with the passive
coordinates held at their initial values (the modes then leave them free, so they show how far from equilibrium
the held pose is). Exit codes: 0 ok, 2 bad input, 3 the static solve failed."""


def add_arguments(p):
    p.add_argument("scene", help="scene file (.toml), see docs/scene_format.md")
    p.add_argument("--count", type=positive_int, default=6, metavar="K", help="modes listed")
    p.add_argument("--static", action="store_true", help="solve the static equilibrium first (under gravity and "
                   "the scene's loads, driven coordinates held)")
    p.add_argument("--hold", choices=("passive",), default=None, help="with --static: hold the passive joint "
                   "coordinates at their initial values (default: none held)")
    p.add_argument("--load-steps", type=positive_int, default=4, metavar="N", help="load steps of --static")
    p.add_argument("--include-rigid", action="store_true", help="list the rigid-body modes too")
    p.add_argument("--damped", action="store_true", help="also the damped modes: complex eigenvalues, damping ratios "
                   "(joint damping, gyroscopic terms)")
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


def damped_table(dm, instance: int = 0) -> str:
    lines = [f"{'mode':>4}  {'f [Hz]':>14}  {'damping ratio':>14}  {'Re s [1/s]':>12}  {'Im s [rad/s]':>12}"]
    for i, s in enumerate(dm.eigenvalues[instance]):
        if not np.isnan(s):
            lines.append(f"{i + 1:>4}  {dm.frequencies[instance, i]:>14.6g}  {dm.damping_ratio[instance, i]:>14.6g}  "
                         f"{s.real:>12.6g}  {s.imag:>12.6g}")
    return "\n".join(lines)


def run(args) -> int:
    from flexwarp.derivatives import damped_modes_of, linearize, modes_of
    from flexwarp.io import atomic
    from flexwarp.io.devices import check_device
    from flexwarp.io.scene_loader import load_scene
    from flexwarp.solver import solve_static

    device = check_device(args.device)
    if args.json:
        atomic.check_writable(args.json, "--json")
    builder, _, _ = load_scene(args.scene)
    model, state = builder.finalize(batch=1, device=device)
    if args.hold and not args.static:
        raise InputError("--hold needs --static")
    if args.static:
        try:
            solve_static(model, state, load_steps=args.load_steps, hold=args.hold)
        except RuntimeError as e:  # no (isolated) equilibrium: a failed computation, not a bug
            print(f"flexwarp modes: {e}; a free coordinate has no isolated equilibrium (try --hold passive)",
                  file=sys.stderr)
            return EXIT_FAILED
    lin = linearize(model, state)
    md = modes_of(lin, count=args.count, include_rigid=args.include_rigid)
    dm = damped_modes_of(lin, count=args.count) if args.damped else None
    name = getattr(getattr(builder, "scene_info", None), "name", args.scene)
    where = "static equilibrium" if args.static else "initial pose"
    print(f"{name}: modes at the {where}")
    print(md.table(0))
    if dm is not None:
        print("damped modes:")
        print(damped_table(dm))
    if args.json:
        data = dict(scene=str(args.scene), at=where, **summary(md))
        if dm is not None:
            keep = ~np.isnan(dm.eigenvalues[0])
            data["damped"] = dict(frequencies_hz=dm.frequencies[0][keep].tolist(),
                                  damping_ratio=dm.damping_ratio[0][keep].tolist(),
                                  eigenvalues=[[z.real, z.imag] for z in dm.eigenvalues[0][keep]])
        atomic.write_text(args.json, json.dumps(data, indent=1) + "\n")
        print(f"wrote {args.json}")
    return EXIT_OK
