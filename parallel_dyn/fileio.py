"""Atomic file output: a file is either complete or absent, never partial."""
from __future__ import annotations

import csv
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def read_time_table(path: str | Path, what: str, error, select) -> tuple[list[str], "np.ndarray"]:
    """Read a CSV whose first selected column is time: numbers, finite, t increasing.

    Args:
        path: the file; what: its name in messages ('trajectory', 'torques');
        error: the exception class to raise; select(header) -> the column names to
            read, in order, starting with 't' (it raises ``error`` itself for a header
            it cannot use).
    Returns:
        (columns, table of shape (n_rows, len(columns))).
    Raises:
        error: unreadable or non-UTF-8 file, empty, a row of the wrong length (blank
        lines are skipped), a
        value that is not a finite number (line and column named), fewer than two
        rows, or time not strictly increasing (line named).
    """
    import numpy as np
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise error(f"{what} {path} is not a UTF-8 CSV text file ({exc})") from None
    lines = [(r, row) for r, row in enumerate(rows, start=1) if any(c.strip() for c in row)]
    if not lines:
        raise error(f"{what} {path} is empty; expected a header line")
    header = [h.strip() for h in lines[0][1]]
    columns = select(header)
    idx = [header.index(c) for c in columns]
    table = np.empty((len(lines) - 1, len(columns)))
    for n_row, (r, row) in enumerate(lines[1:]):
        if len(row) != len(header):
            raise error(f"{what} {path}, line {r}: {len(row)} fields, the header has {len(header)}")
        for k, i in enumerate(idx):
            try:
                val = float(row[i])
            except ValueError:
                raise error(f"{what} {path}, line {r}: column '{columns[k]}' is not a number "
                            f"({row[i]!r})") from None
            if not math.isfinite(val):
                raise error(f"{what} {path}, line {r}: column '{columns[k]}' is {val}; every "
                            "value must be finite")
            table[n_row, k] = val
    if len(table) < 2:
        raise error(f"{what} {path} has {len(table)} row(s); at least 2 are needed")
    dec = np.nonzero(np.diff(table[:, 0]) <= 0)[0]
    if dec.size:
        k = int(dec[0])
        raise error(f"{what} {path}: time is not strictly increasing at line {lines[k + 2][0]} "
                    f"(t = {table[k + 1, 0]:.9g} after {table[k, 0]:.9g})")
    return columns, table


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def publish(tmp: str | Path, path: str | Path) -> None:
    """Give a finished temporary file the usual permissions and rename it to ``path``.

    (``mkstemp`` creates files readable by their owner only.)
    """
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


#: Marker file written into every output folder: a folder holding it may be replaced.
MARKER = ".parallel_dyn-output"


def check_output_directory(path: str | Path) -> Path:
    """Validate an output folder before any work: it must be absent, empty, or a
    previous parallel_dyn output (holding :data:`MARKER`), with a writable parent.

    Raises:
        OutputError: naming the problem and what would be valid.
    """
    from .errors import OutputError
    path = Path(path).expanduser()
    if path.exists() and not path.is_dir():
        raise OutputError(f"output '{path}' exists and is a file; give a folder path")
    if path.is_dir() and any(path.iterdir()) and not (path / MARKER).is_file():
        raise OutputError(f"output folder '{path}' is not empty and was not written by "
                          "parallel_dyn; give a new or empty folder (a previous output is replaced)")
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot create output folder '{path}': '{parent}' is not writable")
    return path


@contextmanager
def output_directory(path: str | Path) -> Iterator[Path]:
    """Build an output folder in a staging folder; publish it only on success.

    The target is checked first (:func:`check_output_directory`). Yields the staging
    folder; on success it replaces ``path`` as a whole (files of an earlier run do
    not survive beside the new ones); on any exception nothing is left behind and
    an earlier output stays as it was.
    """
    path = check_output_directory(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.partial."))
    old = None
    try:
        yield stage
        (stage / MARKER).write_text("written by parallel_dyn; this folder is replaced by the "
                                    "next run that writes here\n")
        os.chmod(stage, 0o777 & ~_umask())
        if path.exists():
            old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.old."))
            os.replace(path, old / "previous")
        os.replace(stage, path)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
