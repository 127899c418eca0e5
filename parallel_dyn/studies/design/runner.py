"""Run a design study: rounds of designs, evaluated as batches of tasks on the executor.

``run_study(study, output=DIR, workers=2)`` evaluates the starting design and every
design the search asks for, through :func:`parallel_dyn.studies.executor.run_tasks`
(in this process with one worker; an embedded Dask LocalCluster, kept open for the
whole study, otherwise; a running cluster with ``scheduler``). Each batch's records
are written as they come back, so an interrupted study resumes where it stopped; a
worker lost mid-batch costs that batch, which Dask runs again. When every design is
in, the table, the Pareto front, the chosen designs' robot folders and the report are
written (:mod:`.report`).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

from ...errors import OutputError
from ..executor import (ExecutorError, TaskFailure, _check_workers, connected, embedded_cluster,
                        run_tasks)
from .evaluate import Batch, evaluate_batch, new_record
from .manifest import load_study
from .report import write_outputs
from .search import Design, make_search
from .store import FolderStore, MemoryStore
from .study import Study
from .table import DesignTable, choose


def auto_batch(n: int, workers: int) -> int:
    """Designs per task: about four tasks per worker and round, between 1 and 16."""
    return max(1, min(16, math.ceil(n / (4 * max(workers, 1)))))


class _Engine:
    """Evaluates lists of designs on the executor and stores the records."""

    def __init__(self, study: Study, store, *, workers: int, scheduler: str | None,
                 progress: Callable | None, client=None):
        self.study, self.store = study, store
        self.workers, self.scheduler, self.client = workers, scheduler, client
        self.progress = progress
        self.evaluated = 0  # designs evaluated by this run (not read back)

    def evaluate(self, designs: list[Design]) -> None:
        todo = [d for d in designs if d.id not in self.store]
        if not todo:
            return
        size = self.study.search.batch or auto_batch(len(todo), self.workers)
        items = [Batch(self.study, tuple((d.id, d.origin, d.values) for d in todo[i:i + size]))
                 for i in range(0, len(todo), size)]
        for index, result in run_tasks(evaluate_batch, items, workers=self.workers,
                                       scheduler=self.scheduler, client=self.client):
            if isinstance(result, TaskFailure):  # the whole batch is lost: each design a row
                result = [dict(new_record(self.study, v, design_id=i, origin=o), status="failed",
                               reason=f"task failed: {result}") for i, o, v in items[index].designs]
            kept = self.store.add(result)
            self.evaluated += len(kept)
            if self.progress is not None:
                self.progress(len(self.store.records) - 1)
        self.store.sync()  # the round's records on disk (each batch's are flushed)

    def records_of(self, designs: list[Design]) -> list[dict]:
        """The stored records of designs (checked against what was asked)."""
        out = []
        for d in designs:
            rec = self.store.get(d.id)
            if rec is None or rec["origin"] != d.origin or rec["parameters"] != d.values:
                raise OutputError(
                    f"the results in '{self.store.folder}' do not match this study's design "
                    f"{d.id} ({d.origin}); the folder was written by another version of the "
                    "study: restart to discard it")
            out.append(rec)
        return out


def _cluster_size(address: str) -> int:
    """Workers of a running Dask cluster (for the batch size), asked before any work.

    Raises:
        ExecutorError: the scheduler cannot be reached.
    """
    try:
        from dask.distributed import Client  # deferred: optional, slow to import
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise ExecutorError("a Dask scheduler needs dask.distributed: pip install "
                            "'dask[distributed]'") from exc
    try:
        with Client(address, timeout="10s") as client:
            return max(1, len(client.scheduler_info().get("workers", {})))
    except (OSError, TimeoutError, ValueError) as exc:
        raise ExecutorError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None


@contextmanager
def _cluster(workers: int, scheduler: str | None):
    """(scheduler address, one connected client for the whole study, embedded): the
    given scheduler's (not embedded), or an embedded cluster's, or (None, None, False)
    in this process."""
    if scheduler is not None or workers == 1:
        with connected(scheduler) as client:
            yield scheduler, client, False
    else:
        with embedded_cluster(workers) as address, connected(address) as client:
            yield address, client, True


def planned_designs(study: Study) -> int | None:
    """How many designs the study evaluates (at most, for NSGA-II), the start included."""
    s = study.search
    if s.method == "grid":
        return 1 + math.prod(dict(s.levels).get(b.name, 5) for b in study.vary)
    if s.method == "random":
        return 1 + s.samples
    return 1 + s.population * s.generations


def run_study(study, *, output: str | Path | None = None, workers: int | None = 1,
              scheduler: str | None = None, restart: bool = False, report: bool = True,
              progress: Callable | None = None, stage: Callable | None = None) -> DesignTable:
    """Run a design study and return its table.

    Args:
        study: a :class:`~.manifest.Study`, a study YAML path, a built-in example name,
            or a study dict (validated first: :class:`~.manifest.StudyError` lists every
            problem before any design is evaluated).
        output: the study folder (incremental results, resumed when it holds this
            study's; then the table, plots, robot folders and report); None keeps
            everything in memory.
        workers: processes (1: in this process; None: every core); ignored with
            ``scheduler`` (the address of a running Dask cluster).
        restart: discard the results already in ``output``.
        report: write the report (Markdown, HTML, figures) besides the table.
        progress: called with the index of the last design recorded.
        stage: called with a sentence when the outputs start being written (after the
            last evaluation: the table, plots, robot folders and, with ``report``, the
            report, which reloads the chosen designs and computes every mode).
    Returns:
        the :class:`~.table.DesignTable` (``chosen`` holds the reported designs' ids).
    """
    study = load_study(study)
    n_workers = _check_workers(workers) if scheduler is None else _cluster_size(scheduler)
    store = FolderStore(output, study, restart=restart) if output is not None else MemoryStore()
    t0 = time.perf_counter()
    try:
        search = make_search(study)
        start = Design(0, "start", study.start_values())
        with _cluster(n_workers, scheduler) as (address, client, embedded):
            engine = _Engine(study, store, workers=n_workers, scheduler=address,
                             progress=progress, client=client)
            first = True
            while (designs := search.ask()) is not None:
                engine.evaluate(([start] if first else []) + designs)
                first = False
                search.tell(engine.records_of(designs))
            engine.evaluate([start])  # a search with no round still has its start
            engine.records_of([start])
            table = DesignTable.from_records(study, list(store.records.values()))
            table.chosen = choose(table, study.report.best)
            if output is not None:
                if stage is not None:
                    stage("writing the table, plots and robot folders" + (
                        " and the report (every distribution mode of the chosen designs)"
                        if report else ""))
                timing = {"wall_s": time.perf_counter() - t0,
                          "evaluated_this_run": engine.evaluated,
                          "workers": n_workers, "scheduler": scheduler}
                # the report's designs on the embedded cluster's workers (this machine's
                # files); a given scheduler's workers may be elsewhere: here
                store.publish(lambda stage: write_outputs(
                    study, table, folder=stage, report=report, timing=timing,
                    client=client if embedded else None))
    finally:
        store.close()
    return table

