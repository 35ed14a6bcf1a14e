"""flexwarp.io.schema, the one declaration engine: Field bounds (open, closed, integers), non-finite and huge
numbers, bools refused as numbers, choices, Table keys (did-you-mean), required / optional / default fields,
Markdown escaping, and check_fields at the Python API edge (SolverOptions)."""
import dataclasses
import tomllib

import numpy as np
import pytest

from flexwarp.errors import InputError
from flexwarp.io import common_fields, scene_schema
from flexwarp.io.locate import Context, Where, show
from flexwarp.io.readers import MAX_INT
from flexwarp.io.schema import OPTIONAL, REQUIRED, Field, Table, check_fields, markdown_cell
from flexwarp.solver import SOLVER_FIELDS, SolverOptions
from flexwarp.studies.sweep import distributions, fields


def _read(field, value):
    return field.read(Context("f.toml"), Where("t") / field.name, value)


def _error(field, value) -> str:
    with pytest.raises(InputError) as e:
        _read(field, value)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"f.toml: t.{field.name}: expected "), msg
    return msg.removeprefix(f"f.toml: t.{field.name}: expected ")


# ---- numbers and their bounds ----
POSITIVE = Field("x", "float", "m", low=0.0, low_open=True)
NONNEG = Field("x", "float", "kg", low=0.0)
UNIT_INTERVAL = Field("x", "float", "-", low=0.0, high=1.0, high_open=True)


def test_open_and_closed_lower_bounds():
    assert _error(POSITIVE, 0.0) == "a positive number [m], got 0.0"
    assert _error(POSITIVE, -1) == "a positive number [m], got -1"
    assert _read(POSITIVE, 5e-324) == 5e-324
    assert _read(NONNEG, 0) == 0.0 and isinstance(_read(NONNEG, 0), float)
    assert _error(NONNEG, -1e-300) == "a number >= 0 [kg], got -1e-300"
    assert _error(Field("x", "float", low=2.0, low_open=True), 2.0) == "a number > 2, got 2.0"


def test_upper_bounds_and_intervals():
    assert _read(UNIT_INTERVAL, 0.0) == 0.0 and _read(UNIT_INTERVAL, 0.999) == 0.999
    assert _error(UNIT_INTERVAL, 1.0) == "a number in [0, 1), got 1.0"
    assert _error(UNIT_INTERVAL, -0.5) == "a number >= 0, got -0.5"  # a zero lower bound is named alone
    nu = Field("nu", "float", low=-1.0, high=0.5, low_open=True, high_open=True)
    assert _error(nu, -1.0) == "a number in (-1, 0.5), got -1.0"
    assert _error(Field("x", "float", "s", high=3.0, high_open=True), 3) == "a number < 3 [s], got 3"
    assert _read(Field("x", "float", "s", high=3.0), 3) == 3.0


def test_expected_without_a_value_is_the_whole_range():
    assert Field("dt", "float", "s", low=0.0, low_open=True, high=1e3).expected() == "a number in (0, 1000] [s]"
    assert POSITIVE.expected() == "a positive number [m]" and NONNEG.expected() == "a number >= 0 [kg]"
    assert Field("x", "float", "-").expected() == "a number"
    assert Field("x", "int", low=1, high=5).expected() == "an integer in 1..5"


def test_integer_bounds_are_integers():
    count = Field("n", "int", "-", low=1, high=10000)
    assert _read(count, 1) == 1 and _read(count, 10000) == 10000
    assert _error(count, 0) == "an integer in 1..10000, got 0"
    assert _error(count, 10001) == "an integer in 1..10000, got 10001"
    above_zero = Field("n", "int", low=0, low_open=True, high=10, high_open=True)
    assert _error(above_zero, 0) == "an integer in 1..9, got 0" and _read(above_zero, 9) == 9
    assert Field("n", "int", low=0.5).expected() == "an integer >= 1"
    assert Field("n", "int", high=7).expected() == "an integer <= 7"
    assert count.bounds_text() == ">= 1, <= 10000" and above_zero.bounds_text() == ">= 1, <= 9"
    assert _error(count, 2.0) == "an integer, got 2.0"  # a float with an integral value is not an integer


