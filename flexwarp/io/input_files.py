"""Input files read at the edge (issue 17): regular files only, a size bound, TOML parsed with a nesting bound, and
one-line messages.

Scene files, sweep configs and URDF files come in through `read_input_bytes` / `read_input_text`: a path that is
missing, a directory, a device, fifo or socket (/dev/zero, a named pipe) or larger than the bound is refused in one
line before anything is read without bound. `parse_toml` refuses nesting deeper than MAX_NESTING (tomllib recurses
on nested arrays and inline tables) and integers of more digits than Python converts, instead of a RecursionError or
ValueError.
"""
from __future__ import annotations

import math
import os
import re
import stat
import tomllib

from flexwarp.errors import InputError, one_line

MAX_INPUT_MB_ENV = "FLEXWARP_MAX_INPUT_MB"
DEFAULT_MAX_INPUT_MB = 4.0
"""Largest input file read [MiB] unless FLEXWARP_MAX_INPUT_MB says otherwise."""
MAX_NESTING = 32
"""Deepest nesting of TOML arrays, inline tables and tables (the scene and sweep formats need 4)."""
MAX_INT_DIGITS = 30
"""Longest integer literal in a TOML input (an int64 has 19 digits)."""
MAX_LINE = 100_000
"""Longest line of a TOML input [characters] (the longest array of the formats is a 6x6 matrix)."""


def max_input_bytes() -> int:
    raw = os.environ.get(MAX_INPUT_MB_ENV)
    if raw is None:
        return round(DEFAULT_MAX_INPUT_MB * 2**20)
    try:
        mb = float(raw)
    except ValueError:
        mb = float("nan")
    if not (mb > 0 and mb < 2**40):
        raise InputError(f"{MAX_INPUT_MB_ENV}: expected a positive number of MiB, got {raw!r}")
    return round(mb * 2**20)


def check_regular_file(path, what: str) -> os.stat_result:
    """The stat of an existing regular file; a missing path, a directory, a device, fifo or socket is an InputError
    naming `what` (a file read by another reader, e.g. np.load of a checkpoint, checked first: a fifo would block)."""
    p = os.fspath(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} {p!r} does not exist") from None
    except (OSError, ValueError) as e:
        raise InputError(f"{what} {p!r} cannot be read: {getattr(e, 'strerror', None) or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{what} {p!r} is a directory, expected a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} {p!r} is not a regular file (a device, fifo or socket), expected a file")
    return st


def read_input_bytes(path, what: str) -> bytes:
    """The bytes of a regular input file of at most max_input_bytes(); `what` names it in messages ("scene file",
    "URDF file")."""
    p = os.fspath(path)
    st = check_regular_file(p, what)
    limit = max_input_bytes()
    too_big = (f"{what} {p!r} is larger than {limit / 2**20:.3g} MiB; expected a smaller file (allow it with "
               f"{MAX_INPUT_MB_ENV}=<MiB>)")
    if st.st_size > limit:
        raise InputError(too_big)
    try:
        with open(p, "rb") as f:
            data = f.read(limit + 1)  # files of /proc report size 0: read no more than the bound
    except OSError as e:
        raise InputError(f"{what} {p!r} cannot be read: {e.strerror or e}") from None
    if len(data) > limit:
        raise InputError(too_big)
    return data


