"""The robot formats the one loader reads: one entry per importer.

An entry says how a robot.yaml tells its format (``yaml_key``), which reader builds a
robot folder of that format, which file endings are read directly, how the catalog
lists such a folder (its kind, its place in the listing, the path shown) — everything
:mod:`.loader`, :mod:`.native` and :mod:`.catalog` ask. To add an importer: write the
reader (a module of this package that turns the file into a Pinocchio tree and cuts,
then calls :func:`~parallel_dyn.importers.reduction.build_reduced_robot`) and add its
entry below with :func:`register_importer`.

Readers are named ``"module:function"`` (imported when first used, so that listing
the catalog or reading one format does not import every reader) or given as callables.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import UnknownNameError

#: A reader: a callable, or "parallel_dyn.importers.<module>:<function>".
Reader = Callable | str


@dataclass(frozen=True)
class Importer:
    """One robot format.

    Attributes:
        name: the format's name (:func:`robot_yaml_format`'s answer);
        yaml_key: the robot.yaml key that tells the format (None: the format of a
            robot.yaml with none of the other keys, our schema 1);
        read_folder: ``(folder: Path, spec: dict) -> ParallelRobot``, the folder with its
            parsed robot.yaml;
        suffixes: file endings (lower case, with the dot) read directly by ``read_file``;
        read_file: ``(path: Path) -> ParallelRobot``;
        catalog_kind: its kind in ``parallel-dyn list`` (default: ``name``);
        catalog_order: its place in the listing (smaller first; the search-path folders
            are sorted by it, names in order within a kind);
        catalog_path: ``(spec, folder) -> Path | None``: the path the listing shows
            (default: the folder); None leaves the folder out (its file is not found).
    """

    name: str
    yaml_key: str | None
    read_folder: Reader
    catalog_order: int
    suffixes: tuple[str, ...] = ()
    read_file: Reader | None = None
    catalog_kind: str = ""
    catalog_path: Reader | None = None

    @property
    def kind(self) -> str:
        """The catalog kind."""
        return self.catalog_kind or self.name

    def load_folder(self, folder: Path, spec: dict):
        """The robot of a folder of this format and its parsed robot.yaml."""
        return _resolve(self.read_folder)(folder, spec)

    def load_file(self, path: Path):
        """The robot of a file with one of :attr:`suffixes`."""
        return _resolve(self.read_file)(path)

    def listed_path(self, spec: dict, folder: Path) -> Path | None:
        """The path the catalog shows for a folder of this format (None: left out)."""
        return folder if self.catalog_path is None else _resolve(self.catalog_path)(spec, folder)


def _resolve(reader: Reader) -> Callable:
    if callable(reader):
        return reader
    module, _, name = reader.partition(":")
    return getattr(importlib.import_module(module), name)


#: Every importer by format name, in registration order.
IMPORTERS: dict[str, Importer] = {}


def register_importer(importer: Importer) -> Importer:
    """Add (or replace) an importer; returns it."""
    IMPORTERS[importer.name] = importer
    return importer


def robot_yaml_format(spec: dict) -> str:
    """The format of a parsed robot.yaml: the first importer whose ``yaml_key`` it has,
    else the one without a key ('native', schema 1)."""
    default = "native"
    for imp in IMPORTERS.values():
        if imp.yaml_key is None:
            default = imp.name
        elif imp.yaml_key in spec:
            return imp.name
    return default


def importer_of(spec: dict) -> Importer:
    """The importer of a parsed robot.yaml."""
    return IMPORTERS[robot_yaml_format(spec)]


def importer_for_suffix(suffix: str) -> Importer | None:
    """The importer that reads files ending in ``suffix`` (case-insensitive), or None."""
    suffix = suffix.lower()
    for imp in IMPORTERS.values():
        if suffix in imp.suffixes:
            return imp
    return None


def file_suffixes() -> tuple[str, ...]:
    """Every file ending an importer reads directly."""
    return tuple(s for imp in IMPORTERS.values() for s in imp.suffixes)


def catalog_rank(kind: str) -> int:
    """The listing position of a catalog kind (:attr:`Importer.catalog_order`)."""
    for imp in IMPORTERS.values():
        if imp.kind == kind:
            return imp.catalog_order
    raise UnknownNameError("catalog kind", kind, [i.kind for i in IMPORTERS.values()])


# The keyed formats are asked in this order (a robot.yaml with several of the keys is
# of the first); the listing follows catalog_order: builtin, mjcf, sdf, gepetto.
_PKG = "parallel_dyn.importers"
register_importer(Importer("native", None, f"{_PKG}.native:load_native", 0,
                           catalog_kind="builtin"))
register_importer(Importer("gepetto", "closed_loop", f"{_PKG}.gepetto:load_gepetto", 30))
register_importer(Importer("sdf", "sdf", f"{_PKG}.sdf:load_sdf_folder", 20,
                           suffixes=(".sdf",), read_file=f"{_PKG}.loader:load_sdf_file",
                           catalog_path=f"{_PKG}.sdf:sdf_source"))
register_importer(Importer("mjcf", "mjcf", f"{_PKG}.mjcf:load_mjcf_folder", 10,
                           suffixes=(".xml",), read_file=f"{_PKG}.mjcf:load_mjcf"))
