"""The run journal: one JSON line per finished run, appended as runs complete.

``DIR/runs.jsonl`` is what makes a suite resumable and interruption-safe: a line is
written in one call and flushed to disk before the next run is recorded, so after
Ctrl-C, SIGTERM or a crash every recorded run is whole (a torn last line, which
only a power cut could leave, is ignored when read). The tidy tables are rebuilt
from it.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

JOURNAL = "runs.jsonl"
#: Columns renamed when efforts got their unit by joint type (docs/units.md): rows
#: written before are read under the new names, so that an older folder resumes and
#: compares.
RENAMED = {"torque_peak_N_m": "effort_peak", "torque_rms_N_m": "effort_rms",
           "limit_N_m": "effort_limit"}


def upgrade(row: dict) -> dict:
    """A stored row under the current column names (:data:`RENAMED`; also its
    ``per_joint`` figures)."""
    out = {RENAMED.get(k, k): v for k, v in row.items()}
    if isinstance(out.get("per_joint"), dict):
        out["per_joint"] = {RENAMED.get(k, k): v for k, v in out["per_joint"].items()}
    return out


def clean(value):
    """JSON-safe copy: non-finite floats become None, NumPy scalars Python numbers."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def append(path: str | Path, row: dict) -> None:
    """Append one row as a JSON line and push it to disk."""
    line = json.dumps(clean(row), separators=(",", ":")) + "\n"
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(line)
        fh.flush()
        os.fsync(fh.fileno())


def read(path: str | Path) -> dict[str, dict]:
    """{run_id: row} of a journal (the last line of a run id wins; a torn line is skipped)."""
    rows: dict[str, dict] = {}
    path = Path(path)
    if not path.is_file():
        return rows
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if isinstance(row, dict) and "run_id" in row:
            rows[row["run_id"]] = upgrade(row)
    return rows


def text(rows) -> str:
    """A journal's content for these rows, in order."""
    return "".join(json.dumps(clean(r), separators=(",", ":")) + "\n" for r in rows)