def read_input_text(path, what: str) -> str:
    """A regular UTF-8 input file as text (see read_input_bytes)."""
    data = read_input_bytes(path, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise InputError(f"{os.fspath(path)}:{line}: {what} is not UTF-8 text (byte {e.start}): expected a text "
                         "file") from None


_TOKEN = re.compile(r'''"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"?|'[^'\n]*'?'''
                    r"|#[^\n]*|[\[\]{}]|\d[\d_]*")


def _scan(text: str):
    """(deepest bracket nesting, its line; longest integer literal, its line) outside strings and comments."""
    depth = deepest = deep_at = longest = long_at = 0
    for m in _TOKEN.finditer(text):
        c = m.group()[0]
        if c in "[{":
            depth += 1
            if depth > deepest:
                deepest, deep_at = depth, m.start()
        elif c in "]}":
            depth = max(0, depth - 1)
        elif c.isdigit():
            i, j = m.span()
            n = j - i
            if n > longest and (i == 0 or text[i - 1] in " \t=[,{+-") and (j == len(text) or text[j] not in ".eE"):
                longest, long_at = n, i
    line = lambda at: text.count("\n", 0, at) + 1  # noqa: E731
    return deepest, line(deep_at), longest, line(long_at)


MAX_MAGNITUDE = 1e30
"""Largest magnitude of a number in an input file (SI units); 0 or at least 1/MAX_MAGNITUDE below. Derived values
(second moments of area d^4, stiffness E I, ...) of such numbers stay finite."""


def _where_of(path: tuple, ctx):
    """The Where of a key path in parsed TOML that the context's locator finds a line for (best effort)."""
    from flexwarp.io.locate import Where

    keys = [k for k in path]
    for cut in range(len(keys), 0, -1):
        head, rest = keys[:cut], keys[cut:]
        if any(isinstance(k, int) for k in head):
            continue
        table = ".".join(str(k) for k in head)
        index = rest[0] if rest and isinstance(rest[0], int) else None
        w = Where(table, index, tuple(rest[1:] if index is not None else rest))
        if ctx is not None and ctx.loc.line(w):
            return w
    return Where(str(keys[0]) if keys else "", None, tuple(keys[1:]))


def check_data(data, label: str, ctx=None):
    """Refuses parsed data (TOML, or a dict given through the API) nested deeper than MAX_NESTING, holding an
    integer of more than MAX_INT_DIGITS digits or a number beyond MAX_MAGNITUDE (or non-zero below its inverse).
    Iterative: no recursion on deep data. ctx (flexwarp.io.locate.Context, or a function that makes it when needed):
    messages name line and field."""
    big, stack = 10**MAX_INT_DIGITS, [(data, ())]

    def fail(path, message):
        nonlocal ctx
        ctx = ctx() if callable(ctx) else ctx
        if ctx is None:
            return InputError(f"{label}: {'.'.join(map(str, path))}: {message}" if path else f"{label}: {message}")
        return ctx.fail(_where_of(path, ctx), message)

    while stack:
        v, path = stack.pop()
        if len(path) > MAX_NESTING:
            raise fail(path[:3], f"nesting of keys, arrays or tables deeper than {MAX_NESTING} levels; expected the "
                                 "flat tables of the format")
        if isinstance(v, dict):
            stack.extend((x, path + (k,)) for k, x in v.items())
        elif isinstance(v, (list, tuple)):
            stack.extend((x, path + (i,)) for i, x in enumerate(v))
        elif isinstance(v, bool):
            continue
        elif isinstance(v, int) and abs(v) >= big:
            raise fail(path, f"an integer of more than {MAX_INT_DIGITS} digits; expected at most {MAX_INT_DIGITS} "
                             "digits")
        elif isinstance(v, float) and math.isfinite(v) and v != 0 and not (
                1 / MAX_MAGNITUDE <= abs(v) <= MAX_MAGNITUDE):
            raise fail(path, f"expected 0 or a number of magnitude in [{1 / MAX_MAGNITUDE:g}, {MAX_MAGNITUDE:g}] "
                             f"(SI units), got {v!r}")


_KEY_LINE = re.compile(r"^\s*([A-Za-z0-9_\-.\"' ]{1,80}?)\s*=")


def _key_before(text: str, line: int) -> str:
    """"key: " of the key-value line at or above `line` (1-based), or "" (for messages)."""
    lines = text.split("\n", line)[:line]
    for ln in reversed(lines[-200:]):
        m = _KEY_LINE.match(ln)
        if m:
            return f"{m.group(1).strip()}: "
    head = lines[-1].split("=", 1)[0].strip() if lines else ""
    return f"{head[:40]}...: " if len(head) > 40 else (f"{head}: " if head else "")


def parse_toml(text: str, label: str, ctx=None, invalid: str = "invalid TOML") -> dict:
    """Parsed TOML; a syntax error, nesting deeper than MAX_NESTING, an integer longer than MAX_INT_DIGITS or a
    number beyond MAX_MAGNITUDE is an InputError "label:line: ..." (ctx: a Context of the text, for lines and
    fields of the numbers; invalid: the words that name a syntax error)."""
    longest_line = max(map(len, text.split("\n"))) if text else 0
    if longest_line > MAX_LINE:
        at = next(i for i, ln in enumerate(text.split("\n"), 1) if len(ln) == longest_line)
        raise InputError(f"{label}:{at}: {_key_before(text, at)}a line of {longest_line} characters, more than "
                         f"{MAX_LINE}; expected the short lines of the format")
    deepest, deep_line, longest, long_line = _scan(text)
    if deepest > MAX_NESTING:
        raise InputError(f"{label}:{deep_line}: {_key_before(text, deep_line)}nesting of arrays and inline tables "
                         f"deeper than {MAX_NESTING} levels; expected the flat tables of the format")
    if longest > MAX_INT_DIGITS:
        raise InputError(f"{label}:{long_line}: {_key_before(text, long_line)}an integer of {longest} digits; expected "
                         f"at most {MAX_INT_DIGITS} digits (write large values as floats, e.g. 1e30)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = one_line(e)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            raise InputError(f"{label}:{m.group(1)}: {invalid} (column {m.group(2)}): {msg[: m.start()].strip()}") \
                from None
        raise InputError(f"{label}: {invalid}: {msg}") from None
    except (RecursionError, ValueError, OverflowError, MemoryError) as e:
        raise InputError(f"{label}: {invalid}: {one_line(e)[:200]}") from None
    check_data(data, label, ctx)
    return data
