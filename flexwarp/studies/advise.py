"""Model no more than a scene needs: the cheapest two-link model (rigid or flexible per link, elements per link, step
size, rho_inf, inertia) whose error against a converged reference meets a tolerance, picked from measured runs
(flexwarp.studies.advise_runs measures and caches them; its docstring defines the error quantities).

    from flexwarp.studies.advise import advise
    a = advise(quantity="tip", tolerance=5e-3, t_end=1.0)
    print(a.explanation)

    flexwarp advise --tolerance 0.005 [--t-end 1] [--quantity tip] [--models RR,FF,FF2] [--steps 1e-2,1e-3]
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

from flexwarp.errors import InputError
from flexwarp.studies.advise_runs import (
    DEFAULT_REFERENCE,
    QUANTITIES,
    Cache,
    Candidate,
    check_reference,
    measure,
    parse_reference,
    reference_key,
)

__all__ = ["DEFAULT_REFERENCE", "QUANTITIES", "Advice", "Cache", "Candidate", "advise", "check_reference",
           "default_candidates", "format_table", "measure", "parse_reference"]

DEFAULT_MODELS = ("RR", "RF", "FR", "FF", "RF2", "FR2", "FF2", "RF5", "FR5", "FF5", "FF10")
DEFAULT_STEPS = (1e-1, 5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3)
DEFAULT_RHOS = (0.5, 0.9)
DEFAULT_INERTIAS = ("lumped",)


def default_candidates(models=DEFAULT_MODELS, steps=DEFAULT_STEPS, rhos=DEFAULT_RHOS, inertias=DEFAULT_INERTIAS):
    """Every combination of model label, step [s], rho_inf and inertia, without repeats (RR has one inertia)."""
    out = []
    for lab, h, rho, inertia in itertools.product(models, steps, rhos, inertias):
        c = Candidate.of_label(lab, float(h), float(rho), inertia, field="--models")
        if c not in out:
            out.append(c)
    return out


@dataclass
class Advice:
    quantity: str
    tolerance: float
    t_end: float
    pick: dict | None  # cached entry of the cheapest candidate meeting the tolerance (None if none does)
    next_cheaper: dict | None  # the most expensive candidate still cheaper than the pick (it misses the tolerance)
    explanation: str
    rows: list = field(default_factory=list)  # every candidate's entry, cheapest first
    reference: str = ""

    @property
    def candidate(self) -> Candidate | None:
        return Candidate(**self.pick["candidate"]) if self.pick else None


def _fmt(q, x):
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x * 1e3:.3g} mm" if QUANTITIES[q] == "m" else f"{x:.3g} rad"


def _entry_text(q, e):
    c = Candidate(**e["candidate"])
    if e["status"] != 0:
        return f"{c.describe()}: failed at t = {e['fail_time']:g} s, {e['cost_s']:.3g} s per simulated second"
    return f"{c.describe()}: {q} error {_fmt(q, e['errors'][q])} at {e['cost_s']:.3g} s per simulated second"


def _check_request(quantity, tolerance, t_end, ref, cands):
    if quantity not in QUANTITIES:
        raise InputError(f"quantity must be one of {sorted(QUANTITIES)}, got {quantity!r}")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"tolerance must be a positive number, got {tolerance!r}")
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0):
        raise InputError(f"t_end must be a positive number, got {t_end!r}")
    if not isinstance(ref, Candidate):
        raise InputError(f"reference must be a Candidate, got {ref!r}")
    if not cands:
        raise InputError("candidates must not be empty")
    for c in cands:
        if not isinstance(c, Candidate):
            raise InputError(f"candidates must be Candidate objects, got {c!r}")
        if c.dt < ref.dt:
            raise InputError(f"candidate step {c.dt:g} s is finer than the reference step {ref.dt:g} s")


def _measure_all(cands, t_end, ref, store: Cache, **kw) -> list:
    """Entries of every candidate, cheapest first; the cache is saved even when interrupted."""
    try:
        rows = [measure(c, t_end, ref, store, save=False, **kw) for c in cands]
    finally:
        store.save()
    rows.sort(key=lambda e: (e["cost_s"], e["label"]))
    return rows


def _reference_text(ref, t_end, chk, quantity) -> str:
    text = f"Reference: {ref.describe()} over [0, {t_end:g}] s"
    if chk:
        parts = [f"{k} {_fmt(quantity, v['errors'][quantity])} ({v['candidate'].split(' (')[0]})"
                 for k, v in chk.items()]
        text += "; its own convergence (difference to the next coarser reference): " + ", ".join(parts)
    return text


def _neighbours(rows, pick, quantity) -> str:
    """The pick's own cheaper neighbours: the next larger step, and fewer elements at the same step."""
    pc = pick["candidate"]
    same = [e for e in rows if all(e["candidate"][k] == pc[k] for k in ("model", "inertia", "rho_inf"))]
    coarser = [e for e in same if e["candidate"]["elements"] == pc["elements"] and e["candidate"]["dt"] > pc["dt"]]
    fewer = [e for e in same if e["candidate"]["elements"] < pc["elements"] and e["candidate"]["dt"] == pc["dt"]]
    neigh = []
    if coarser:
        neigh.append(_entry_text(quantity, min(coarser, key=lambda e: e["candidate"]["dt"])))
    if fewer:
        neigh.append(_entry_text(quantity, max(fewer, key=lambda e: e["candidate"]["elements"])))
    return " Same model, one notch cheaper: " + "; ".join(neigh) + "." if neigh else ""