def test_non_finite_and_huge_numbers_are_refused():
    for bad in (float("nan"), float("inf"), -float("inf"), 1e308 * 10):
        assert _error(POSITIVE, bad) == f"a finite number [m], got {show(bad)}"
    assert _error(POSITIVE, 2**70) == f"a number [m], got {2**70}"  # no float(2**70) arithmetic on huge integers
    assert _read(POSITIVE, 2**62) == float(2**62)
    n = Field("n", "int")
    assert _read(n, MAX_INT) == MAX_INT and _read(n, -MAX_INT) == -MAX_INT
    assert _error(n, 2**70) == f"an integer in {-MAX_INT}..{MAX_INT}, got {2**70}"
    seed = common_fields.SEED  # declared up to 2**63 - 1: integers stop at MAX_INT, in messages and docs too
    assert _error(seed, MAX_INT + 1) == f"an integer in 0..{MAX_INT}, got {MAX_INT + 1}"
    assert seed.bounds_text() == f">= 0, <= {MAX_INT}"


def test_bools_are_not_numbers():
    assert _error(Field("n", "int", low=0), True) == "an integer, got True"
    assert _error(POSITIVE, False) == "a number [m], got False"
    assert _read(Field("b", "bool"), False) is False
    assert _error(Field("b", "bool"), 1) == "true or false, got 1"


def test_choices():
    kind = Field("kind", "choice", choices=("tube", "circle"))
    assert _read(kind, "circle") == "circle"
    assert _error(kind, "square") == "one of ['tube', 'circle'], got 'square'"
    assert _error(kind, 3) == "one of ['tube', 'circle'], got 3"
    assert kind.bounds_text() == "`tube`, `circle`"


def test_vectors_and_directions():
    assert _read(Field("p", "vec3", "m"), [1, 2, 3]).tolist() == [1.0, 2.0, 3.0]
    assert _error(Field("p", "vec3", "m"), [1, 2]) == "a list of 3 numbers [m], got [1, 2]"
    assert _error(Field("p", "vec3", "m"), [1, 2, float("nan")]) == "3 finite numbers [m], got [1, 2, nan]"
    assert _error(Field("a", "direction", "-"), [0, 0, 0]) == "a non-zero 3-vector, got [0, 0, 0]"


# ---- tables ----
TABLE = Table("t", (
    Field("length", "float", "m", REQUIRED, low=0.0, low_open=True, doc="length"),
    Field("count", "int", "-", 3, low=1, high=9, doc="count"),
    Field("point", "vec3", "m", [0.0, 0.0, 1.0], doc="a point"),
    Field("label", "str", doc="label"),
))


def test_unknown_keys_get_a_did_you_mean():
    with pytest.raises(InputError) as e:
        TABLE.read(Context("f.toml"), Where("t"), {"lenght": 1.0})
    assert str(e.value) == ("f.toml: t.lenght: unknown key 'lenght' (did you mean 'length'?); expected one of: "
                            "length, count, point, label")
    with pytest.raises(InputError, match=r"t\.zzz: unknown key 'zzz'; expected one of"):
        TABLE.read(Context("f.toml"), Where("t"), {"length": 1.0, "zzz": 1})


def test_required_optional_and_default_fields():
    ctx, w = Context("f.toml"), Where("t")
    out = TABLE.read(ctx, w, {"length": 2})
    assert out["length"] == 2.0 and out["count"] == 3 and "label" not in out
    assert isinstance(out["point"], np.ndarray) and out["point"].tolist() == [0.0, 0.0, 1.0]
    out["point"][0] = 5.0  # a default is read afresh: changing one result changes neither the next nor the default
    assert TABLE.read(ctx, w, {"length": 2})["point"].tolist() == [0.0, 0.0, 1.0]
    assert TABLE["point"].default == [0.0, 0.0, 1.0]
    assert TABLE.read(ctx, w, {"length": 2, "label": "x"})["label"] == "x"
    with pytest.raises(InputError) as e:
        TABLE.read(ctx, w, {"count": 0})  # a missing key is reported before a bad value
    assert str(e.value) == "f.toml: t: missing required key 'length' (a positive number [m])"
    with pytest.raises(InputError, match=r"^f\.toml: t: expected a table, got 3$"):
        TABLE.read(ctx, w, 3)


