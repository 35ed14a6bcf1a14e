"""Input fields declared once: name, type, unit, default, bounds and meaning.

Scene files, sweep configs and `SolverOptions` validate through the same `Field` declarations, and the field
tables of docs/scene_format.md and docs/sweep_format.md are generated from them (`Table.markdown`), so the
documentation cannot drift from the code (tests/test_schema_docs.py fails when a generated file is stale).

Validation happens here, at the edge, once; code below it trusts typed data.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from flexwarp.errors import InputError
from flexwarp.io import readers
from flexwarp.io.locate import Context, Where, show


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

MAX_INT = 2**62  # integers beyond this are refused before any arithmetic (no thousand-digit values)


@dataclass(frozen=True)
class Field:
    """One input field.

    type: one of TYPE_TEXT's keys; unit: SI unit text ("" for none); default: a value, REQUIRED or OPTIONAL;
    low/high: bounds of numbers (exclusive where low_open/high_open); choices: allowed strings; doc: meaning.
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

    def bounds_text(self) -> str:
        if self.type == "choice":
            return ", ".join(f"`{c}`" for c in self.choices)
        num = (lambda x: str(int(x))) if self.type == "int" else (lambda x: f"{x:g}")
        lo = "" if self.low is None else f"{'>' if self.low_open else '>='} {num(self.low)}"
        hi = "" if self.high is None else f"{'<' if self.high_open else '<='} {num(self.high)}"
        return ", ".join(x for x in (lo, hi) if x)

    def expected(self) -> str:
        u = f" [{self.unit}]" if self.unit and self.unit != "-" else ""
        kind = {"float": "a number", "int": "an integer"}.get(self.type, TYPE_TEXT.get(self.type, self.type))
        b = self.bounds_text()
        if self.type == "choice":
            return f"one of {list(self.choices)}"
        return f"{kind}{(' ' + b) if b else ''}{u}"

    def read(self, ctx: Context, where: Where, value):
        """Validated value of this field from a TOML value (located errors)."""
        t = self.type
        if t in ("float", "int"):
            if t == "int":
                if not isinstance(value, int) or isinstance(value, bool):
                    raise ctx.expected(where, self.expected(), value)
                if abs(value) > MAX_INT:
                    raise ctx.expected(where, self.expected(), value)
            elif not readers._is_num(value) or (isinstance(value, int) and abs(value) > MAX_INT):
                raise ctx.expected(where, self.expected(), value)
            x = value if t == "int" else float(value)
            if not math.isfinite(x) or not self.within(x):
                raise ctx.expected(where, self.expected(), value)
            return x
        if t == "bool":
            return readers._bool(ctx, where, value)
        if t == "str":
            return readers._string(ctx, where, value)
        if t == "choice":
            return readers._string(ctx, where, value, self.choices)
        if t == "vec3":
            return readers._vector(ctx, where, value, 3, self.unit)
        if t == "vec6":
            return readers._vector(ctx, where, value, 6, self.unit)
        if t == "name":
            return readers._name(ctx, where, value)
        if t == "rotation":
            return readers._rotation(ctx, where, value)
        if t == "table":
            return readers._table(ctx, where, value)
        return value  # "value", "tables", "inertia": read by the table's own code

    def within(self, x) -> bool:
        if self.low is not None and (x <= self.low if self.low_open else x < self.low):
            return False
        if self.high is not None and (x >= self.high if self.high_open else x > self.high):
            return False
        return True

    def check(self, value, owner: str):
        """Validates a value given through the Python API; raises InputError "owner.name: expected ..., got ..."."""
        ctx = Context(owner)
        return self.read(ctx, Where("", None, (self.name,)), value)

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

    def read(self, ctx: Context, where: Where, data, only: tuple | None = None) -> dict:
        """Checks keys (unknown ones get a did-you-mean), reads every declared field present, fills defaults and
        refuses missing required ones. Returns {name: value} (OPTIONAL fields left out are absent)."""
        data = readers._table(ctx, where, data)
        readers._check_keys(ctx, where, data, self.keys)
        out = {}
        for f in self.fields:
            if only is not None and f.name not in only:
                continue
            if f.name in data:
                out[f.name] = f.read(ctx, where / f.name, data[f.name])
            elif f.required:
                raise ctx.fail(where, f"missing required key {f.name!r} ({f.expected()})")
            elif f.default is not OPTIONAL:
                out[f.name] = f.default
        return out

    def markdown(self) -> str:
        """Field table in Markdown: key, type, unit, default, bounds, meaning."""
        head = f"[[{self.name}]]" if self.array else f"[{self.name}]"
        lines = [f"#### `{head}`", ""]
        if self.doc:
            lines += [self.doc, ""]
        lines += ["| key | type | unit | default | allowed | meaning |", "|---|---|---|---|---|---|"]
        cell = lambda text: str(text).replace("|", "\\|")
        for f in self.fields:
            lines.append(f"| `{f.name}` | {TYPE_TEXT.get(f.type, f.type)} | {cell(f.unit or '-')} | "
                         f"{cell(f.default_text())} | {cell(f.bounds_text() or '-')} | {cell(f.doc)} |")
        return "\n".join(lines) + "\n"


def check_fields(owner: str, fields, obj):
    """Validates the attributes of a dataclass `obj` named by `fields` (API edge, e.g. SolverOptions)."""
    for f in fields:
        value = getattr(obj, f.name)
        if value is OPTIONAL and not f.required:
            continue
        try:
            f.check(value, owner)
        except InputError:
            raise InputError(f"{owner}.{f.name}: expected {f.expected()}, got {show(value)}") from None
