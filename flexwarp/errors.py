"""User-facing errors: every message names the offending field and value, on one line."""
import re
import unicodedata

_BREAK = re.compile(r"\s*[\r\n]+\s*")


def _visible(ch: str) -> str:
    """A control or format character (NUL, escape, bidi overrides) as its \\uXXXX escape, others unchanged."""
    return f"\\u{ord(ch):04x}" if unicodedata.category(ch) in ("Cc", "Cf") else ch


def one_line(text) -> str:
    """`text` on one line: every line break (with the indentation around it) becomes one space, and control and
    format characters (NUL, bidi overrides) are shown escaped."""
    flat = _BREAK.sub(" ", str(text)).strip()
    return flat if flat.isprintable() else "".join(_visible(c) for c in flat)


class InputError(ValueError):
    """Bad scene, parameter or command-line input. A message of several lines (a NumPy array, a multi-line text
    from a parser) is put on one line here, centrally (issue 17)."""

    def __init__(self, *args):
        if len(args) == 1 and isinstance(args[0], str):
            args = (one_line(args[0]),)
        super().__init__(*args)
