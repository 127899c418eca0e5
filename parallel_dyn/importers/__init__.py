"""importers: robot descriptions in, validated :class:`~parallel_dyn.model.robot.ParallelRobot` out.

Owns the readers of every format and the one loader that picks among them
(:func:`load_robot`: a catalog name, a robot folder, an MJCF or SDF file):

- ``search_path``: where robot folders are found (built-in + ``$PARALLEL_DYN_ROBOTS``);
- ``native``: our own format, robot.urdf + robot.yaml schema 1; ``urdf_check``;
- ``gepetto``, ``mjcf``, ``sdf``: readers of third-party formats into one shared step,
  ``reduction`` (with ``cuts``, ``surgery`` and ``default_task``): assembly of the
  declared cuts, independent closure rows, idle motions removed, the default task;
- ``registry``: one entry per format (robot.yaml key, reader, file endings, catalog
  kind and order), which the loader and the catalog ask;
- ``catalog``: the registry of named robots (no loading); ``loader``: the one loader.

May import the foundations (errors, fileio), the model and kinematics, nothing above
(dynamics, simulation, studies, viewer, cli). The smoke checks run on every catalog
robot live in :mod:`parallel_dyn.studies.checks`.
"""
from __future__ import annotations

#: Names this package gives lazily (importing a reader module does not load every format).
_LOADER = ("catalog_summaries", "load_entry", "load_folder", "load_robot")
_CATALOG = ("entries", "find_entry")

__all__ = sorted(_LOADER + _CATALOG)


def __getattr__(name: str):
    if name in _LOADER:
        from . import loader  # deferred: lazy names (see _LOADER)
        return getattr(loader, name)
    if name in _CATALOG:
        from . import catalog  # deferred: lazy names (see _LOADER)
        return getattr(catalog, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
