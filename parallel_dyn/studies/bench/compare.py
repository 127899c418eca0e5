"""Two suite result folders compared run by run: what got slower, what changed.

Runs are matched by ``run_id`` (what defines a run, not where or when it ran). For
each run in both folders:

- timings: the ratio new/old of every stage's microseconds per sample. Timings are
  noisy (one-shot stages of microseconds on a loaded machine vary by 10x), so a
  slowdown is decided relative to the noise of the comparison itself: with ``s`` the
  robust spread (1.4826 x the median absolute deviation) of the log ratios of every
  compared timing, a timing is slower when ``log(ratio) > log(time_threshold) + z s``
  (``noise_z``, default 3) and faster symmetrically; with fewer than
  :data:`MIN_TIMINGS_FOR_SPREAD` timings there is no spread and the threshold alone
  decides. Stages where both times are under ``min_us`` are ignored. The threshold
  used is reported; ``timings=False`` leaves timings out;
- quality figures: the relative change ``|new - old| / max(|old|, atol)``; a change
  above ``rtol`` is reported (and is a regression: results should not move);
- quality flags (replay figures beyond verify's targets, ``quality_flags``): a flag
  new in NEW is a regression; every flagged run is listed;
- status: ok -> failed is a regression, failed -> ok an improvement.

Runs in one folder only are listed. When no run is in both folders nothing was
compared: :attr:`BenchComparison.comparable` is False and ``parallel-dyn bench
compare`` exits 3 saying so (never "no regression"). :func:`compare_results` returns
a :class:`BenchComparison`; ``regressions`` decides the exit status (3 when there is
one).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


from ...errors import ComparisonError, ParallelDynError
from .journal import upgrade
from .table import QUALITY, TIMINGS
from ...report.compare import read_json

#: Fewest compared timings from which their spread is estimated.
MIN_TIMINGS_FOR_SPREAD = 8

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
    flagged: list = field(default_factory=list)
    timings_compared: int = 0
    timing_spread: float | None = None
    timing_limit: float | None = None
    timings: bool = True

    @property
    def comparable(self) -> bool:
        """True when at least one run is in both folders."""
        return bool(self.matched)

    @property
    def regressions(self) -> int:
        """Slowdowns + changed figures + new quality flags + runs that failed and did not
        before."""
        return len(self.slower) + len(self.changed) + sum(1 for f in self.flagged if f[3]) + \
            sum(1 for s in self.status if s[2] == "ok" and s[3] != "ok")

    @property
    def unchanged(self) -> bool:
        return self.comparable and not (self.slower or self.faster or self.changed or
                                        self.status or self.only_old or self.only_new or
                                        any(f[3] for f in self.flagged))

    def as_dict(self) -> dict:
        keys = ("run_id", "run", "column", "old", "new")
        return {"matched": len(self.matched), "only_old": self.only_old, "only_new": self.only_new,
                "slower": [dict(zip(keys + ("ratio",), s)) for s in self.slower],
                "faster": [dict(zip(keys + ("ratio",), s)) for s in self.faster],
                "changed": [dict(zip(keys + ("relative",), s)) for s in self.changed],
                "status": [dict(zip(("run_id", "run", "old", "new"), s)) for s in self.status],
                "flagged": [dict(zip(("run_id", "run", "flags", "new"), f)) for f in self.flagged],
                "timings_compared": self.timings_compared, "timing_spread": self.timing_spread,
                "timing_ratio_limit": self.timing_limit, "comparable": self.comparable,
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
        for rid, label, flags, new in self.flagged:
            out.append(f"{'FLAGGED' if new else 'flagged'} {label} [{rid}]: {flags}"
                       + (" (new)" if new else " (as in OLD)"))
        for rid in self.only_old:
            out.append(f"only in OLD: {rid}")
        for rid in self.only_new:
            out.append(f"only in NEW: {rid}")
        if not self.timings:
            out.append("timings: not compared (--no-timing)")
        elif self.timing_limit is not None:
            spread = ("" if self.timing_spread is None else
                      f"; their spread (log ratios) {self.timing_spread:.3f}")
            out.append(f"timings: {self.timings_compared} compared{spread}; a stage counts as "
                       f"slower beyond {self.timing_limit:.3g}x")
        if not self.comparable:
            out.append("NOTHING COMPARED: no run of OLD is in NEW (other suites, or other "
                       "settings): no verdict on regressions")
            return out
        out.append(f"{self.regressions} regression(s)" if self.regressions else
                   "no regression" + ("" if not self.unchanged else ", no change"))
        return out


def read_results(folder: str | Path) -> dict[str, dict]:
    """{run_id: row} of a suite output folder (its results.json).

    Raises:
        ParallelDynError: no readable results.json in the folder.
    """
    path = Path(folder) / "results.json"
    if not path.is_file():
        raise ComparisonError(f"{folder} is not a 'parallel-dyn bench' output folder (no "
                              f"{path})")
    try:
        doc = read_json(path)
    except ComparisonError as exc:
        raise ComparisonError(f"{folder} is not a 'parallel-dyn bench' output folder "
                              f"(cannot read {path}: {exc})") from None
    try:
        return {str(r["run_id"]): upgrade(r) for r in doc["runs"] if isinstance(r, dict)}
    except (KeyError, TypeError, AttributeError) as exc:
        raise ComparisonError(f"{folder} is not a 'parallel-dyn bench' output folder "
                              f"(cannot read {path}: no runs with run_id: {exc})") from None


def _label(r: dict) -> str:
    return f"{r.get('robot')} {r.get('trajectory')} {r.get('distribution')} ({r.get('actuation')}" \
           f", {r.get('limits')}, {r.get('workers')} worker(s))"


def _num(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def compare_results(old: str | Path, new: str | Path, *, time_threshold: float = 1.5,
                    rtol: float = 1e-9, atol: float = 1e-300, min_us: float = 0.5,
                    timings: bool = True, timing_columns=COMPARED_TIMINGS,
                    noise_z: float = 3.0) -> BenchComparison:
    """Compare two suite output folders (see the module docstring).

    Args:
        time_threshold: new/old ratio beyond which a timing is a slowdown (> 1) when the
            timings have no spread; with a spread s, beyond ``time_threshold * exp(z s)``.
        rtol: relative change beyond which a quality figure has changed [-].
        atol: smallest scale of a figure's change [the figure's unit].
        min_us: timings below this in both folders are not compared [us/sample].
        timings: compare timings at all; noise_z: z, the spreads above the threshold.
    Raises:
        ComparisonError: a folder without a readable results.json.
    """
    if not time_threshold > 1:
        raise ParallelDynError(f"the time threshold is a ratio above 1, got {time_threshold}")
    if not (math.isfinite(noise_z) and noise_z >= 0):
        raise ParallelDynError(f"the noise factor z must be a finite number >= 0, got {noise_z}")
    a, b = read_results(old), read_results(new)
    out = BenchComparison(only_old=sorted(set(a) - set(b)), only_new=sorted(set(b) - set(a)),
                          timings=timings)
    ratios = []
    for rid in [k for k in a if k in b]:
        ra, rb = a[rid], b[rid]
        out.matched.append(rid)
        label = _label(rb)
        if ra.get("status") != rb.get("status"):
            out.status.append((rid, label, ra.get("status"), rb.get("status")))
        if ra.get("status") != "ok" or rb.get("status") != "ok":
            continue
        flags = rb.get("quality_flags") or ""
        if flags:
            out.flagged.append((rid, label, flags, flags != (ra.get("quality_flags") or "")))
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
            ratios.append((rid, label, col, x, y, y / x))
    if timings and out.matched:
        _judge_timings(out, ratios, time_threshold, noise_z)
    return out


def _judge_timings(out: BenchComparison, ratios: list, threshold: float, z: float) -> None:
    """Slower and faster timings, beyond the threshold and the noise (module docstring)."""
    out.timings_compared = len(ratios)
    logs = np.log([r[5] for r in ratios]) if ratios else np.zeros(0)
    limit = math.log(threshold)
    if len(ratios) >= MIN_TIMINGS_FOR_SPREAD:
        spread = 1.4826 * float(np.median(np.abs(logs - np.median(logs))))
        out.timing_spread = spread
        limit += z * spread
    out.timing_limit = math.exp(limit)
    for r, lg in zip(ratios, logs):
        if lg > limit:
            out.slower.append(r)
        elif lg < -limit:
            out.faster.append(r)
