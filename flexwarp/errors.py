"""User-facing errors: every message names the offending field and value, on one line."""
import re

_BREAK = re.compile(r"\s*[\r\n]+\s*")


def one_line(text) -> str:
    """`text` on one line: every line break (with the indentation around it) becomes one space."""
    return _BREAK.sub(" ", str(text)).strip()


class InputError(ValueError):
    """Bad scene, parameter or command-line input. A message of several lines (a NumPy array, a multi-line text
    from a parser) is put on one line here, centrally (issue 17)."""

    def __init__(self, *args):
        if len(args) == 1 and isinstance(args[0], str):
            args = (one_line(args[0]),)
        super().__init__(*args)
