"""The output guard of a command that writes ONE file (an MJCF export, an HTML view).

The rule is the output folders' (:mod:`parallel_dyn.fileio`) applied to a file, and
checked before any work:

- the path must be a file name in an existing, writable folder (not a folder, not a
  device), with the expected suffix;
- an existing file is replaced only with ``force`` (``--force``);
- an input of the run is never written over, even with ``force``: a file this process
  read or will read (:func:`parallel_dyn.fileio.note_input`, and the ``inputs`` the
  caller knows before loading anything), and any file under an input robot folder (a
  robot folder belongs to its robot as a whole) or under a folder the caller names;
- the file is written atomically (complete or absent); a file that appeared at that
  name during the work is not replaced unless ``force`` was given.
"""
from __future__ import annotations

import os
import uuid
from collections.abc import Mapping
from pathlib import Path

from .errors import OutputError
from .fileio import _inputs, atomic_write_text

def _same_file(a: Path, b: Path) -> bool:
    try:
        sa, sb = a.stat(), b.stat()
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def input_role(path: str | Path, inputs: Mapping[Path, str] | None = None) -> str | None:
    """Why ``path`` is an input of this run (see the module docstring), or None."""
    path = Path(path).expanduser()
    try:
        target = path.resolve()
    except (OSError, RuntimeError):
        return None
    given = [(Path(p).expanduser().resolve(), role) for p, role in (inputs or {}).items()]
    noted = [(inp, None) for inp in sorted(_inputs)]
    for inp, role in given + noted:  # the same file first (the caller's roles first)
        if inp == target or _same_file(path, inp):
            return role or f"the input '{inp}' of this run"
    # a folder the caller names, or a robot folder this process read (it belongs to its
    # robot as a whole), protects what lies under it; any other folder a reader was given
    # (a CSV path that was a folder) does not
    for inp, role in given + [(i, r) for i, r in noted if (i / "robot.yaml").is_file()]:
        if inp.is_dir() and inp in target.parents:
            return role or f"a file of the input robot folder '{inp}' of this run"
    return None


def check_output_file(path: str | Path, *, force: bool = False,
                      inputs: Mapping[Path, str] | None = None, what: str = "the output",
                      suffix: str | None = None, error=OutputError) -> Path:
    """Validate the target of a one-file output before any work (module docstring).

    Args:
        path: the file to write; force: replace an existing file (never an input);
        inputs: {path: role} of inputs known to the caller (besides those noted);
        what: the output in messages ('the MJCF export'); suffix: the required suffix
        ('.xml'), any when None; error: the exception class raised.
    Returns:
        the path (``~`` expanded).
    Raises:
        error: naming the file, the problem and what to give instead.
    """
    path = Path(path).expanduser()
    if suffix is not None and path.suffix.lower() != suffix:
        raise error(f"cannot write {what} to {path}: the file name must end in {suffix}")
    if path.is_dir():
        raise error(f"cannot write {what} to {path}: it is a folder; give a file path, e.g. "
                    f"{path / ('out' + (suffix or '.txt'))}")
    if path.exists() and not path.is_file():
        raise error(f"cannot write {what} to {path}: it is not a regular file")
    folder = path.parent
    if not folder.is_dir():
        raise error(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise error(f"cannot write {path}: folder {folder} is not writable")
    role = input_role(path, inputs)
    if role is not None:
        raise error(f"cannot write {what} to {path}: it is {role}; an input is never written "
                    "over, even with --force; give another file name")
    if path.is_file() and not force:
        raise error(exists_message(path, what))
    return path


def exists_message(path: Path, what: str) -> str:
    return (f"cannot write {what} to {path}: the file exists; give --force to replace it "
            "(force=True from Python), or another file name")


def write_output_file(path: str | Path, text: str, *, force: bool = False,
                      inputs: Mapping[Path, str] | None = None, what: str = "the output",
                      suffix: str | None = None, error=OutputError) -> Path:
    """Check the target again (:func:`check_output_file`: inputs read meanwhile are
    known now) and write ``text`` atomically. Without ``force`` the name is taken in one
    step (a hard link of the finished file), so a file that appeared meanwhile stays."""
    path = check_output_file(path, force=force, inputs=inputs, what=what, suffix=suffix,
                             error=error)
    if force:
        atomic_write_text(path, text)
        return path
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    atomic_write_text(tmp, text)
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise error(exists_message(path, what)) from None
    except OSError:  # a file system without hard links: a last check, then a rename
        if os.path.lexists(path):
            raise error(exists_message(path, what)) from None
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