def test_errors_are_located_in_the_toml_text():
    text = "[t]\nlength = 1.0\ncount = 12\n"
    with pytest.raises(InputError) as e:
        TABLE.read(Context("f.toml", text), Where("t"), tomllib.loads(text)["t"])
    assert str(e.value) == "f.toml:3: t.count: expected an integer in 1..9, got 12"


def test_every_declared_default_is_valid_for_its_own_field():
    tables = [*scene_schema.DOC_TABLES.values(), fields.TOP, fields.BASE, fields.MATERIAL,
              *distributions.DIST_TABLES.values()]
    declared = [f for t in tables for f in t.fields] + list(SOLVER_FIELDS)
    declared += [common_fields.T_END, common_fields.BATCH, common_fields.SEED]
    for f in declared:
        if f.default is not REQUIRED and f.default is not OPTIONAL:
            f.read(Context("defaults"), Where("t") / f.name, f.default)


def test_markdown_escapes_the_cell_separator():
    t = Table("t", (Field("x", "float", "a|b", 1.0, doc="|x| < 1"),), doc="A table.")
    row = t.markdown().splitlines()[-1]
    assert row == r"| `x` | number | a\|b | 1 | - | \|x\| < 1 |"
    assert markdown_cell("p | q") == r"p \| q"
    assert t.markdown().startswith("#### `[t]`\n\nA table.\n\n| key | type | unit | default | allowed | meaning |")


# ---- check_fields at the Python API edge ----
BAD_OPTIONS = [("dt", -0.01, "a positive number [s]"), ("dt", 2e3, "a number in (0, 1000] [s]"),
               ("dt", float("nan"), "a finite number [s]"), ("rho_inf", 1.5, "a number in [0, 1]"),
               ("max_iter", 0, "an integer in 1..1000"), ("max_iter", True, "an integer"),
               ("max_iter", 2.0, "an integer"), ("atol", 0.0, "a positive number [m, rad]"),
               ("rtol", -1e-9, "a number >= 0"), ("scaled", 1, "true or false"),
               ("linear_solver", "lu", "one of ['auto', 'structured', 'dense']"),
               ("use_graphs", "yes", "true or false"), ("coordinates", "minimal", "one of ['nodal', 'joint']"),
               ("inertia_tangent", "mass", "one of ['exact', 'mass_gyro']")]  # issue 16 item 6


@pytest.mark.parametrize("name,value,expect", BAD_OPTIONS, ids=[f"{b[0]}={b[1]!r}" for b in BAD_OPTIONS])
def test_solver_options_refuse_each_bad_field_in_one_line(name, value, expect):
    with pytest.raises(InputError) as e:
        SolverOptions(**{"dt": 0.01, name: value})
    assert str(e.value) == f"SolverOptions.{name}: expected {expect}, got {show(value)}"


def test_every_solver_field_is_checked_and_good_options_pass():
    assert {b[0] for b in BAD_OPTIONS} == {f.name for f in SOLVER_FIELDS}
    opts = SolverOptions(dt=np.float64(0.02), rho_inf=1, linear_solver="dense")
    assert opts.dt == 0.02 and type(opts.dt) is float
    with pytest.raises(InputError, match=r"^SolverOptions\.dt: expected a number \[s\], got None$"):
        SolverOptions(dt=None)


def test_check_fields_skips_optional_fields_left_unset():
    @dataclasses.dataclass
    class Options:
        a: float = 1.0
        b: int | None = None

    declared = (Field("a", "float", low=0.0), Field("b", "int", "-", OPTIONAL, low=1))
    check_fields("Options", declared, Options())
    with pytest.raises(InputError, match=r"^Options\.b: expected an integer >= 1, got 0$"):
        check_fields("Options", declared, Options(b=0))
    with pytest.raises(InputError, match=r"^Options\.a: expected a number >= 0, got -1$"):
        check_fields("Options", declared, Options(a=-1))
