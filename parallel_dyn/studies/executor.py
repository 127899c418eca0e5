"""One executor for benchmark suites and design studies: in-process, or on Dask.

A study is a list of independent *tasks* (one benchmark run, one batch of designs),
each a picklable item handed to a module-level function. :func:`run_tasks` runs them

- in this process, one after the other, when ``workers == 1`` and no scheduler is
  given (no start-up cost; what tests and small suites use);
- on an embedded :class:`dask.distributed.LocalCluster` of ``workers`` processes
  (one thread each: the work is NumPy and Pinocchio, which the GIL would serialise);
- on a running Dask cluster given by its ``scheduler`` address (``tcp://host:8786``).

Results are yielded as they complete, as ``(index, result)`` pairs, so that a caller
writes each one at once (an interrupted study resumes from what was written). A
task that raises is yielded as a :class:`TaskFailure` (its error text), never
raised: one broken run is one row, not the end of the study. A lost worker costs
only its in-flight tasks, which Dask runs again (``retries``). On Ctrl-C or an
exception in the caller's loop every pending task is cancelled and the embedded
cluster is closed, so no worker process outlives the call.

Workers load heavy objects once: the task function should memoise them per process
(for instance with :func:`functools.lru_cache` on a loader keyed by the robot's
description), so a robot is built on the worker from its parameters, not shipped
pickled with every task.

This module imports Dask only when a cluster is used.
"""
from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from ..errors import ParallelDynError


class ExecutorError(ParallelDynError):
    """The executor cannot run: Dask missing, a scheduler unreachable, bad worker count."""


@dataclass(frozen=True)
class TaskFailure:
    """A task that raised: the exception's class name and message (and traceback text)."""

    error_type: str
    message: str
    traceback: str = ""

    def __str__(self) -> str:
        return f"{self.error_type}: {self.message}"


def default_workers() -> int:
    """The number of cores this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _guarded(fn: Callable, item: Any) -> Any:
    """Run ``fn(item)`` and turn an exception into a :class:`TaskFailure` (picklable)."""
    try:
        return fn(item)
    except Exception as exc:  # noqa: BLE001 - a failing task is a result, by design
        return TaskFailure(type(exc).__name__, str(exc), traceback.format_exc(limit=8))


def _check_workers(workers: int | None) -> int:
    n = default_workers() if workers is None else workers
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ExecutorError(f"workers must be a whole number >= 1, not {workers!r}")
    return n


def _client(workers: int, scheduler: str | None):
    try:
        from dask.distributed import Client, LocalCluster  # deferred: optional, slow to import
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise ExecutorError("running on several workers needs dask.distributed: "
                            "pip install 'dask[distributed]'") from exc
    if scheduler:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from exc
    cluster = _local_cluster(LocalCluster, workers)
    return Client(cluster), cluster


def _local_cluster(LocalCluster, workers: int):
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address=":0", silence_logs=50)


@contextmanager
def embedded_cluster(workers: int | None = None) -> Iterator[str]:
    """An embedded LocalCluster of ``workers`` processes kept open for several
    :func:`run_tasks` calls (pass the yielded scheduler address as ``scheduler``), so
    that workers keep what they memoised between rounds; closed on exit.

    Raises:
        ExecutorError: a bad worker count, or dask.distributed missing.
    """
    n = _check_workers(workers)
    try:
        from dask.distributed import LocalCluster  # deferred: dask.distributed is optional
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise ExecutorError("running on several workers needs dask.distributed: "
                            "pip install 'dask[distributed]'") from exc
    cluster = _local_cluster(LocalCluster, n)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


@contextmanager
def connected(scheduler: str | None) -> Iterator[Any]:
    """One Dask client of a running scheduler for several :func:`run_tasks` calls (pass
    it as ``client``: each call then skips connecting, about 0.1 s), or None without a
    scheduler; closed on exit.

    Raises:
        ExecutorError: dask.distributed missing, or the scheduler unreachable.
    """
    if scheduler is None:
        yield None
        return
    client, _ = _client(1, scheduler)
    try:
        yield client
    finally:
        client.close()


def run_tasks(fn: Callable[[Any], Any], items: Sequence[Any], *, workers: int | None = 1,
              scheduler: str | None = None, retries: int = 2,
              client: Any = None) -> Iterator[tuple[int, Any]]:
    """Run ``fn`` on every item; yield ``(index, result)`` as each task completes.

    Args:
        fn: a module-level (picklable) function of one item.
        items: the task items (picklable), shape (n_tasks,).
        workers: processes of the embedded cluster; 1 runs in this process; None uses
            every available core. Ignored when ``scheduler`` is given.
        scheduler: address of a running Dask scheduler, or None.
        retries: how often Dask reruns a task whose worker was lost.
        client: a connected Dask client (:func:`connected`) to use, and leave open,
            instead of connecting to ``scheduler`` for this call.
    Yields:
        ``(index into items, fn(item) or TaskFailure)``, in completion order.
    Raises:
        ExecutorError: a bad worker count, or an unreachable scheduler.
    """
    n = _check_workers(workers)
    if client is None and scheduler is None and n == 1:
        for i, item in enumerate(items):
            yield i, _guarded(fn, item)
        return
    own = client is None
    if own:
        client, cluster = _client(n, scheduler)
    try:
        yield from _completed(_submit(client, fn, items, retries))
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


def started_tasks(fn: Callable[[Any], Any], items: Sequence[Any], *, client: Any = None,
                  retries: int = 2) -> Iterator[tuple[int, Any]]:
    """:func:`run_tasks` with every task submitted at once to ``client``'s cluster, so
    that the caller works while they run; iterate the result for ``(index, result)``
    pairs in completion order (closing it early cancels the rest). Without a client the
    tasks run in this process, one by one, as the result is iterated."""
    if client is None:
        return run_tasks(fn, items, workers=1)
    return _completed(_submit(client, fn, items, retries))


def _submit(client, fn: Callable, items: Sequence[Any], retries: int) -> list:
    return [client.submit(_guarded, fn, item, pure=False, retries=retries) for item in items]


def _completed(futures: list) -> Iterator[tuple[int, Any]]:
    """(index, result or TaskFailure) of submitted futures as they complete; the
    futures not done are cancelled when the iteration ends or is closed."""
    try:
        from dask.distributed import as_completed  # deferred: dask.distributed is optional
        index = {f.key: i for i, f in enumerate(futures)}
        for future in as_completed(futures):
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001 - lost beyond its retries
                result = TaskFailure(type(exc).__name__, str(exc))
            yield index[future.key], result
    finally:
        for f in futures:
            if not f.done():
                f.cancel()
