"""The robot catalog: a registry of every robot parallel_dyn knows by name.

Entries come from two places, listed in this order:

- the robot search path (:mod:`parallel_dyn.importers.search_path`: the built-in
  ``robots/`` folder and the folders of ``$PARALLEL_DYN_ROBOTS``): every folder with a
  robot.yaml. Its kind is the yaml's format (its importer's ``catalog_kind``,
  :mod:`parallel_dyn.importers.registry`): ``builtin`` (schema 1: URDF + robot.yaml),
  ``sdf`` (the yaml names an SDF file: ``robots/cassie``, listed only when the file is
  found, e.g. example-robot-data's ``cassie_v2.sdf`` when that package is installed),
  ``mjcf`` (the yaml names an MJCF file) or ``gepetto``;
- ``gepetto/<folder>``: the Gepetto "Extended URDF" robots of example-parallel-robots,
  when their folder is found (``$PARALLEL_DYN_THIRDPARTY`` when set, else
  ``shared/thirdparty/example-parallel-robots/robots`` beside the repository:
  :func:`thirdparty_dir`); they are used in place, never copied.

This module only lists and finds entries; loading them is
:func:`parallel_dyn.importers.load_robot` (which also builds the per-entry summaries of
``parallel-dyn list``), and the smoke checks every entry passes are in
:mod:`parallel_dyn.studies.checks`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..errors import UnknownNameError
from .registry import catalog_rank, importer_of
from .search_path import robot_folders, robots_dir

#: Prefix of the catalog names of the Gepetto example-parallel-robots models.
GEPETTO_PREFIX = "gepetto/"
GEPETTO_SOURCE = "Gepetto example-parallel-robots"
GEPETTO_LICENSE = "BSD-2-Clause (see the LICENSE beside the robots folder)"
#: Environment variable naming the example-parallel-robots ``robots`` folder.
THIRDPARTY_ENV = "PARALLEL_DYN_THIRDPARTY"


@dataclass(frozen=True)
class CatalogEntry:
    """One robot of the catalog.

    Attributes:
        name: catalog name (``gepetto/<folder>`` for the example-parallel-robots models);
        kind: its importer's catalog kind ('builtin', 'sdf', 'mjcf', 'gepetto', ...);
        path: the robot folder, or for an SDF robot the SDF file;
        folder: the robot folder (with its robot.yaml).
    """

    name: str
    kind: str
    path: Path
    folder: Path


def thirdparty_candidates() -> list[Path]:
    """Where :func:`thirdparty_dir` looks, in order: ``$PARALLEL_DYN_THIRDPARTY`` alone
    when it is set (an explicit choice is not second-guessed), else
    ``../shared/thirdparty/example-parallel-robots/robots`` beside the repository."""
    env = os.environ.get(THIRDPARTY_ENV)
    if env:
        return [Path(env).expanduser()]
    repo = robots_dir().resolve().parent
    return [repo.parent / "shared" / "thirdparty" / "example-parallel-robots" / "robots"]


def thirdparty_dir() -> Path | None:
    """The example-parallel-robots ``robots`` folder, or None when absent."""
    for c in thirdparty_candidates():
        if c.is_dir():
            return c
    return None


def thirdparty_hint() -> str:
    """Why the Gepetto robots are missing and how to provide them (one line)."""
    where = ", ".join(str(c) for c in thirdparty_candidates())
    return (f"example-parallel-robots not found (looked in {where}); set ${THIRDPARTY_ENV} "
            "to its 'robots' folder")


def folder_entry(name: str, folder: Path) -> CatalogEntry | None:
    """The entry of a robot folder of the search path; None for a folder whose importer
    leaves it out (an SDF robot whose file is not found: its package is not installed).

    A robot.yaml that cannot be read is a schema-1 entry (loading it names the problem).
    """
    spec = _peek_yaml(folder / "robot.yaml")
    importer = importer_of({} if spec is None else spec)
    path = folder if spec is None else importer.listed_path(spec, folder)
    return None if path is None else CatalogEntry(name, importer.kind, path, folder)


def _peek_yaml(path: Path) -> dict | None:
    """A robot.yaml parsed with libyaml when available (the listing reads every folder's),
    or None when it cannot be read; loading reads it again with the full messages."""
    try:
        spec = yaml.load(path.read_text(encoding="utf-8"),
                         Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    return spec if isinstance(spec, dict) else None


def entries() -> list[CatalogEntry]:
    """Every catalog entry: search-path folders (schema 1 first), then third party."""
    found = [e for n, f in robot_folders().items() if (e := folder_entry(n, f)) is not None]
    out = sorted(found, key=lambda e: catalog_rank(e.kind))  # stable: names sorted
    tp = thirdparty_dir()
    if tp is not None:
        for d in sorted(tp.iterdir()):
            if (d / "robot.yaml").is_file() and (d / "robot.urdf").is_file():
                out.append(CatalogEntry(GEPETTO_PREFIX + d.name, "gepetto", d, d))
    return out


def find_entry(name: str) -> CatalogEntry:
    """The entry of a catalog name; raises with the valid names."""
    all_entries = entries()
    for e in all_entries:
        if e.name == name:
            return e
    raise UnknownNameError("catalog robot", name, [e.name for e in all_entries])
