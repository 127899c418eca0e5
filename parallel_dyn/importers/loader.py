"""The one loader: any robot source -> a validated :class:`ParallelRobot`.

:func:`load_robot` is what every command of the CLI, the studies, the examples and
the tests use. A source is, in this order:

1. an existing file: an MJCF model (``.xml``); an SDF file (``.sdf``) named by a
   robot folder of the catalog or by a robot.yaml beside it (SDF names no actuators);
   (the endings of the importer registry); a ``robot.yaml`` (its folder is loaded). A bare URDF (``.urdf``) is refused with
   what to add (:func:`~parallel_dyn.importers.search_path.missing_description`);
2. an existing folder with a robot.yaml, read by the reader of its format
   (:mod:`~parallel_dyn.importers.registry`, one entry per format): schema 1
   (:mod:`~parallel_dyn.importers.native`), Gepetto Extended URDF
   (:mod:`~parallel_dyn.importers.gepetto`), a yaml that names an SDF file
   (``sdf:``, :mod:`~parallel_dyn.importers.sdf`) or an MJCF file (``mjcf:``,
   :mod:`~parallel_dyn.importers.mjcf`). A folder without robot.yaml is refused
   with what to add;
3. a name: a robot folder of the search path (``3rrr``, ``cassie``, or one of
   ``$PARALLEL_DYN_ROBOTS``), or a catalog name (``gepetto/talos_like``).

Every reader but schema 1 goes through the same reduction step
(:mod:`parallel_dyn.importers.reduction`).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from ..errors import ParallelDynError, RobotDescriptionError, UnknownNameError
from ..model.robot import ParallelRobot
from . import native
from .catalog import (GEPETTO_LICENSE, GEPETTO_PREFIX, GEPETTO_SOURCE, CatalogEntry, entries,
                      find_entry, thirdparty_dir, thirdparty_hint)
from .registry import importer_for_suffix, importer_of, robot_yaml_format
from .search_path import find_robot_folder, missing_description
from .sdf import load_sdf, read_sdf, sdf_source
from ..validation import require_path

#: What a source can be, for the messages.
SOURCES = ("a catalog name (parallel-dyn list), a robot folder (robot.yaml), an MJCF .xml "
           "or an SDF .sdf file")


def load_folder(folder: str | Path) -> ParallelRobot:
    """Load a robot folder by the reader of its robot.yaml's format (module docstring).

    Raises:
        RobotDescriptionError: no robot.yaml (the message says what to add), or every
        problem of the description.
    """
    folder, spec = native.read_description(folder)
    return importer_of(spec).load_folder(folder, spec)


def load_sdf_file(path: Path) -> ParallelRobot:
    """An SDF file with the robot.yaml that names it: beside it, or a catalog folder's."""
    sdf, problems = read_sdf(path)
    if not sdf:  # not an SDF file at all (random bytes, another format): say so first
        raise RobotDescriptionError(str(path), problems)
    beside = path.parent / "robot.yaml"
    candidates = [path.parent] if beside.is_file() else []
    candidates += [e.folder for e in entries() if e.kind == "sdf"]
    for folder in candidates:
        try:
            spec = native.read_yaml(folder / "robot.yaml")
        except ParallelDynError:
            continue
        src = sdf_source(spec, folder) if robot_yaml_format(spec) == "sdf" else None
        if src is not None and src.resolve() == path.resolve():
            return load_sdf(path, spec, folder=folder)
    raise RobotDescriptionError(str(path), [
        "an SDF file names no actuated joints: make a robot folder whose robot.yaml names "
        "the file (sdf: FILE) and its actuation ({set: [joints]}), as robots/cassie/robot.yaml "
        "does; see docs/robot-library.md"])


def load_file(path: str | Path) -> ParallelRobot:
    """Load a robot from a file: ``.xml`` (MJCF), ``.sdf``, ``robot.yaml`` (its folder).

    Raises:
        RobotDescriptionError: a bare URDF or another kind of file (what to give
        instead), or every problem of the description.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    importer = importer_for_suffix(suffix)
    if importer is not None:
        return importer.load_file(path)
    if suffix in (".yaml", ".yml"):
        return load_folder(path.parent)
    if suffix == ".urdf":
        raise missing_description(path)
    raise RobotDescriptionError(str(path), [f"'{path.name}' is not a robot description: give "
                                            f"{SOURCES}"])


def load_entry(name: str | CatalogEntry) -> ParallelRobot:
    """Load a catalog robot by name or entry (see :func:`~parallel_dyn.importers.catalog.entries`).

    The example-parallel-robots models are named ``gepetto/<folder>`` and get the
    source and license of that collection unless their robot.yaml says otherwise.
    """
    e = find_entry(name) if isinstance(name, str) else name
    robot = load_folder(e.folder)
    if e.name.startswith(GEPETTO_PREFIX):
        robot = dataclasses.replace(robot, name=e.name, meta={
            **robot.meta, "source": robot.meta.get("source") or GEPETTO_SOURCE,
            "license": robot.meta.get("license") or GEPETTO_LICENSE})
    return robot


def load_robot(source: str | Path) -> ParallelRobot:
    """Load a robot from any source: a catalog name, a folder, an MJCF or SDF file.

    Args:
        source: see the module docstring for what is accepted and in which order
            (an existing path wins over a catalog name).
    Returns:
        the validated robot, its working modes assembled.
    Raises:
        UnknownNameError: neither a path nor a catalog name (the valid names are listed).
        RobotDescriptionError: every problem of the description (a folder without
            robot.yaml, or a bare URDF, is told what to add).
        AssemblyError: the loops cannot be closed from the description's guess.
    """
    path = require_path("robot", source)  # None, bytes, numbers: InvalidArgumentError
    name = str(source)
    if path.is_file():
        return load_file(path)
    if path.is_dir():
        return load_folder(path)
    folder = find_robot_folder(name)
    if folder is not None:
        return load_folder(folder)
    known = entries()
    for e in known:
        if e.name == name:
            return load_entry(e)
    missing = f" ({thirdparty_hint()})" if name.startswith(GEPETTO_PREFIX) and \
        thirdparty_dir() is None else ""
    raise UnknownNameError("robot", name, [e.name for e in known],
                           where="the catalog (parallel-dyn list); or give a robot folder, "
                                 f"an MJCF .xml or an SDF .sdf file{missing}")


def catalog_summaries() -> list[dict]:
    """One summary per catalog entry: name, dof, loops, rows, actuation sets, sizes, source.

    An entry that fails to load has the keys name, kind, path and error.
    """
    out = []
    for e in entries():
        try:
            s = load_entry(e).summary()
        except ParallelDynError as exc:
            out.append({"name": e.name, "kind": e.kind, "path": str(e.path), "error": str(exc)})
            continue
        s["name"] = e.name
        s["kind"] = e.kind
        s["path"] = str(e.path)
        out.append(s)
    return out
