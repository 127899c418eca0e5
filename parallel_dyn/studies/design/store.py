"""Incremental results of a study: a JSON-lines file that an interrupted study resumes from.

The study folder holds, while it runs:

- ``study.json``: the normalised study and its fingerprint (what decides the results);
- ``designs.jsonl``: one JSON record per evaluated design, appended (and flushed to
  the system) as each batch of designs comes back, in completion order; put on disk
  (fsync) at the end of each round.

Running the same study into the same folder again reads them back and evaluates only
the designs not recorded yet; a different study there is refused (``restart`` discards
the old results). A line cut short by a killed process is dropped. When every design
is in, the finished folder (the journal, the table, the plots, the robot folders, the
report) is built beside it and swapped in at once (:meth:`FolderStore.publish`). Floats are written
with ``repr`` (exact round trip); values that were not computed are ``null``.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from ...errors import OutputError
from ...fileio import (atomic_write_text, check_output_directory, clean_stale_stages,
                       foreign_content, output_directory, write_manifest)
from ...report.tables import strict_json
from .study import Study

RESULTS = "designs.jsonl"
STATE = "study.json"
#: The files of a study folder that keep changing after its manifest is written.
MUTABLE = (RESULTS, STATE)
STORE_VERSION = 1


def encode(record: dict) -> str:
    """One JSON line (no newline) of a record (non-finite numbers as null)."""
    return json.dumps(strict_json(record), allow_nan=False, separators=(",", ":"))


def round_trip(record: dict) -> dict:
    """The record as it will be read back from the file (so live and resumed runs see
    exactly the same numbers)."""
    return json.loads(encode(record))


class MemoryStore:
    """Records kept in memory only (a study run without an output folder)."""

    folder = None

    def __init__(self):
        self.records: dict[int, dict] = {}

    def add(self, records: list[dict]) -> list[dict]:
        """Keep new records (an id already present is ignored); returns those kept."""
        kept = []
        for rec in records:
            rec = round_trip(rec)
            if rec["id"] not in self.records:
                self.records[rec["id"]] = rec
                kept.append(rec)
        return kept

    def __contains__(self, design_id: int) -> bool:
        return design_id in self.records

    def get(self, design_id: int) -> dict | None:
        return self.records.get(design_id)

    def close(self) -> None:
        """Nothing to close."""

    def sync(self) -> None:
        """Nothing to put on disk."""

    def mark(self, status: str) -> None:
        """Nothing to record."""


class FolderStore(MemoryStore):
    """Records in ``folder/designs.jsonl`` (see the module docstring).

    The folder follows the project's output policy (:mod:`parallel_dyn.fileio`): it
    carries a manifest listing its files (``designs.jsonl`` and ``study.json`` as files
    the tool keeps changing), so that it is resumed here, and replaced by another
    command, only while it holds nothing but its own files; :meth:`publish` writes the
    final outputs beside it and swaps the whole folder at once.

    Raises:
        OutputError: the folder is a file, holds files parallel_dyn did not write, holds
        an input of this run, or holds another study's results (without ``restart``).
    """

    def __init__(self, folder: str | Path, study: Study, *, restart: bool = False):
        super().__init__()
        self.folder = Path(folder).expanduser()
        self.study = study
        state_path = self.folder / STATE
        self._fh = None
        self._unsynced = False
        check_output_directory(self.folder)  # a file, foreign files, an input inside
        clean_stale_stages(self.folder)      # what a killed final publish left beside it
        resume = self.folder.is_dir() and state_path.is_file() and not restart
        if resume:
            try:
                state = json.loads(state_path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise OutputError(f"cannot read {state_path}: {exc}; restart (--restart) to "
                                  "discard the folder's results") from None
            if state.get("fingerprint") != study.fingerprint():
                raise OutputError(
                    f"output folder '{self.folder}' holds the results of another study "
                    f"('{state.get('name')}', or this one with other settings); give another "
                    "folder, or restart (--restart) to discard them")
            self._read()
        elif self.folder.is_dir() and foreign_content(self.folder) is None:
            for child in self.folder.iterdir():  # a previous output, or restart
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        self.folder.mkdir(parents=True, exist_ok=True)
        self.mark("running")
        self._fh = open(self.folder / RESULTS, "a", encoding="utf-8")
        write_manifest(self.folder, MUTABLE)

    def _read(self) -> None:
        path = self.folder / RESULTS
        if not path.is_file():
            return
        data = path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end != len(data):  # a line cut short: drop it
            with open(path, "r+b") as fh:
                fh.truncate(end)
        for line in data[:end].decode("utf-8").splitlines():
            if line.strip():
                rec = json.loads(line)
                self.records.setdefault(rec["id"], rec)

    def add(self, records: list[dict]) -> list[dict]:
        """Append new records and flush them to the system (a killed process loses
        none of them); returns those kept. :meth:`sync` puts them on disk."""
        kept = super().add(records)
        if kept:
            self._fh.write("".join(encode(r) + "\n" for r in kept))
            self._fh.flush()
            self._unsynced = True
        return kept

    def sync(self) -> None:
        """Put the records added since the last call on disk (os.fsync: they survive a
        crash of the system too); once per round of the study, not per batch."""
        if self._unsynced and self._fh is not None and not self._fh.closed:
            os.fsync(self._fh.fileno())
        self._unsynced = False

    def _state(self, status: str) -> str:
        return json.dumps({"version": STORE_VERSION, "name": self.study.name, "status": status,
                           "fingerprint": self.study.fingerprint(),
                           "study": self.study.to_dict()}, indent=2) + "\n"

    def mark(self, status: str) -> None:
        """Write study.json with the run's status ('running' or 'complete')."""
        atomic_write_text(self.folder / STATE, self._state(status))

    def publish(self, write_outputs) -> None:
        """Close the journal, then build the finished folder beside this one (the journal,
        study.json 'complete', and what ``write_outputs(stage)`` writes) and swap it in
        as a whole (:func:`parallel_dyn.fileio.output_directory`): an interruption here
        leaves the folder as it was, resumable."""
        self.close()
        with output_directory(self.folder, mutable=MUTABLE) as stage:
            shutil.copy2(self.folder / RESULTS, stage / RESULTS)
            atomic_write_text(stage / STATE, self._state("complete"))
            write_outputs(stage)

    def close(self) -> None:
        if self._fh is not None and not self._fh.closed:
            self.sync()
            self._fh.close()
