"""Numerical comparison of two output folders (CSV tables and JSON summaries).

Used to show that a refactoring leaves every result unchanged (``parallel-dyn
compare-outputs OLD NEW``) and by benchmark comparisons. A CSV column
is compared relative to its own scale (its largest magnitude in OLD, at least
``atol``), so a column of torques near 1e-3 N*m and one of angles near 1 rad get
the same relative test; a JSON number relative to itself. Strings must be equal.

What is not compared is named, never counted as a difference: figures and reports
(PNG, HTML, Markdown), journals, the folder's manifest, the machine's description
(``environment.json``, ``environment`` keys), and wall-clock figures (the CSV columns
and JSON keys of :data:`TIMING_KEYS`: timings, timestamps, process ids). Two folders
are equal only when something was compared (:attr:`FolderComparison.comparable`):
two empty folders, or folders that share no result file, are not "equal". A
malformed file (a short row, not UTF-8, not JSON) raises
:class:`~parallel_dyn.errors.ComparisonError` naming it.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ComparisonError
from ..resources import LimitedText, read_limited_bytes
from ..fileio import MARKER

#: JSON keys and CSV columns (a name, or a name's ending) of wall-clock figures, which
#: no two runs share: timings, timestamps, process ids, how much this run evaluated.
TIMING_KEYS = ("us_per_step", "us_per_sample", "seconds", "wall_time_s", "wall_s", "eval_s",
               "evaluation_s", "timing", "started", "finished", "worker_pid",
               "evaluated_this_run")
#: Files and JSON keys describing the machine (host, versions, cores): not results.
ENVIRONMENT = ("environment.json", "environment")
#: Suffixes of the files compared.
COMPARED = (".csv", ".json")
#: Why other files are skipped, by suffix.
SKIPPED_KINDS = {".png": "figure", ".svg": "figure", ".pdf": "figure", ".html": "report",
                 ".md": "report", ".jsonl": "journal", ".yaml": "input copy", ".xml": "model",
                 ".urdf": "model"}


@dataclass
class FolderComparison:
    """The outcome of :func:`compare_folders`.

    Attributes:
        files: relative paths of the files compared (CSV and JSON);
        missing: files present in one folder only ("old only: ..." / "new only: ...");
        differences: one line per value beyond the tolerance (file, place, old, new);
        worst: the largest relative difference seen [-];
        values: how many values were compared;
        skipped: files not compared, "path (kind)"; skipped_fields: "file: column or
        key" of the timing and environment figures not compared.
    """

    files: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    differences: list[str] = field(default_factory=list)
    worst: float = 0.0
    values: int = 0
    skipped: list[str] = field(default_factory=list)
    skipped_fields: list[str] = field(default_factory=list)

    @property
    def comparable(self) -> bool:
        """True when at least one value was compared."""
        return self.values > 0

    @property
    def equal(self) -> bool:
        """True when something was compared, no file is missing and no value differs
        beyond the tolerance."""
        return self.comparable and not self.missing and not self.differences

    def _skip(self, text: str) -> None:
        if text not in self.skipped_fields:
            self.skipped_fields.append(text)

    def lines(self, most: int = 50) -> list[str]:
        """The report as text: what is missing, up to ``most`` differences, what was
        skipped, a summary."""
        out = self.missing + self.differences[:most]
        if self.skipped:
            out.append(f"not compared: {len(self.skipped)} file(s): {', '.join(self.skipped[:20])}"
                       + (" ..." if len(self.skipped) > 20 else ""))
        if self.skipped_fields:
            out.append("not compared (wall-clock or machine figures): "
                       + ", ".join(self.skipped_fields[:30])
                       + (" ..." if len(self.skipped_fields) > 30 else ""))
        out.append(f"{len(self.files)} files compared ({self.values} values), worst relative "
                   f"difference {self.worst:.2e}, {len(self.differences)} beyond tolerance, "
                   f"{len(self.missing)} missing")
        if not self.comparable:
            out.append("NOTHING COMPARED: the folders share no CSV or JSON value (not the "
                       "outputs of the same command?); they are not shown equal")
        return out

    def as_dict(self) -> dict:
        return {"equal": self.equal, "comparable": self.comparable, "files": self.files,
                "values": self.values, "missing": self.missing,
                "differences": self.differences, "worst": self.worst,
                "skipped": self.skipped, "skipped_fields": self.skipped_fields}


def read_table(path: Path) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of a CSV file, within the ``table_mb`` limit.

    Raises:
        ComparisonError: not UTF-8, not CSV, or a row whose length is not the header's
        (file and line named).
    """
    try:
        fh = LimitedText(path, "CSV table", kind="table")
    except OSError as exc:
        raise ComparisonError(f"cannot read {path}: {exc.strerror or exc}") from None
    rows: list[list[str]] = []
    with fh:
        reader = csv.reader(fh)
        try:
            for row in reader:
                if rows and len(row) != len(rows[0]) and any(c.strip() for c in row):
                    raise ComparisonError(f"{path}, line {reader.line_num}: {len(row)} fields, "
                                          f"the header has {len(rows[0])}: a malformed table")
                if any(c.strip() for c in row):
                    rows.append(row)
        except UnicodeDecodeError as exc:
            raise ComparisonError(f"{path} is not a UTF-8 CSV text file ({exc})") from None
        except csv.Error as exc:
            raise ComparisonError(f"{path}, line {reader.line_num}: not a CSV table ({exc})") from None
    return (rows[0], rows[1:]) if rows else ([], [])


