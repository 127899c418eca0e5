"""Helpers shared by the sub-commands: progress bars and status lines on stderr."""
from __future__ import annotations

import sys
from contextlib import contextmanager


@contextmanager
def progress(description: str, total: int):
    """A rich progress bar on stderr when it is a terminal; silent otherwise.

    Yields a callable ``advance(k)`` to call with the index of the item just done
    (items done = k + 1; called without argument, one more item is done).
    """
    if not sys.stderr.isatty():
        yield lambda k=None: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeRemainingColumn(), console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=total)
        def advance(k=None):
            if k is None:
                bar.advance(task)
            else:
                bar.update(task, completed=k + 1)
        yield advance


def info(message: str) -> None:
    """A status line on stderr (stdout stays clean for data)."""
    print(message, file=sys.stderr)
