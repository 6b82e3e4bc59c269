"""Helpers of validation: "did you mean" suggestions and unknown-key checks."""

from __future__ import annotations

import difflib
from typing import Iterable, Mapping

from ..errors import ModelError

__all__ = ["suggest", "check_keys"]


def suggest(name: str, choices: Iterable[str]) -> str:
    choices = list(dict.fromkeys(choices))
    close = difflib.get_close_matches(str(name), choices, n=3, cutoff=0.5)
    if close:
        best = difflib.SequenceMatcher(None, str(name), close[0]).ratio()
        ties = [c for c in close if difflib.SequenceMatcher(None, str(name), c).ratio() >= best - 1e-9]
        return "; did you mean " + " or ".join(repr(c) for c in ties) + "?"
    if choices and len(choices) <= 12:
        return "; expected one of " + ", ".join(repr(c) for c in choices)
    return ""


def check_keys(table: Mapping, allowed: Iterable[str], source: str, where: str) -> None:
    allowed = tuple(allowed)
    for k in table:
        if k not in allowed:
            raise ModelError(f"unknown key {k!r}{suggest(k, allowed)}", source, where)
