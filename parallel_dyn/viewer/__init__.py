"""Meshcat views of any robot of the library: live in a browser, or one HTML file.

What this package owns, one concept per module, in the order they build on each other:

- :mod:`~parallel_dyn.viewer.motion`: :class:`ViewerMotion` (a joint motion, with its
  torques and joint forces) and :func:`load_motion`, which reads one from a results
  folder through :func:`parallel_dyn.fileio.read_time_table`;
- :mod:`~parallel_dyn.viewer.colors`, :mod:`~parallel_dyn.viewer.transforms`: colours,
  4x4 transforms;
- :mod:`~parallel_dyn.viewer.geometry`: chains and trunk, chain colours, the visual
  model drawn (the description's meshes, or primitives from the kinematics);
- :mod:`~parallel_dyn.viewer.arrows`, :mod:`~parallel_dyn.viewer.legend`: force and
  torque arrows (one scale per kind for a motion, their poses) and the legend;
- :mod:`~parallel_dyn.viewer.options`: geometry styles, playback defaults and checks;
- :mod:`~parallel_dyn.viewer.scene`: the Meshcat scene (camera, poses, animations);
- :mod:`~parallel_dyn.viewer.pages`: the HTML pages, rendered from the package data
  files ``templates/*.html, *.css, *.js``;
- :mod:`~parallel_dyn.viewer.export`: :func:`export_html`, the self-contained file
  (refuses an existing file without ``force``, never writes over the view's inputs);
- :mod:`~parallel_dyn.viewer.live`: :class:`LiveViewer`, a Meshcat server in a child
  process that never outlives this one (``server_boot.py`` is its entry script).

What it may import: the layers below it (studies, report, dynamics, kinematics,
trajectories, model, fileio, errors) and Meshcat, Pinocchio; nothing below imports
it, only the CLI (``parallel-dyn view``) does. Importing the package or any of its
modules never imports meshcat or pinocchio.visualize (they load when a scene is
built): the names below are loaded on first use.

Units: SI everywhere (positions [m], times [s], forces [N], torques [N*m]); arrow
scales in [m/N] (straight arrows) and [deg/(N*m)] (curved torque arrows).
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "ViewerMotion": "motion", "load_motion": "motion", "read_joints_csv": "motion",
    "GEOMETRY_STYLES": "options", "chains": "geometry", "visual_model": "geometry",
    "ArrowScale": "arrows", "Legend": "legend",
    "DEFAULT_SPEED": "options", "DEFAULT_MAX_FRAMES": "options",
    "export_html": "export", "scene_html": "export", "check_html_path": "export",
    "LiveViewer": "live",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
