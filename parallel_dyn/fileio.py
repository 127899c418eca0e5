"""Atomic file output: a file is either complete or absent, never partial."""
from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import OutputError, ResourceLimitError
from .resources import LimitedText, get_limit
from .version import __version__


def read_time_table(path: str | Path, what: str, error, select, *,
                    jumps: bool = False) -> tuple[list[str], "np.ndarray"]:
    """Read a CSV whose first selected column is time: numbers, finite, t increasing.

    The file is read line by line into a growing array (no list of rows of strings),
    within the ``table_mb`` and ``samples`` resource limits.

    Args:
        path: the file; what: its name in messages ('trajectory', 'torques');
        error: the exception class to raise; select(header) -> the column names to
            read, in order, starting with 't' (it raises ``error`` itself for a header
            it cannot use); jumps: a time may be given twice in a row (a torques table's
            jump), not thrice.
    Returns:
        (columns, table of shape (n_rows, len(columns))).
    Raises:
        error: unreadable or non-UTF-8 file, empty, a column named twice in the header
        (both positions named), a row of the wrong length (blank lines are skipped), a
        value that is not a finite number (line and column named), fewer than two
        rows, or time not strictly increasing (line named). A UTF-8 byte-order mark is
        ignored.
        ResourceLimitError: a file larger than ``table_mb`` (a device such as /dev/zero
        is stopped there) or with more rows than ``samples``.
    """
    path = Path(path)
    note_input(path)
    try:
        fh = LimitedText(path, what, kind="table")
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    max_rows = get_limit("samples")
    with fh:
        reader = csv.reader(fh)
        try:
            header, header_line = None, 0
            for row in reader:
                if any(c.strip() for c in row):
                    header, header_line = [h.strip() for h in row], reader.line_num
                    break
            if header is None:
                raise error(f"{what} {path} is empty; expected a header line")
            twice = [h for i, h in enumerate(header) if h in header[:i]]
            if twice:
                name = twice[0]
                at = [str(i + 1) for i, h in enumerate(header) if h == name]
                raise error(f"{what} {path}, line {header_line}: column(s) "
                            f"{sorted(set(twice))} appear more than once (column '{name}' at "
                            f"positions {', '.join(at)}); name each column once")
            columns = select(header)
            idx = [header.index(c) for c in columns]
            table = np.empty((256, len(columns)))
            line_of = np.empty(256, dtype=np.int64)
            n = 0
            for row in reader:
                if not any(c.strip() for c in row):
                    continue
                r = reader.line_num
                if len(row) != len(header):
                    raise error(f"{what} {path}, line {r}: {len(row)} fields, the header has "
                                f"{len(header)}")
                if n == len(table):
                    if n >= max_rows:
                        raise ResourceLimitError(f"{what} {path} has more than {max_rows:.0f} "
                                                 "rows", limit="samples", needed=n + 1,
                                                 allowed=max_rows)
                    grow = int(min(2 * n, max_rows))
                    table = np.resize(table, (grow, len(columns)))
                    line_of = np.resize(line_of, grow)
                for k, i in enumerate(idx):
                    try:  # float() reads '0_0.0' as 0.0: digit separators are refused
                        val = float(row[i]) if "_" not in row[i] else float("x")
                    except ValueError:
                        why = " (written with '_': give digits only)" if "_" in row[i] else ""
                        raise error(f"{what} {path}, line {r}: column '{columns[k]}' is not a "
                                    f"number ({row[i][:40]!r}){why}") from None
                    if not math.isfinite(val):
                        raise error(f"{what} {path}, line {r}: column '{columns[k]}' is {val}; "
                                    "every value must be finite")
                    table[n, k] = val
                line_of[n] = r
                n += 1
        except UnicodeDecodeError as exc:
            raise error(f"{what} {path} is not a UTF-8 CSV text file ({exc})") from None
        except csv.Error as exc:
            raise error(f"{what} {path}, line {reader.line_num}: not a CSV table ({exc})") from None
    table = table[:n].copy()
    if len(table) < 2:
        raise error(f"{what} {path} has {len(table)} row(s); at least 2 are needed")
    step = np.diff(table[:, 0])
    dec = np.nonzero((step < 0) | ((step == 0) & (np.r_[True, step[:-1] == 0] if jumps
                                                  else True)))[0]
    if dec.size:
        k = int(dec[0])
        raise error(f"{what} {path}: time is not strictly increasing at line {line_of[k + 1]} "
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


# -- output folders: replaced only when they hold nothing but what parallel_dyn wrote ------

#: The manifest written into every output folder: the files parallel_dyn wrote there
#: (relative path -> size and SHA-256). A folder is replaced only if it holds exactly those.
MARKER = ".parallel_dyn-output"
#: Prefixes of the hidden folders beside an output: the one being built, the one replaced.
STAGE_TAG, OLD_TAG = "partial", "old"
#: Room the staging folder's name needs beyond the output's own name (see _stage_prefix).
_STAGE_EXTRA = len(".." + STAGE_TAG) + 2 + 10 + 10

_inputs: set[Path] = set()
_active_stages: set[Path] = set()
_active_olds: dict[Path, Path] = {}  # folder holding a replaced output -> its target


def note_input(path: str | Path) -> None:
    """Record a file or folder this process reads: no output folder that contains it is
    replaced (an input is never deleted). Readers of parallel_dyn call this; the command
    line also records every path named on it before any work."""
    try:
        _inputs.add(Path(path).expanduser().resolve())
    except (OSError, RuntimeError):
        pass


def active_stages() -> set[Path]:
    """The staging folders of this process being built (removed on a signal)."""
    return set(_active_stages)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _entries(folder: Path) -> list[Path]:
    """Every file, link and folder below ``folder`` (not following links), sorted."""
    out = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        r = Path(root)
        out += [r / d for d in dirs] + [r / f for f in files]
    return sorted(out)


def write_manifest(folder: Path, mutable=()) -> dict:
    """Write the manifest of every file now in ``folder`` (see :data:`MARKER`).

    Args:
        mutable: relative paths of files the tool itself keeps changing after the
            folder is published (a journal appended run by run): recorded as present,
            without size and hash.
    """
    files, dirs = {}, []
    for p in _entries(folder):
        rel = p.relative_to(folder).as_posix()
        if rel == MARKER:
            continue
        if p.is_dir() and not p.is_symlink():
            dirs.append(rel)
        elif rel in set(mutable):
            files[rel] = {"mutable": True}
        else:
            files[rel] = {"size": p.stat().st_size, "sha256": _sha256(p)}
    manifest = {"written_by": f"parallel_dyn {__version__}",
                "note": "this folder is replaced by the next parallel_dyn run that writes here, "
                        "but only while it holds nothing but these files, unchanged",
                "folders": dirs, "files": files}
    (folder / MARKER).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return manifest


def foreign_content(folder: Path) -> str | None:
    """Why an existing non-empty folder may not be replaced, or None when it may.

    It may be replaced when its manifest lists exactly its files and folders, with
    their sizes and SHA-256 unchanged.
    """
    folder = Path(folder)
    entries = [p for p in _entries(folder) if p != folder / MARKER]
    if not (folder / MARKER).is_file():
        first = entries[0].relative_to(folder) if entries else "?"
        return (f"it holds '{first}' and was not written by parallel_dyn (it has no "
                f"{MARKER} manifest)")
    try:
        manifest = json.loads((folder / MARKER).read_text(encoding="utf-8"))
        files, dirs = dict(manifest["files"]), set(manifest["folders"])
    except (OSError, ValueError, KeyError, TypeError):
        return (f"its {MARKER} is not a manifest of this version (an older parallel_dyn, or "
                "edited): it cannot tell which files are yours; remove the folder yourself")
    for p in entries:
        rel = p.relative_to(folder).as_posix()
        if p.is_dir() and not p.is_symlink():
            if rel not in dirs:
                return f"it holds the folder '{rel}', which parallel_dyn did not write there"
            continue
        rec = files.get(rel)
        if rec is None:
            return f"it holds '{rel}', which parallel_dyn did not write there"
        if p.is_symlink():
            return f"'{rel}' was replaced by a link since parallel_dyn wrote it"
        if rec.get("mutable"):
            continue  # a journal the tool appends to
        if p.stat().st_size != rec.get("size") or _sha256(p) != rec.get("sha256"):
            return f"'{rel}' was changed since parallel_dyn wrote it"
    return None


def _stage_prefix(name: str, tag: str) -> str:
    return f".{name}.{tag}.{os.getpid()}."


def _stale_siblings(path: Path) -> list[Path]:
    """Staging and replaced folders beside ``path`` left by runs that no longer exist
    (killed by SIGKILL or a power cut): their names carry the process id."""
    out = []
    if not path.parent.is_dir():
        return out
    for tag in (STAGE_TAG, OLD_TAG):
        prefix = f".{path.name}.{tag}."
        try:
            siblings = [p for p in path.parent.iterdir() if p.name.startswith(prefix)]
        except OSError:
            return out
        for p in siblings:
            pid_text = p.name[len(prefix):].split(".", 1)[0]
            if not pid_text.isdigit():
                continue
            pid = int(pid_text)
            if pid == os.getpid() and p in _active_stages:
                continue
            try:
                os.kill(pid, 0)
                alive = pid != os.getpid()
            except ProcessLookupError:
                alive = False
            except (PermissionError, OSError):
                alive = True
            if not alive and p.is_dir() and not p.is_symlink():
                out.append(p)
    return out


def _check_name(path: Path, OutputError) -> None:
    """Refuse names the file system cannot hold (with the staging folder's suffix)."""
    anchor = path.parent
    while not anchor.exists() and anchor != anchor.parent:
        anchor = anchor.parent
    try:
        name_max = os.pathconf(anchor, "PC_NAME_MAX")
        path_max = os.pathconf(anchor, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    for part in path.parts:
        if len(part.encode()) > name_max:
            raise OutputError(f"output '{path}': the name '{part[:40]}...' has "
                              f"{len(part.encode())} bytes, more than the {name_max} this file "
                              "system allows")
    if len(path.name.encode()) + _STAGE_EXTRA > name_max:
        raise OutputError(f"output '{path}': the name has {len(path.name.encode())} bytes; at most "
                          f"{name_max - _STAGE_EXTRA} are possible here (the folder is built "
                          "beside it under a longer hidden name)")
    if len(str(path).encode()) + _STAGE_EXTRA > path_max:
        raise OutputError(f"output '{path}': the path is longer than this file system allows "
                          f"({path_max} bytes)")


def _check_writable(path: Path, OutputError) -> None:
    """Refuse an output whose nearest existing folder cannot be written (a read-only
    mount, no permission): probe by creating and removing a hidden folder there."""
    anchor = path.parent
    while not anchor.exists() and anchor != anchor.parent:
        anchor = anchor.parent
    if not anchor.is_dir():
        raise OutputError(f"cannot create output folder '{path}': '{anchor}' is not a folder")
    try:
        probe = tempfile.mkdtemp(dir=anchor, prefix=".parallel_dyn-probe.")
        os.rmdir(probe)
    except OSError as exc:
        raise OutputError(f"cannot create output folder '{path}': '{anchor}' is not writable "
                          f"({exc.strerror or exc})") from None


def check_output_directory(path: str | Path, *, inputs=()) -> Path:
    """Validate an output folder before any work.

    It must be absent, empty, or a previous parallel_dyn output that holds nothing but
    the files its manifest lists, unchanged (:func:`foreign_content`); it must not
    contain an input of this run (``inputs``, and every path :func:`note_input`
    recorded); its name must fit the file system; its nearest existing folder must be
    writable (a read-only mount is found here, not after the computation).

    Raises:
        OutputError: naming the problem (the foreign file, the input, the limit) and
        what would be valid.
    """
    path = Path(path).expanduser()
    if str(path) in ("", "."):
        raise OutputError("give an output folder path other than the current folder")
    _check_name(path, OutputError)
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise OutputError(f"output '{path}' exists and is a file or a link; give a folder path")
    try:
        target = path.resolve()
    except (OSError, RuntimeError) as exc:
        raise OutputError(f"output '{path}': {exc}") from None
    for inp in sorted(set(_inputs) | {Path(i).expanduser().resolve() for i in inputs}):
        if inp == target or target in inp.parents:
            raise OutputError(f"output folder '{path}' contains the input '{inp}' of this run; "
                              "it would be replaced: write the output to another folder")
        if inp in target.parents and inp.is_file():
            raise OutputError(f"output '{path}' lies under the input file '{inp}'")
    if path.is_dir() and any(path.iterdir()):
        why = foreign_content(path)
        if why is not None:
            raise OutputError(f"output folder '{path}' is not replaced: {why}; give a new or "
                              "empty folder (a previous output holding only its own files "
                              "is replaced)")
    _check_writable(path, OutputError)
    return path


def clean_stale_stages(path: str | Path) -> int:
    """Remove the staging folders beside the output ``path`` that processes which no
    longer exist left (SIGKILL, power cut); put back an earlier output whose swap was
    interrupted. Returns how many folders were handled."""
    path = Path(path).expanduser()
    stale = _stale_siblings(path)
    for folder in stale:
        if folder.name.startswith(f".{path.name}.{OLD_TAG}."):
            _restore_or_remove_old(folder, path)
        else:
            shutil.rmtree(folder, ignore_errors=True)
    return len(stale)


def _remove(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)
    _active_stages.discard(folder)
    _active_olds.pop(folder, None)


def _restore_or_remove_old(old: Path, target: Path) -> None:
    """A folder holding a replaced output: put the output back if its target is missing
    (the swap was interrupted), else remove it."""
    previous = old / "previous"
    if previous.is_dir() and not os.path.lexists(target):
        try:
            os.replace(previous, target)
        except OSError:
            return  # keep it: better a hidden copy than none
    _remove(old)


def remove_active_stages() -> None:
    """Remove this process's staging folders (called on SIGTERM/SIGINT before exiting);
    an output being swapped is put back."""
    for old, target in list(_active_olds.items()):
        _restore_or_remove_old(old, target)
    for stage in list(_active_stages):
        _remove(stage)


@contextmanager
def output_directory(path: str | Path, *, inputs=(), mutable=()) -> Iterator[Path]:
    """Build an output folder in a staging folder; publish it only on success.

    The target is checked first (:func:`check_output_directory`), and staging folders
    that killed runs left beside it are removed. Yields the staging folder; on success
    a manifest of its files is written into it (``mutable``: files the tool keeps
    appending to afterwards, see :func:`write_manifest`) and it replaces ``path`` as a whole
    (files of an earlier run do not survive beside the new ones; the target is checked
    again just before, so a file added meanwhile is not lost); on any exception
    nothing is left behind and an earlier output stays as it was.
    """
    path = check_output_directory(path, inputs=inputs)
    if clean_stale_stages(path):  # an output put back by the cleanup is checked again
        check_output_directory(path, inputs=inputs)
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=path.parent, prefix=_stage_prefix(path.name, STAGE_TAG)))
    _active_stages.add(stage)
    old = None
    try:
        yield stage
        write_manifest(stage, mutable)
        os.chmod(stage, 0o777 & ~_umask())
        check_output_directory(path, inputs=inputs)  # nothing foreign arrived meanwhile
        if path.exists():
            old = Path(tempfile.mkdtemp(dir=path.parent, prefix=_stage_prefix(path.name, OLD_TAG)))
            _active_olds[old] = path
            os.replace(path, old / "previous")
        try:
            os.replace(stage, path)
        except BaseException:
            if old is not None:  # put the earlier output back
                os.replace(old / "previous", path)
            raise
    finally:
        _remove(stage)
        if old is not None:
            _remove(old)
