"""Small readers shared by the manifest's sections: numbers, counts, mappings, keys."""
from __future__ import annotations

import math

from ...validation import strict_float


def number(x) -> float | None:
    """A finite float from a number or a numeric string ('4e-5': YAML 1.1 reads it as text)."""
    if isinstance(x, bool):
        return None
    if isinstance(x, str):  # written as the library's files are: no '_', no 'inf'
        x = strict_float(x.strip())
        if x is None:
            return None
    if isinstance(x, (int, float)) and math.isfinite(float(x)):
        return float(x)
    return None


def whole_number(x, name: str, problems: list, minimum: int = 1) -> int | None:
    if isinstance(x, bool) or not isinstance(x, int) or x < minimum:
        problems.append(f"{name} must be a whole number >= {minimum}, got {x!r}")
        return None
    return x


def mapping(x, name: str, problems: list) -> dict:
    if x is None:
        return {}
    if not isinstance(x, dict):
        problems.append(f"'{name}' must be a mapping, got {type(x).__name__}")
        return {}
    return x


def unknown_keys(d: dict, valid, where: str, problems: list) -> None:
    bad = [k for k in d if k not in valid]
    if bad:
        problems.append(f"{where}: unknown key(s) {bad}; valid: {', '.join(valid)}")
