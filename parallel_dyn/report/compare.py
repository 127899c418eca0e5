"""Numerical comparison of two output folders (CSV tables and JSON summaries).

Used to show that a refactoring leaves every result unchanged (``parallel-dyn
compare-outputs OLD NEW``) and by benchmark comparisons. A CSV column
is compared relative to its own scale (its largest magnitude in OLD, at least
``atol``), so a column of torques near 1e-3 N*m and one of angles near 1 rad get
the same relative test; a JSON number relative to itself. Strings must be equal.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class FolderComparison:
    """The outcome of :func:`compare_folders`.

    Attributes:
        files: relative paths of the files compared (CSV and JSON);
        missing: files present in one folder only ("old only: ..." / "new only: ...");
        differences: one line per value beyond the tolerance (file, place, old, new);
        worst: the largest relative difference seen [-].
    """

    files: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    differences: list[str] = field(default_factory=list)
    worst: float = 0.0

    @property
    def equal(self) -> bool:
        """True when no file is missing and no value differs beyond the tolerance."""
        return not self.missing and not self.differences

    def lines(self, most: int = 50) -> list[str]:
        """The report as text: what is missing, up to ``most`` differences, a summary."""
        return self.missing + self.differences[:most] + [
            f"{len(self.files)} files compared, worst relative difference {self.worst:.2e}, "
            f"{len(self.differences)} beyond tolerance, {len(self.missing)} missing"]


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    return (rows[0], rows[1:]) if rows else ([], [])


def _as_float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _relative(a: float, b: float, scale: float) -> float:
    if math.isnan(a) and math.isnan(b) or a == b:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(a - b) / scale


def _compare_csv(name: str, old: Path, new: Path, rtol: float, atol: float,
                 out: FolderComparison) -> None:
    h0, r0 = _read_csv(old)
    h1, r1 = _read_csv(new)
    if h0 != h1 or len(r0) != len(r1):
        out.differences.append(f"{name}: header or row count differ ({len(h0)}x{len(r0)} vs "
                               f"{len(h1)}x{len(r1)})")
        return
    for j, col in enumerate(h0):
        vals0 = [_as_float(r[j]) if j < len(r) else None for r in r0]
        finite = [abs(v) for v in vals0 if v is not None and math.isfinite(v)]
        scale = max([atol, *finite])
        for i, (a_row, b_row) in enumerate(zip(r0, r1)):
            a, b = a_row[j], b_row[j]
            fa, fb = _as_float(a), _as_float(b)
            if fa is None or fb is None:
                if a != b:
                    out.differences.append(f"{name} row {i + 1} column {col}: {a!r} vs {b!r}")
                continue
            d = _relative(fa, fb, scale)
            out.worst = max(out.worst, d)
            if d > rtol:
                out.differences.append(f"{name} row {i + 1} column {col}: {a} vs {b} "
                                       f"(relative {d:.2e})")


#: JSON keys that hold wall-clock timings, which no two runs share.
TIMING_KEYS = ("us_per_step", "us_per_sample", "seconds", "wall_time_s")


def _ignored(key: str, ignore: tuple[str, ...]) -> bool:
    return any(key == k or key.endswith(k) for k in ignore)


def _compare_json(name: str, a, b, where: str, rtol: float, atol: float,
                  out: FolderComparison, ignore: tuple[str, ...] = ()) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if _ignored(k, ignore):
                continue
            if k not in a or k not in b:
                out.differences.append(f"{name} {where}/{k}: present in one file only")
            else:
                _compare_json(name, a[k], b[k], f"{where}/{k}", rtol, atol, out, ignore)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            _compare_json(name, x, y, f"{where}[{i}]", rtol, atol, out, ignore)
    elif (isinstance(a, (int, float)) and isinstance(b, (int, float))
          and not isinstance(a, bool) and not isinstance(b, bool)):
        d = _relative(float(a), float(b), max(atol, abs(float(a))))
        out.worst = max(out.worst, d)
        if d > rtol:
            out.differences.append(f"{name} {where}: {a} vs {b} (relative {d:.2e})")
    elif a != b:
        out.differences.append(f"{name} {where}: {a!r} vs {b!r}")


def compare_folders(old: str | Path, new: str | Path, *, rtol: float = 1e-12,
                    atol: float = 1e-300, ignore: tuple[str, ...] = TIMING_KEYS) -> FolderComparison:
    """Compare every CSV and JSON file below two folders, value by value.

    Args:
        old, new: the two folders (walked recursively).
        rtol: relative tolerance [-] (CSV values relative to their column's scale).
        atol: smallest scale [same unit as the values], so an all-zero column is
            compared absolutely.
        ignore: CSV file names, and JSON keys (or key endings) at any depth, to skip
            (by default the wall-clock timings).
    Returns:
        A :class:`FolderComparison`.
    """
    old, new = Path(old), Path(new)
    out = FolderComparison()
    names0 = {p.relative_to(old).as_posix() for p in old.rglob("*") if p.suffix in (".csv", ".json")}
    names1 = {p.relative_to(new).as_posix() for p in new.rglob("*") if p.suffix in (".csv", ".json")}
    out.missing = [f"old only: {n}" for n in sorted(names0 - names1)]
    out.missing += [f"new only: {n}" for n in sorted(names1 - names0)]
    for name in sorted(names0 & names1):
        if Path(name).name in ignore:
            continue
        out.files.append(name)
        if name.endswith(".csv"):
            _compare_csv(name, old / name, new / name, rtol, atol, out)
        else:
            a = json.loads((old / name).read_text(encoding="utf-8"))
            b = json.loads((new / name).read_text(encoding="utf-8"))
            _compare_json(name, a, b, "", rtol, atol, out, ignore)
    return out


