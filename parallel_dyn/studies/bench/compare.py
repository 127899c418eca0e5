"""Two suite result folders compared run by run: what got slower, what changed.

Runs are matched by ``run_id`` (what defines a run, not where or when it ran). For
each run in both folders:

- timings: the ratio new/old of every stage's microseconds per sample; a ratio
  above ``time_threshold`` is a slowdown (a regression), below its inverse a
  speed-up; stages where both times are under ``min_us`` are ignored (noise);
- quality figures: the relative change ``|new - old| / max(|old|, atol)``; a change
  above ``rtol`` is reported (and is a regression: results should not move);
- status: ok -> failed is a regression, failed -> ok an improvement.

Runs in one folder only are listed. :func:`compare_results` returns a
:class:`BenchComparison`; ``regressions`` decides the exit status of
``parallel-dyn bench compare`` (3 when there is one).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ...errors import ParallelDynError
from .journal import upgrade
from .table import QUALITY, TIMINGS

#: Timing columns compared by default (the speed-up is derived, not measured).
COMPARED_TIMINGS = tuple(t for t in TIMINGS if t not in ("speedup", "chunks_us_per_sample"))


@dataclass
class BenchComparison:
    """Outcome of :func:`compare_results`.

    Attributes:
        matched: run ids in both; only_old, only_new: run ids in one folder only;
        slower, faster: (run_id, label, column, old, new, ratio); changed: (run_id,
        label, column, old, new, relative change); status: (run_id, label, old, new).
    """

    matched: list = field(default_factory=list)
    only_old: list = field(default_factory=list)
    only_new: list = field(default_factory=list)
    slower: list = field(default_factory=list)
    faster: list = field(default_factory=list)
    changed: list = field(default_factory=list)
    status: list = field(default_factory=list)

    @property
    def regressions(self) -> int:
        """Slowdowns + changed figures + runs that failed and did not before."""
        return len(self.slower) + len(self.changed) + \
            sum(1 for s in self.status if s[2] == "ok" and s[3] != "ok")

    @property
    def unchanged(self) -> bool:
        return not (self.slower or self.faster or self.changed or self.status or
                    self.only_old or self.only_new)

    def as_dict(self) -> dict:
        keys = ("run_id", "run", "column", "old", "new")
        return {"matched": len(self.matched), "only_old": self.only_old, "only_new": self.only_new,
                "slower": [dict(zip(keys + ("ratio",), s)) for s in self.slower],
                "faster": [dict(zip(keys + ("ratio",), s)) for s in self.faster],
                "changed": [dict(zip(keys + ("relative",), s)) for s in self.changed],
                "status": [dict(zip(("run_id", "run", "old", "new"), s)) for s in self.status],
                "regressions": self.regressions}

    def lines(self) -> list[str]:
        """A human-readable report."""
        out = [f"{len(self.matched)} runs matched, {len(self.only_old)} only in OLD, "
               f"{len(self.only_new)} only in NEW"]
        for rid, label, col, a, b, r in self.slower:
            out.append(f"SLOWER  {label} [{rid}]: {col} {a:.4g} -> {b:.4g} ({r:.2f}x)")
        for rid, label, col, a, b, r in self.faster:
            out.append(f"faster  {label} [{rid}]: {col} {a:.4g} -> {b:.4g} ({r:.2f}x)")
        for rid, label, col, a, b, d in self.changed:
            out.append(f"CHANGED {label} [{rid}]: {col} {a!r} -> {b!r} (relative {d:.2e})")
        for rid, label, a, b in self.status:
            out.append(f"{'FAILED ' if a == 'ok' else 'status '} {label} [{rid}]: {a} -> {b}")
        for rid in self.only_old:
            out.append(f"only in OLD: {rid}")
        for rid in self.only_new:
            out.append(f"only in NEW: {rid}")
        out.append(f"{self.regressions} regression(s)" if self.regressions else
                   "no regression" + ("" if not self.unchanged else ", no change"))
        return out


def read_results(folder: str | Path) -> dict[str, dict]:
    """{run_id: row} of a suite output folder (its results.json).

    Raises:
        ParallelDynError: no readable results.json in the folder.
    """
    path = Path(folder) / "results.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        return {r["run_id"]: upgrade(r) for r in doc["runs"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ParallelDynError(f"{folder} is not a 'parallel-dyn bench' output folder (cannot "
                               f"read {path}: {exc})") from None


def _label(r: dict) -> str:
    return f"{r.get('robot')} {r.get('trajectory')} {r.get('distribution')} ({r.get('actuation')}" \
           f", {r.get('limits')}, {r.get('workers')} worker(s))"


def _num(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def compare_results(old: str | Path, new: str | Path, *, time_threshold: float = 1.5,
                    rtol: float = 1e-9, atol: float = 1e-300, min_us: float = 0.5,
                    timings: bool = True, timing_columns=COMPARED_TIMINGS) -> BenchComparison:
    """Compare two suite output folders (see the module docstring).

    Args:
        time_threshold: new/old ratio beyond which a timing is a slowdown (> 1).
        rtol: relative change beyond which a quality figure has changed [-].
        atol: smallest scale of a figure's change [the figure's unit].
        min_us: timings below this in both folders are not compared [us/sample].
        timings: compare timings at all.
    """
    if not time_threshold > 1:
        raise ParallelDynError(f"the time threshold is a ratio above 1, got {time_threshold}")
    a, b = read_results(old), read_results(new)
    out = BenchComparison(only_old=sorted(set(a) - set(b)), only_new=sorted(set(b) - set(a)))
    for rid in [k for k in a if k in b]:
        ra, rb = a[rid], b[rid]
        out.matched.append(rid)
        label = _label(rb)
        if ra.get("status") != rb.get("status"):
            out.status.append((rid, label, ra.get("status"), rb.get("status")))
        if ra.get("status") != "ok" or rb.get("status") != "ok":
            continue
        for col in QUALITY:
            x, y = _num(ra.get(col)), _num(rb.get(col))
            if x is None and y is None:
                continue
            if x is None or y is None:
                out.changed.append((rid, label, col, ra.get(col), rb.get(col), math.inf))
                continue
            d = 0.0 if x == y else abs(y - x) / max(abs(x), atol)
            if d > rtol:
                out.changed.append((rid, label, col, x, y, d))
        if not timings:
            continue
        for col in timing_columns:
            x, y = _num(ra.get(col)), _num(rb.get(col))
            if x is None or y is None or max(x, y) < min_us or x <= 0 or y <= 0:
                continue
            ratio = y / x
            if ratio > time_threshold:
                out.slower.append((rid, label, col, x, y, ratio))
            elif ratio < 1 / time_threshold:
                out.faster.append((rid, label, col, x, y, ratio))
    return out
