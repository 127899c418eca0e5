"""A suite from manifest to output folder, through the shared executor.

The output folder follows :mod:`parallel_dyn.fileio`'s rules (checked before any
work; a foreign folder refused; the finished folder published as a whole), with
one addition for resumability: while the suite runs, ``DIR/runs.jsonl`` (the
journal) receives each run's row as it completes. Rerunning the same suite into
the same folder reads the journal and runs only what is missing (``fresh`` starts
over; ``retry_failed`` runs the failed rows again). On Ctrl-C or SIGTERM the
executor cancels what is pending and closes its workers, and the tables are
rebuilt from the journal (``complete: false`` in results.json): every row whole,
no worker left behind.
"""
from __future__ import annotations

import time
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ...fileio import atomic_write_text, check_output_directory, output_directory
from ..executor import TaskFailure, run_tasks
from . import journal
from .manifest import Suite
from .plan import RunSpec, plan
from .table import counts, write_tables
from .task import build_trajectory, execute_chunk, execute_run, identity_row, merge_chunks, warm_up
from .environment import environment
from ...report.tables import write_json
from .report import write_report

#: Files of a suite's output folder besides the journal.
OUTPUTS = ("results.csv", "results_joints.csv", "results.json", "environment.json",
           "suite.yaml", "report.md", "report.html")


@dataclass
class SuiteOutcome:
    """What a suite run produced.

    Attributes:
        folder: the output folder; rows: every row, in plan order; complete: all runs
        recorded; executed: runs executed by this call (the others were in the journal).
    """

    folder: Path
    rows: list = field(default_factory=list)
    complete: bool = True
    executed: int = 0

    @property
    def counts(self) -> dict:
        return counts(self.rows)


def failure_row(spec: RunSpec, failure: TaskFailure, stage: str = "worker") -> dict:
    """The row of a run whose task itself failed (a lost worker, an escaped error)."""
    row = identity_row(spec)
    row.update(status="error", error_stage=stage, error_type=failure.error_type,
               error=failure.message, traceback=failure.traceback)
    return row


def _warm(spec: RunSpec) -> int:
    """Load a run's robot and trajectory on a worker (so timing starts warm)."""
    warm_up()
    build_trajectory(spec)
    return 0


def run_chunked(spec: RunSpec, *, scheduler: str | None = None) -> dict:
    """A run whose samples are split over ``spec.workers`` processes.

    The cluster (an embedded LocalCluster unless a scheduler is given) is started and
    warmed (robot and trajectory loaded) before the clock starts; the run's total is
    the wall-clock time of the parallel section, its per-stage times the slowest chunk's.
    """
    cluster = None
    if scheduler is None:
        from dask.distributed import LocalCluster  # deferred: dask.distributed is slow to import
        # (dashboard_address=None still serves a dashboard on 8787, and warns when that
        # port is taken: a free port keeps stderr clean)
        cluster = LocalCluster(n_workers=spec.workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=50)
        address = cluster.scheduler_address
    else:
        address = scheduler
    try:
        with closing(run_tasks(_warm, [spec] * spec.workers, scheduler=address)) as it:
            for _, res in it:
                if isinstance(res, TaskFailure):
                    return failure_row(spec, res, "trajectory")
        items = [(spec, k, spec.workers) for k in range(spec.workers)]
        t0 = time.perf_counter()
        parts = []
        with closing(run_tasks(execute_chunk, items, scheduler=address)) as it:
            for _, res in it:
                if isinstance(res, TaskFailure):
                    return failure_row(spec, res, "chunk")
                parts.append(res)
        return merge_chunks(spec, parts, time.perf_counter() - t0)
    finally:
        if cluster is not None:
            cluster.close()


def _suite_yaml(suite: Suite) -> str:
    return yaml.safe_dump(suite.document, sort_keys=False)


def finish(folder: Path, suite: Suite, rows: list, *, complete: bool, report: bool) -> None:
    """Publish the output folder: journal, tables, environment, manifest, report."""
    with output_directory(folder, mutable=(journal.JOURNAL,)) as stage:
        atomic_write_text(stage / journal.JOURNAL, journal.text(rows))
        write_tables(stage, rows, suite=suite, complete=complete)
        env = environment()
        write_json(stage / "environment.json", env)
        atomic_write_text(stage / "suite.yaml", _suite_yaml(suite))
        if report:
            write_report(stage, suite, rows, env, complete=complete)


def run_suite(suite: Suite, output: str | Path, *, workers: int = 1, scheduler: str | None = None,
              fresh: bool = False, retry_failed: bool = False, report: bool = True,
              progress=None) -> SuiteOutcome:
    """Run every run of a suite not yet in ``output``'s journal, then publish the folder.

    Args:
        workers: processes for the suite's runs (1: in this process).
        scheduler: a running Dask scheduler's address (then ``workers`` is ignored).
        fresh: ignore an earlier journal (the folder is replaced).
        retry_failed: run again the rows of an earlier journal that failed.
        report: write report.md and report.html (with plots).
        progress: callable() after each run (recorded or found in the journal).
    Raises:
        OutputError: ``output`` is a file or a foreign non-empty folder (before any work).
    """
    folder = check_output_directory(output)
    runs, plan_rows = plan(suite)
    done = {} if fresh else journal.read(folder / journal.JOURNAL)
    if retry_failed:
        done = {k: r for k, r in done.items() if r.get("status") != "error"}
    if not (folder / journal.JOURNAL).is_file() or fresh:
        with output_directory(folder, mutable=(journal.JOURNAL,)) as stage:  # an empty journal, published as our output
            atomic_write_text(stage / journal.JOURNAL, journal.text(done.values()))
            atomic_write_text(stage / "suite.yaml", _suite_yaml(suite))
    tick = progress or (lambda: None)
    for _ in plan_rows:
        tick()
    pending = []
    for spec in runs:
        if spec.run_id in done:
            tick()
        else:
            pending.append(spec)
    pooled = [s for s in pending if s.workers == 1]
    chunked = [s for s in pending if s.workers > 1]
    outcome = SuiteOutcome(folder)
    path = folder / journal.JOURNAL

    def record(row):
        done[row["run_id"]] = row  # first: an interruption during the append loses nothing,
        outcome.executed += 1      # as the journal is rewritten from ``done`` at the end
        journal.append(path, row)
        tick()

    complete = False
    try:
        with closing(run_tasks(execute_run, pooled, workers=workers, scheduler=scheduler)) as it:
            for i, res in it:
                record(res if isinstance(res, dict) else failure_row(pooled[i], res))
        for spec in chunked:
            record(run_chunked(spec, scheduler=scheduler))
        complete = True
    finally:
        by_id = {r["run_id"]: r for r in plan_rows}
        order = [s.run_id for s in runs] + [r["run_id"] for r in plan_rows]
        outcome.rows = [done.get(k, by_id.get(k)) for k in order if k in done or k in by_id]
        outcome.complete = complete
        finish(folder, suite, outcome.rows, complete=complete, report=report and complete)
    return outcome
