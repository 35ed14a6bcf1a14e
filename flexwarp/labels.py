"""Two-link model labels: one parser for RR, RF, FR, FF and their element counts (RF5, FR2, FF10, ...).

A label is the link kinds (R rigid, F flexible; link 1 then link 2) followed by the number of beam elements per
flexible link when it is not 1. RR has no flexible link and takes no count.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from flexwarp.errors import InputError

LINK_KINDS = ("RR", "RF", "FR", "FF")
_LABEL = re.compile(r"^(RR|RF|FR|FF)([1-9][0-9]{0,3})?$")


@dataclass(frozen=True)
class ModelLabel:
    """kinds: "RR", "RF", "FR" or "FF"; elements: beam elements per flexible link (1 for RR)."""

    kinds: str
    elements: int = 1

    def __post_init__(self):
        if self.kinds not in LINK_KINDS:
            raise InputError(f"model must be one of {list(LINK_KINDS)}, got {self.kinds!r}")
        if not (isinstance(self.elements, int) and 1 <= self.elements <= 9999):
            raise InputError(f"elements must be an integer in 1..9999, got {self.elements!r}")
        if self.kinds == "RR" and self.elements != 1:
            raise InputError(f"model RR has no flexible link to split into {self.elements} elements")

    @property
    def flexible(self) -> tuple[bool, bool]:
        """Whether link 1 and link 2 are flexible."""
        return self.kinds[0] == "F", self.kinds[1] == "F"

    def __str__(self) -> str:
        return self.kinds if self.elements == 1 else f"{self.kinds}{self.elements}"


def parse_label(text: str, field: str = "model") -> ModelLabel:
    """"FF10" -> ModelLabel("FF", 10); raises InputError naming `field` on anything else."""
    m = _LABEL.match(str(text).strip().upper())
    if not m:
        raise InputError(f"{field}: expected RR, RF, FR or FF with an optional element count (e.g. FF10), got {text!r}")
    if m.group(1) == "RR" and m.group(2):
        raise InputError(f"{field}: RR has no flexible link, so it takes no element count, got {text!r}")
    return ModelLabel(m.group(1), int(m.group(2) or 1))


def format_label(kinds: str, elements: int = 1) -> str:
    """Label of link kinds and elements per flexible link: ("RF", 5) -> "RF5", ("RR", 1) -> "RR"."""
    return str(ModelLabel(kinds, 1 if kinds == "RR" else int(elements)))
