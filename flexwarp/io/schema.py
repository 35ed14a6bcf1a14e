"""Input fields declared once: name, type, unit, default, bounds and meaning.

Scene files, sweep configs and `SolverOptions` validate through the same `Field` declarations (`Field.read`,
`Table.read`, `check_fields`), and the field tables of docs/scene_format.md and docs/sweep_format.md are generated
from them (`Table.markdown`), so the documentation cannot drift from the code: tests/test_scene_schema.py and
tests/test_sweep_config.py fail when a generated file is stale.

Validation happens here, at the edge, once; code below it trusts typed data. Messages name the bound that fails:
"a positive number [m]" (lower bound 0, open), "a number >= 0 [kg]" (closed), "a number in (-1, 0.5)",
"an integer in 1..10000".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from flexwarp.io import readers
from flexwarp.io.locate import Context, Where
from flexwarp.io.readers import MAX_INT


class _Required:
    def __repr__(self):
        return "required"


REQUIRED = _Required()
"""Default of a field that must be given."""

OPTIONAL = None
"""Default of a field that may be left out and has no value then."""

TYPE_TEXT = {
    "float": "number", "int": "integer", "bool": "true/false", "str": "string", "choice": "string",
    "vec3": "3 numbers", "vec6": "6 numbers", "name": "name", "rotation": "rotation vector or 3x3",
    "inertia": "3 numbers or 3x3", "table": "table", "tables": "array of tables", "value": "see meaning",
}
"""Type column of the generated docs."""

_EXPECTED = {
    "bool": "true or false", "str": "a string", "vec3": "a list of 3 numbers", "vec6": "a list of 6 numbers",
    "direction": "a non-zero 3-vector", "name": "a name", "table": "a table",
    "rotation": "a rotation vector [rad] or a 3x3 rotation matrix",
    "inertia": "3 principal moments or a symmetric 3x3 matrix",
    "6x6": "6 diagonal values or a symmetric positive definite 6x6 matrix",
}
"""What a value of each type read here must be (types not listed are read by the table's own code)."""

_HINTED = (*_EXPECTED, "float", "int", "choice")
"""Types whose expected text follows "missing required key"."""

_READERS = {
    "bool": lambda f, ctx, w, v: readers.read_bool(ctx, w, v),
    "str": lambda f, ctx, w, v: readers.read_string(ctx, w, v),
    "choice": lambda f, ctx, w, v: readers.read_string(ctx, w, v, f.choices),
    "vec3": lambda f, ctx, w, v: readers.read_vector(ctx, w, v, 3, f.unit_text),
    "vec6": lambda f, ctx, w, v: readers.read_vector(ctx, w, v, 6, f.unit_text),
    "direction": lambda f, ctx, w, v: readers.read_vector(ctx, w, v, 3, f.unit_text, nonzero=True),
    "name": lambda f, ctx, w, v: readers.read_name(ctx, w, v),
    "rotation": lambda f, ctx, w, v: readers.read_rotation(ctx, w, v),
    "inertia": lambda f, ctx, w, v: readers.read_inertia(ctx, w, v, positive=f.low_open),
    "table": lambda f, ctx, w, v: readers.read_table(ctx, w, v),
    "6x6": lambda f, ctx, w, v: readers.read_spd6(ctx, w, v, f"[{f.unit}]"),
}


def markdown_cell(text) -> str:
    """Text for a Markdown table cell (a "|" stays inside its cell)."""
    return str(text).replace("|", "\\|")


@dataclass(frozen=True)
class Field:
    """One input field.

    type: one of TYPE_TEXT's keys, "direction" or "6x6" (others are read by the table's own code); unit: SI unit text
    ("" or "-" for none); default: a value, REQUIRED or OPTIONAL; low/high: bounds of numbers (exclusive where
    low_open/high_open); choices: allowed strings; doc: meaning. For "inertia", low_open asks for positive moments.
    """

    name: str
    type: str
    unit: str = ""
    default: object = OPTIONAL
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    doc: str = ""

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    @property
    def unit_text(self) -> str:
        """The unit for messages ("" when dimensionless)."""
        return "" if self.unit in ("", "-") else self.unit

    # ---- bounds ----
    def within(self, x) -> bool:
        if self.low is not None and (x <= self.low if self.low_open else x < self.low):
            return False
        if self.high is not None and (x >= self.high if self.high_open else x > self.high):
            return False
        return True

    def int_range(self, value=None) -> tuple:
        """(lowest, highest) integer allowed (None: unbounded), within +-MAX_INT; unbounded sides become +-MAX_INT
        for a `value` beyond them."""
        lo = hi = None
        if self.low is not None:
            lo = max(math.floor(self.low) + 1 if self.low_open else math.ceil(self.low), -MAX_INT)
        if self.high is not None:
            hi = min(math.ceil(self.high) - 1 if self.high_open else math.floor(self.high), MAX_INT)
        if isinstance(value, int) and abs(value) > MAX_INT:
            lo, hi = (-MAX_INT if lo is None else lo), (MAX_INT if hi is None else hi)
        return lo, hi

    def bounds_text(self) -> str:
        """The "allowed" column of the generated docs."""
        if self.type == "choice":
            return ", ".join(f"`{c}`" for c in self.choices)
        if self.type == "int":
            lo, hi = self.int_range()
            return ", ".join(x for x in ("" if lo is None else f">= {lo}", "" if hi is None else f"<= {hi}") if x)
        lo = "" if self.low is None else f"{'>' if self.low_open else '>='} {self.low:g}"
        hi = "" if self.high is None else f"{'<' if self.high_open else '<='} {self.high:g}"
        return ", ".join(x for x in (lo, hi) if x)

    def _number_text(self, x=None) -> str:
        """A number within the bounds, naming the one a value `x` fails: a zero lower bound alone ("a positive
        number", "a number >= 0") when x is below it, otherwise the whole interval."""
        lo, hi = self.low, self.high
        if lo is None and hi is None:
            return "a number"
        if lo is not None:
            below = x is not None and (x <= lo if self.low_open else x < lo)
            if hi is None or (below and lo == 0):
                if lo == 0:
                    return "a positive number" if self.low_open else "a number >= 0"
                return f"a number {'>' if self.low_open else '>='} {lo:g}"
        if lo is None:
            return f"a number {'<' if self.high_open else '<='} {hi:g}"
        return f"a number in {'(' if self.low_open else '['}{lo:g}, {hi:g}{')' if self.high_open else ']'}"

    def _integer_text(self, value=None) -> str:
        lo, hi = self.int_range(value)
        if lo is not None and hi is not None:
            return f"an integer in {lo}..{hi}"
        if lo is not None:
            return f"an integer >= {lo}"
        return "an integer" if hi is None else f"an integer <= {hi}"

    def expected(self, value=None) -> str:
        """What a value must be ("a positive number [m]", "an integer in 1..10000", "one of [...]"); given the
        value that failed, the bound it fails."""
        u = f" [{self.unit_text}]" if self.unit_text else ""
        if self.type == "float":
            finite = readers.is_number(value) and math.isfinite(value)
            return self._number_text(float(value) if finite else None) + u
        if self.type == "int":
            return self._integer_text(value) + u
        if self.type == "choice":
            return f"one of {list(self.choices)}"
        if self.type == "rotation":
            return _EXPECTED["rotation"]  # its unit is the vector's
        return _EXPECTED.get(self.type, TYPE_TEXT.get(self.type, self.type)) + u

    # ---- reading ----
    def read(self, ctx: Context, where: Where, value):
        """Validated value of this field from a TOML (or Python) value; raises the located InputError. Types read
        by the table's own code ("value", "tables", node references, sections, ...) come back unchanged."""
        if self.type == "float":
            x = readers.read_number(ctx, where, value, self.unit_text)
            if not self.within(x):
                raise ctx.expected(where, self.expected(x), value)
            return x
        if self.type == "int":
            n = readers.read_integer(ctx, where, value)
            if abs(n) > MAX_INT or not self.within(n):
                raise ctx.expected(where, self.expected(n), value)
            return n
        reader = _READERS.get(self.type)
        return value if reader is None else reader(self, ctx, where, value)

    def check(self, value, owner: str):
        """Validates a value given through the Python API; raises InputError "owner.name: expected ..., got ..."."""
        return self.read(Context(""), Where(owner) / self.name, value)

    def default_text(self) -> str:
        if self.default is REQUIRED:
            return "required"
        if self.default is OPTIONAL:
            return "-"
        if isinstance(self.default, bool):
            return "true" if self.default else "false"
        if isinstance(self.default, str):
            return f'"{self.default}"'
        if isinstance(self.default, float):
            return f"{self.default:g}"
        return str(self.default)


@dataclass(frozen=True)
class Table:
    """A TOML table (or each item of an array of tables) and its fields."""

    name: str
    fields: tuple
    doc: str = ""
    array: bool = False
    extra: tuple = field(default=())  # keys read by hand (documented in `doc`), still allowed

    def __getitem__(self, name) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(name)

    @property
    def keys(self) -> tuple:
        return tuple(f.name for f in self.fields) + tuple(self.extra)

    def read(self, ctx: Context, where: Where, data) -> dict:
        """Every field from a TOML table: unknown keys (with a did-you-mean) and missing required keys first, then
        each field present in declaration order; declared defaults fill the others (read like given values).
        Returns {name: value}; OPTIONAL fields left out are absent."""
        data = readers.read_table(ctx, where, data)
        readers.check_keys(ctx, where, data, self.keys)
        for f in self.fields:
            if f.required and f.name not in data:
                hint = f" ({f.expected()})" if f.type in _HINTED else ""
                raise ctx.fail(where, f"missing required key {f.name!r}{hint}")
        out = {}
        for f in self.fields:
            if f.name in data:
                out[f.name] = f.read(ctx, where / f.name, data[f.name])
            elif f.default is not OPTIONAL:
                out[f.name] = f.read(ctx, where / f.name, f.default)
        return out

    def markdown(self) -> str:
        """Field table in Markdown: key, type, unit, default, bounds, meaning."""
        head = f"[[{self.name}]]" if self.array else f"[{self.name}]"
        lines = [f"#### `{head}`", ""]
        if self.doc:
            lines += [self.doc, ""]
        lines += ["| key | type | unit | default | allowed | meaning |", "|---|---|---|---|---|---|"]
        for f in self.fields:
            cells = [f"`{f.name}`", TYPE_TEXT.get(f.type, f.type), f.unit or "-", f.default_text(),
                     f.bounds_text() or "-", f.doc]
            lines.append("| " + " | ".join(markdown_cell(c) for c in cells) + " |")
        return "\n".join(lines) + "\n"


def check_option(field: Field, value, option: str):
    """Validates a value given under another name (a command-line option such as --dt, a Python argument) against
    its declaration; raises InputError "option: expected ..., got ..."; None passes (the option was not given)."""
    if value is None:
        return None
    return field.read(Context(""), Where(option), value)


def check_fields(owner: str, fields, obj):
    """Validates the attributes of a dataclass `obj` named by `fields` (API edge, e.g. SolverOptions): a bad one
    raises InputError "owner.field: expected ..., got value"."""
    for f in fields:
        value = getattr(obj, f.name)
        if value is OPTIONAL and not f.required:
            continue
        f.check(value, owner)
