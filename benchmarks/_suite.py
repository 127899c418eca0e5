"""Shared by the scripts of benchmarks/: run a suite through the library and read its rows.

Every timing in these scripts comes from ``parallel-dyn bench`` (the suite runner and
:func:`parallel_dyn.studies.bench.stages.best_of`), so a script and a suite cannot
disagree on how a stage is timed.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout


def run(name: str, output: str | None = None, *, samples=None, repeats: int | None = None,
        workers: int = 1) -> list[dict]:
    """Run the built-in suite (or manifest) ``name``; return its rows (plan order)."""
    from parallel_dyn.studies.bench.manifest import load_manifest
    from parallel_dyn.studies.bench.runner import run_suite
    suite = load_manifest(name)
    if samples is not None:
        suite.samples = list(samples)
    if repeats is not None:
        suite.repeats = repeats
    def tick():
        print(".", end="", file=sys.stderr, flush=True)
    if output is not None:
        rows = run_suite(suite, output, workers=workers, progress=tick).rows
    else:
        with tempfile.TemporaryDirectory(prefix=f"bench-{suite.name}-") as tmp:
            rows = run_suite(suite, Path(tmp) / "out", workers=workers, report=False,
                             progress=tick).rows
    print(file=sys.stderr)
    return rows


def markdown_table(head: list[str], body: list[list]) -> str:
    """A Markdown table (numbers to 3 significant digits)."""
    from parallel_dyn.studies.bench.report import fmt
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(fmt(v, 3) for v in row) + " |" for row in body]
    return "\n".join(lines) + "\n"
