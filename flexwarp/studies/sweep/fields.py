"""The sweep config's fields, declared once (name, type, unit, default, bounds, meaning).

The reader (config.py), the sample checks (specs.py), the column units of results.csv (files.py) and the
reference docs/sweep_format.md (docs.py) all use these declarations. dt, rho_inf and max_iter are SolverOptions'
own declarations (flexwarp.solver.SOLVER_FIELDS), t_end and seed the shared ones (flexwarp.io.common_fields).
"""
from __future__ import annotations

from dataclasses import replace

from flexwarp.io.common_fields import SEED, T_END
from flexwarp.io.schema import OPTIONAL, REQUIRED, Field, Table
from flexwarp.kernels.codes import INERTIA_LABELS
from flexwarp.scenes import TWO_LINK_MODELS, TwoLinkSpec
from flexwarp.sections import MATERIALS
from flexwarp.solver import SOLVER_FIELDS

MAX_SAMPLES = 2**24
"""Most samples of one sweep (a grid's size included); checked before any array is made."""

SAMPLERS = ("random", "lhs", "sobol", "grid")
DRIVES = ("rest-to-rest", "constant")  # the joint-1 drives of flexwarp.scenes.two_link
DEFAULT_CHUNK = 32
DEFAULT_RETRIES = 2

_SOLVER = {f.name: f for f in SOLVER_FIELDS}
_SPEC = TwoLinkSpec()

TOP = Table("", (
    Field("samples", "int", "-", OPTIONAL, low=1, high=MAX_SAMPLES,
          doc="number of samples; required unless sampler = \"grid\" (then the grid size, may be left out)"),
    SEED,
    Field("sampler", "choice", "", "lhs", choices=SAMPLERS,
          doc="random (NumPy PCG64), lhs / sobol (scipy.stats.qmc, scrambled), grid (Cartesian product)"),
    replace(_SOLVER["dt"], default=1e-2),
    replace(T_END, default=1.0),
    _SOLVER["rho_inf"],
    Field("chunk", "int", "-", OPTIONAL, low=1, high=MAX_SAMPLES,
          doc=f"samples per batch (default {DEFAULT_CHUNK}; --chunk overrides)"),
    Field("retries", "int", "-", OPTIONAL, low=0, high=1000,
          doc=f"re-runs of a chunk that raised before it is reported failed (default {DEFAULT_RETRIES}; "
              "--retries overrides)"),
    Field("static_init", "bool", "", False,
          doc="start from static equilibrium under gravity (elbow held; rest-to-rest drives) instead of "
              "undeformed with gravity suddenly applied"),
    Field("settle_fraction", "float", "-", 0.1, low=0.0, low_open=True,
          doc="settling threshold, fraction of the peak deflection"),
    Field("settle_about", "choice", "", "zero", choices=("zero", "final"),
          doc="zero: the deflection d settles to 0; final: to the mean of d over the last 10 % of the run"),
    _SOLVER["max_iter"],
    Field("base", "table", "", OPTIONAL, doc="fixed two-link fields, see [base]"),
    Field("params", "table", "", OPTIONAL, doc="sampled fields and their distributions, see [params]"),
), doc="Top-level keys of the sweep config.")
"""Top-level keys."""

SAMPLED = (
    Field("length", "float", "m", OPTIONAL, low=0.0, low_open=True,
          doc="length of both links (exclusive with length1 / length2)"),
    Field("length1", "float", "m", _SPEC.length1, low=0.0, low_open=True, doc="length of link 1"),
    Field("length2", "float", "m", _SPEC.length2, low=0.0, low_open=True, doc="length of link 2"),
    Field("d_outer", "float", "m", _SPEC.d_outer, low=0.0, low_open=True, doc="outer diameter of both tubes"),
    Field("d_inner", "float", "m", _SPEC.d_inner, low=0.0,
          doc="inner diameter of both tubes, < d_outer (exclusive with wall)"),
    Field("wall", "float", "m", OPTIONAL, low=0.0, low_open=True,
          doc="tube wall thickness: d_inner = d_outer - 2 wall (exclusive with d_inner)"),
    Field("E", "float", "Pa", OPTIONAL, low=0.0, low_open=True, doc="Young's modulus (default: the material's)"),
    Field("nu", "float", "-", OPTIONAL, low=-1.0, high=0.5, low_open=True, high_open=True,
          doc="Poisson's ratio (default: the material's)"),
    Field("rho", "float", "kg/m^3", OPTIONAL, low=0.0, low_open=True, doc="density (default: the material's)"),
    Field("G", "float", "Pa", OPTIONAL, low=0.0, low_open=True,
          doc="shear modulus (default: the material's, else E / (2 (1 + nu)))"),
    Field("payload", "float", "kg", _SPEC.payload, low=0.0, doc="point mass at the tip"),
    Field("joint_damping", "float", "N m s/rad", _SPEC.joint_damping, low=0.0,
          doc="viscous damping of the passive elbow"),
    Field("drive_amplitude", "float", "rad", _SPEC.drive_amplitude, doc="joint-1 rest-to-rest angle"),
    Field("drive_duration", "float", "s", _SPEC.drive_duration, low=0.0, low_open=True,
          doc="joint-1 rest-to-rest duration"),
)
"""Two-link fields that [params] may sample (length and wall are shorthands, E / nu / rho / G the material's)."""

SAMPLED_NAMES = tuple(f.name for f in SAMPLED)

MATERIAL_KEYS = ("E", "nu", "rho", "G")

BASE = Table("base", SAMPLED + (
    Field("model", "choice", "", _SPEC.model, choices=TWO_LINK_MODELS,
          doc="R rigid / F flexible, link 1 then link 2"),
    Field("elements", "int", "-", _SPEC.elements, low=1, high=10_000, doc="beam elements per flexible link"),
    Field("material", "value", "", "aluminium_6061",
          doc=f"a name ({', '.join(sorted(MATERIALS))}) or a table {{E, nu, rho, G}} (G optional)"),
    Field("drive", "choice", "", _SPEC.drive, choices=DRIVES,
          doc="joint-1 motion: rest-to-rest (drive_amplitude in drive_duration) or constant (1 rad/s)"),
    Field("inertia", "choice", "", _SPEC.inertia, choices=INERTIA_LABELS, doc="beam inertia"),
    Field("gravity", "vec3", "m/s^2", _SPEC.gravity, doc="gravitational acceleration (joint axes are z)"),
), doc="Fixed fields of every sample (flexwarp.scenes.TwoLinkSpec). A field given here may not be sampled too.")
"""[base]: fixed fields of every sample."""

_MATERIAL_DOC = dict(E="Young's modulus", nu="Poisson's ratio", rho="density",
                     G="shear modulus (default E / (2 (1 + nu)))")
MATERIAL = Table("base.material", tuple(
    replace(BASE[k], default=OPTIONAL if k == "G" else REQUIRED, doc=_MATERIAL_DOC[k]) for k in MATERIAL_KEYS
), doc="A material given as a table instead of a name.")

PARAMS = Table("params", tuple(replace(f, type="table", default=OPTIONAL) for f in SAMPLED),
               doc="Sampled fields: `name = { dist = ..., ... }` (see the distributions below). The allowed range "
                   "is checked on every sample before anything runs.")
"""[params]: the sampled fields (each value a distribution table)."""
