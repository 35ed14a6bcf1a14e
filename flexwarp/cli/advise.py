"""flexwarp advise: the cheapest two-link model that meets a tolerance, from measured, cached runs."""
from __future__ import annotations

import sys

from flexwarp.cli import EXIT_FAILED, EXIT_OK
from flexwarp.cli.arg_types import positive_int
from flexwarp.errors import InputError
from flexwarp.io.devices import check_device

NAME = "advise"
HELP = "cheapest two-link model that meets a tolerance"
DESCRIPTION = """Cheapest two-link model (links rigid/flexible, elements, step, rho_inf, inertia) whose error against
a converged reference meets a tolerance, from measured runs kept in a JSON cache (a rerun measures only what is
missing; an interrupted one keeps what it measured).

  flexwarp advise --tolerance 0.005 --t-end 1 --models RR,FF,FF2 --steps 1e-2,1e-3
  flexwarp advise --tolerance 0.005 --device cuda:0 --batch 16384   # costs of the GPU at a large batch

Exit codes: 0 a model meets the tolerance, 3 none does (the most accurate is named), 2 bad input, 130 interrupted."""


def _csv(values) -> str:
    return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values)


def add_arguments(p):
    from flexwarp.studies import advise
    from flexwarp.studies.advise_runs import default_cache_path

    p.add_argument("--tolerance", type=float, required=True,
                   help="allowed error: m for tip and tip_z, rad for elbow (required)")
    p.add_argument("--t-end", type=float, default=1.0,
                   help="horizon [s] (the passive elbow is chaotic over long ones)")
    p.add_argument("--quantity", choices=list(advise.QUANTITIES), default="tip",
                   help="tip: 3D tip position, tip_z: tip sag, elbow: passive elbow angle")
    p.add_argument("--models", default=_csv(advise.DEFAULT_MODELS),
                   help="comma-separated model labels (RR, RF5, FF10, ...)")
    p.add_argument("--steps", default=_csv(advise.DEFAULT_STEPS), help="comma-separated step sizes [s]")
    p.add_argument("--rho-inf", default=_csv(advise.DEFAULT_RHOS), help="comma-separated rho_inf values in [0, 1]")
    p.add_argument("--inertia", default=_csv(advise.DEFAULT_INERTIAS), help="comma-separated: lumped, consistent")
    p.add_argument("--reference", default=advise.DEFAULT_REFERENCE.reference_text(),
                   help="converged reference LABEL:DT[:INERTIA[:RHO]] (INERTIA consistent, RHO 0.5 when left out)")
    p.add_argument("--check-reference", action="store_true", help="also measure the reference's own convergence")
    p.add_argument("--cache", default=default_cache_path(),
                   help="JSON cache of the measured runs ($FLEXWARP_CACHE sets its folder)")
    p.add_argument("--device", default="cpu", help="Warp device: cpu, cuda:0, ... (costs are measured and cached per "
                   "device and batch; errors do not depend on either)")
    p.add_argument("--batch", type=positive_int, default=1,
                   help="identical instances per candidate run; cost = wall time / batch (use a large batch on a GPU)")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="run the reference and its convergence checks (--check-reference) in N processes at once "
                        "when they are not cached yet; the candidates' runs stay sequential (their cost is compared)")
    p.add_argument("--refresh", action="store_true", help="re-run candidates even if cached")
    p.add_argument("--table", action="store_true", help="print every candidate")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def _list(name, text, conv):
    items = [s.strip() for s in str(text).split(",") if s.strip()]
    if not items:
        raise InputError(f"{name} must be a non-empty comma-separated list, got {text!r}")
    return [conv(s) for s in items]


def _candidates(args):
    from flexwarp.labels import parse_label
    from flexwarp.studies.advise import default_candidates
    from flexwarp.studies.advise_runs import parse_number

    return default_candidates(models=_list("--models", args.models, lambda s: str(parse_label(s, "--models"))),
                              steps=_list("--steps", args.steps, lambda s: parse_number("--steps", s)),
                              rhos=_list("--rho-inf", args.rho_inf, lambda s: parse_number("--rho-inf", s)),
                              inertias=_list("--inertia", args.inertia, str))


def run(args) -> int:
    import os
    from pathlib import Path

    from flexwarp.io.atomic import check_writable, remove_stale_temps
    from flexwarp.io.input_files import check_regular_file
    from flexwarp.studies.advise import Cache, advise, check_reference, format_table, parse_reference

    cands = _candidates(args)
    ref = parse_reference(args.reference)
    check_device(args.device)
    cache_path = os.path.expanduser(args.cache)
    if os.path.exists(cache_path) and not os.path.isdir(cache_path):
        check_regular_file(cache_path, "--cache")  # a fifo or device would block the JSON read (issue 17)
    check_writable(cache_path, "--cache")
    remove_stale_temps(Path(cache_path).parent)  # of an interrupted cache write
    echo = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    cache = Cache(cache_path)
    if args.check_reference:
        check_reference(ref, args.t_end, cache, device=args.device, echo=echo, workers=args.workers)
    adv = advise(args.quantity, args.tolerance, args.t_end, cands, ref, cache, device=args.device,
                 batch=args.batch, refresh=args.refresh, echo=echo)
    if args.table:
        print(format_table(adv))
    print(adv.explanation)
    return EXIT_OK if adv.pick is not None else EXIT_FAILED


def interrupted(args) -> str:
    return f"the runs measured so far are cached in {args.cache}; the same command goes on from there"