def read_json(path: Path):
    """A JSON file's document, within the ``table_mb`` limit; ComparisonError otherwise."""
    try:
        return json.loads(read_limited_bytes(path, "JSON file", kind="table").decode("utf-8"))
    except OSError as exc:
        raise ComparisonError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ComparisonError(f"{path} is not UTF-8 text ({exc})") from None
    except ValueError as exc:
        raise ComparisonError(f"{path} is not a JSON document ({exc})") from None
    except RecursionError:
        raise ComparisonError(f"{path}: the JSON is nested too deeply") from None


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


def _ignored(key: str, ignore: tuple[str, ...]) -> bool:
    return any(key == k or key.endswith(k) for k in ignore)


def _compare_csv(name: str, old: Path, new: Path, rtol: float, atol: float,
                 out: FolderComparison, ignore: tuple[str, ...]) -> None:
    h0, r0 = read_table(old)
    h1, r1 = read_table(new)
    if h0 != h1 or len(r0) != len(r1):
        out.differences.append(f"{name}: header or row count differ ({len(h0)}x{len(r0)} vs "
                               f"{len(h1)}x{len(r1)})")
        return
    for j, col in enumerate(h0):
        if _ignored(col, ignore):
            out._skip(f"{name}: {col}")
            continue
        vals0 = [_as_float(r[j]) for r in r0]
        finite = [abs(v) for v in vals0 if v is not None and math.isfinite(v)]
        scale = max([atol, *finite])
        for i, (a_row, b_row) in enumerate(zip(r0, r1)):
            a, b = a_row[j], b_row[j]
            out.values += 1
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


def _compare_json(name: str, a, b, where: str, rtol: float, atol: float,
                  out: FolderComparison, ignore: tuple[str, ...] = ()) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if _ignored(str(k), ignore):
                out._skip(f"{name}: {k}")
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
        out.values += 1
        d = _relative(float(a), float(b), max(atol, abs(float(a))))
        out.worst = max(out.worst, d)
        if d > rtol:
            out.differences.append(f"{name} {where}: {a} vs {b} (relative {d:.2e})")
    else:
        out.values += 1
        if a != b:
            out.differences.append(f"{name} {where}: {a!r} vs {b!r}")


def _files(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")
            if p.is_file() and not p.is_symlink()}


def _kind(name: str) -> str:
    if Path(name).name == MARKER:
        return "the folder's manifest"
    return SKIPPED_KINDS.get(Path(name).suffix.lower(), "not CSV or JSON")


def compare_folders(old: str | Path, new: str | Path, *, rtol: float = 1e-12,
                    atol: float = 1e-300,
                    ignore: tuple[str, ...] = TIMING_KEYS + ENVIRONMENT) -> FolderComparison:
    """Compare every CSV and JSON file below two folders, value by value.

    Args:
        old, new: the two folders (walked recursively).
        rtol: relative tolerance [-] (CSV values relative to their column's scale).
        atol: smallest scale [same unit as the values], so an all-zero column is
            compared absolutely.
        ignore: file names, CSV columns and JSON keys (or their endings) at any depth,
            to skip, and name as skipped (by default the wall-clock and machine figures).
    Returns:
        A :class:`FolderComparison` (``equal`` False when nothing was compared).
    Raises:
        ComparisonError: a folder is missing, or a file is malformed (named).
    """
    old, new = Path(old), Path(new)
    for folder in (old, new):
        if not folder.is_dir():
            raise ComparisonError(f"'{folder}' is not a folder: give two output folders")
    out = FolderComparison()
    all0, all1 = _files(old), _files(new)
    names0 = {n for n in all0 if Path(n).suffix in COMPARED}
    names1 = {n for n in all1 if Path(n).suffix in COMPARED}
    out.missing = [f"old only: {n}" for n in sorted(names0 - names1)]
    out.missing += [f"new only: {n}" for n in sorted(names1 - names0)]
    out.skipped = [f"{n} ({_kind(n)})" for n in sorted((all0 | all1) - names0 - names1)]
    for name in sorted(names0 & names1):
        if _ignored(Path(name).name, ignore):
            out.skipped.append(f"{name} (wall-clock or machine figures)")
            continue
        out.files.append(name)
        if name.endswith(".csv"):
            _compare_csv(name, old / name, new / name, rtol, atol, out, ignore)
        else:
            _compare_json(name, read_json(old / name), read_json(new / name), "", rtol, atol,
                          out, ignore)
    return out
