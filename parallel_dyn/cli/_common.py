"""Helpers shared by the sub-commands: progress bars on stderr, robot loading."""
from __future__ import annotations

import sys
from contextlib import contextmanager


@contextmanager
def progress(description: str, total: int):
    """A rich progress bar on stderr when it is a terminal; silent otherwise.

    Yields a callable ``advance(k)`` to call with the index of the item just done.
    """
    if not sys.stderr.isatty():
        yield lambda k=None: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeRemainingColumn(), console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda k=None: bar.advance(task)


def info(message: str) -> None:
    """A status line on stderr (stdout stays clean for data)."""
    print(message, file=sys.stderr)
