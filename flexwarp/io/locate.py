"""Locations in an input file and one-line messages that name file, line, field and value."""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from flexwarp.errors import InputError


@dataclass(frozen=True)
class Where:
    """A field of the scene: table name, index of the table in its array (or None) and key path."""

    table: str
    index: int | None = None
    keys: tuple = ()

    def __truediv__(self, key) -> "Where":
        return Where(self.table, self.index, self.keys + (key,))

    def __str__(self):
        s = self.table + (f"[{self.index}]" if self.index is not None else "")
        for k in self.keys:
            s += f"[{k}]" if isinstance(k, int) else ("." if s else "") + str(k)
        return s


def show(value, limit=80) -> str:
    if isinstance(value, float):
        s = repr(value)
    elif isinstance(value, np.ndarray):
        s = repr(value.tolist())
    else:
        s = repr(value)
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _bracket_delta(s: str) -> tuple[int, str | None]:
    """Net [ { minus ] } outside strings and comments of one TOML line; also an unterminated multi-line string
    delimiter if the line opens one."""
    depth, i, n = 0, 0, len(s)
    while i < n:
        c = s[i]
        if s.startswith('"""', i) or s.startswith("'''", i):
            d = s[i : i + 3]
            j = s.find(d, i + 3)
            if j < 0:
                return depth, d
            i = j + 3
            continue
        if c in "\"'":
            j = i + 1
            while j < n and s[j] != c:
                j += 2 if (c == '"' and s[j] == "\\") else 1
            i = j + 1
            continue
        if c == "#":
            break
        if c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
        i += 1
    return depth, None


_HEADER = re.compile(r"^\s*(\[\[|\[)\s*([^\[\]#=]+?)\s*(\]\]|\])\s*(#.*)?$")
_KEY = re.compile(r"""^\s*((?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'))*)\s*=""")


def _norm_key(k: str) -> str:
    return ".".join(p.strip().strip("\"'") for p in k.split("."))


class Locator:
    """Line numbers of table headers and keys in the TOML text (for messages; best effort)."""

    def __init__(self, text: str | None):
        self.keys: dict = {}
        self.headers: dict = {}
        if not text:
            return
        counts: dict = {}
        table, index = "", None
        depth, ml = 0, None
        for n, line in enumerate(text.splitlines(), 1):
            if ml is not None:
                if ml in line:
                    ml = None
                continue
            if depth > 0:
                d, ml = _bracket_delta(line)
                depth = max(0, depth + d)
                continue
            m = _HEADER.match(line)
            if m and len(m.group(1)) == len(m.group(3)):
                table = _norm_key(m.group(2))
                if m.group(1) == "[[":
                    index = counts.get(table, 0)
                    counts[table] = index + 1
                else:
                    index = None
                self.headers.setdefault((table, index), n)
                continue
            m = _KEY.match(line)
            if m:
                key = _norm_key(m.group(1))
                self.keys.setdefault((table, index, key), n)
                d, ml = _bracket_delta(line[m.end():])
                depth = max(0, d)

    def line(self, where: Where) -> int | None:
        keys = [str(k) for k in where.keys if not isinstance(k, int)]
        for cut in range(len(keys), 0, -1):
            n = self.keys.get((where.table, where.index, ".".join(keys[:cut])))
            if n:
                return n
        # a key of a nested table ("initial.velocity" items, "scene" table entries given as dotted keys)
        if where.table and "." in where.table and where.index is None:
            head, tail = where.table.rsplit(".", 1)
            n = self.keys.get((head, None, ".".join([tail] + keys))) or self.keys.get((head, None, tail))
            if n:
                return n
        if where.table == "" and keys:
            n = self.headers.get((keys[0], None))
            if n:
                return n
        return self.headers.get((where.table, where.index))


class Context:
    """Source label and locator: builds the InputError messages."""

    def __init__(self, label: str = "<scene>", text: str | None = None):
        self.label = label  # "": no source (values given through the Python API); messages start at the field
        self.loc = Locator(text)

    def prefix(self, where: Where | None) -> str:
        n = self.loc.line(where) if where is not None else None
        return f"{self.label}:{n}: " if n else (f"{self.label}: " if self.label else "")

    def fail(self, where: Where | None, message: str) -> InputError:
        field = f"{where}: " if where is not None and str(where) else ""
        return InputError(f"{self.prefix(where)}{field}{message}")

    def expected(self, where: Where, what: str, value) -> InputError:
        return self.fail(where, f"expected {what}, got {show(value)}")

    def wrap(self, where: Where, fn, *args, **kw):
        """Calls a builder function, prefixing the location to the InputError it raises."""
        try:
            return fn(*args, **kw)
        except InputError as e:
            raise self.fail(where, str(e)) from None