def _explain_pick(quantity, tolerance, t_end, rows, pick):
    """(explanation, next cheaper entry) of a pick."""
    cheaper = [e for e in rows if e["cost_s"] < pick["cost_s"]]
    nxt = max(cheaper, key=lambda e: e["cost_s"]) if cheaper else None
    text = (f"Pick {_entry_text(quantity, pick)} (tolerance {_fmt(quantity, tolerance)} over [0, {t_end:g}] s, "
            f"{pick['newton_iters']:.2f} Newton iterations per step).")
    if nxt is not None:
        why = "failed" if nxt["status"] != 0 else "misses the tolerance"
        text += f" Next cheaper option: {_entry_text(quantity, nxt)} - {why}."
        if len(cheaper) > 1:
            text += f" All {len(cheaper)} cheaper candidates miss the tolerance or fail."
    else:
        text += " It is the cheapest candidate."
    return text + _neighbours(rows, pick, quantity), nxt


def advise(quantity: str = "tip", tolerance: float = 5e-3, t_end: float = 1.0, candidates=None, reference=None,
           cache: str | Cache | None = None, device: str = "cpu", batch: int = 1, sample_dt: float = 1e-2,
           refresh: bool = False, echo=None) -> Advice:
    """Cheapest candidate (measured cost per simulated second) whose `quantity` error against the reference over
    [0, t_end] is <= tolerance. Candidates that are missing from the cache are run (and cached)."""
    ref = reference or DEFAULT_REFERENCE
    cands = default_candidates() if candidates is None else list(candidates)
    _check_request(quantity, tolerance, t_end, ref, cands)
    store = cache if isinstance(cache, Cache) else Cache(cache)
    rows = _measure_all(cands, t_end, ref, store, device=device, batch=batch, sample_dt=sample_dt, refresh=refresh,
                        echo=echo)
    ok = [e for e in rows if e["status"] == 0 and e["errors"][quantity] <= tolerance]
    pick = min(ok, key=lambda e: e["cost_s"]) if ok else None
    rkey = reference_key(ref, t_end)
    chk = store.data["reference_checks"].get(rkey)
    ref_txt = _reference_text(ref, t_end, chk, quantity)
    dev = rows[0]["device_name"] if rows else device
    cost_txt = f"Cost = measured steady-state wall time per simulated second per instance on {dev}, batch {batch}."
    if pick is None:
        best = min((e for e in rows if e["status"] == 0), key=lambda e: e["errors"][quantity], default=None)
        text = (f"No candidate meets {quantity} <= {_fmt(quantity, tolerance)} over [0, {t_end:g}] s."
                + (f" Most accurate: {_entry_text(quantity, best)}." if best else " Every candidate failed.")
                + f" {ref_txt}. {cost_txt}")
        return Advice(quantity, tolerance, t_end, None, None, text, rows, rkey)
    text, nxt = _explain_pick(quantity, tolerance, t_end, rows, pick)
    text += f" {ref_txt}. {cost_txt}"
    if chk:
        own = max(v["errors"][quantity] for v in chk.values())
        if tolerance < 3 * own:
            text += (f" Warning: the tolerance is within 3x of the reference's own error estimate "
                     f"({_fmt(quantity, own)}); tighten the reference.")
    return Advice(quantity, tolerance, t_end, pick, nxt, text, rows, rkey)


def format_table(advice: Advice) -> str:
    """Every candidate, cheapest first, as a markdown table."""
    q = advice.quantity
    lines = [f"| model | h [s] | rho_inf | inertia | {q} error | cost [s per simulated s] | meets |",
             "|---|---|---|---|---|---|---|"]
    for e in advice.rows:
        c = e["candidate"]
        meets = "pick" if e is advice.pick else (
            "yes" if e["status"] == 0 and e["errors"][q] <= advice.tolerance else "no")
        err = _fmt(q, e["errors"][q]) if e["status"] == 0 else f"failed at {e['fail_time']:g} s"
        lines.append(f"| {e['label']} | {c['dt']:g} | {c['rho_inf']:g} | {c['inertia']} | {err} | "
                     f"{e['cost_s']:.3g} | {meets} |")
    return "\n".join(lines) + "\n"
