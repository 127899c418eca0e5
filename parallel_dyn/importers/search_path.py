"""Where robot folders are found, and what to say when a folder is not a robot.

The robot search path is the built-in ``robots/`` folder followed by the folders of
``$PARALLEL_DYN_ROBOTS`` (``os.pathsep``-separated: ``:`` on Linux and macOS, ``;`` on
Windows), in that order. The environment *adds* folders to the built-in robots; it
never hides them. A name found in several folders is the first one's (a built-in
name cannot be shadowed: give the other folder's path instead).

A robot folder holds a ``robot.yaml`` (docs/robot-format.md). A folder without one, or
a bare URDF file, is refused with :func:`missing_description`, which says what to add.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import RobotDescriptionError

#: Environment variable adding folders of robot folders to the built-in ones.
ROBOTS_ENV = "PARALLEL_DYN_ROBOTS"
#: The page that describes a robot folder (robot.urdf + robot.yaml).
FORMAT_DOC = "docs/robot-format.md"


def robots_dir() -> Path:
    """The folder of built-in robots (``robots/`` beside the package, or installed)."""
    package = Path(__file__).resolve().parents[1]  # parallel_dyn/
    for cand in (package.parent / "robots", package / "robots"):
        if cand.is_dir():
            return cand
    return package.parent / "robots"


#: Entries of $PARALLEL_DYN_ROBOTS already warned about (one warning per entry and process;
#: the command line asks first, outside any filter, so that the warning is seen).
_warned: set[str] = set()


def robot_search_path() -> list[Path]:
    """The built-in robots folder, then each folder of ``$PARALLEL_DYN_ROBOTS``.

    An entry that is not an existing folder (a typo, an unmounted disk) is left out
    with a :class:`~parallel_dyn.errors.ParallelDynWarning` naming it (once per entry and
    process), never silently.
    """
    extra = os.environ.get(ROBOTS_ENV, "")
    out = [robots_dir()]
    for part in extra.split(os.pathsep):
        if part.strip():
            p = Path(part.strip()).expanduser()
            if not p.is_dir():
                if part in _warned:
                    continue
                _warned.add(part)
                import warnings

                from ..errors import ParallelDynWarning
                what = "does not exist" if not p.exists() else "is not a folder"
                warnings.warn(f"${ROBOTS_ENV} names '{part.strip()}', which {what}: its "
                              "robots are not found (the other folders are searched)",
                              ParallelDynWarning, stacklevel=2)
                continue
            if p not in out:
                out.append(p)
    return out


def robot_folders() -> dict[str, Path]:
    """Every robot folder of the search path by name (first occurrence wins), sorted."""
    found: dict[str, Path] = {}
    for d in robot_search_path():
        if not d.is_dir():
            continue
        for p in sorted(d.iterdir()):
            if p.name not in found and (p / "robot.yaml").is_file():
                found[p.name] = p
    return dict(sorted(found.items()))


def builtin_robots() -> list[str]:
    """Names of the robots of the search path (built-in and ``$PARALLEL_DYN_ROBOTS``)."""
    return list(robot_folders())


def find_robot_folder(name: str) -> Path | None:
    """The folder of a robot name on the search path, or None."""
    if not name or "/" in name or "\\" in name or name in (".", ".."):
        return None
    for d in robot_search_path():
        cand = d / name
        if (cand / "robot.yaml").is_file():
            return cand
    return None


def missing_description(path: Path) -> RobotDescriptionError:
    """The error for a folder without robot.yaml, or a bare URDF file: what to add.

    Args:
        path: the folder, or the URDF file, that was given.
    """
    path = Path(path)
    what = ("robot.yaml beside it declaring its loops (loops: [{name, frame_a, frame_b, "
            "type}]), actuated joints (actuation: {set: [joints]}) and task "
            "(end_effector: {frame, coordinates})")
    if path.is_file():
        msg = (f"{path.name} is a bare URDF, an open tree without its loops: put it in a "
               f"folder as robot.urdf with a {what}, then give the folder; see {FORMAT_DOC}")
    else:
        urdfs = sorted(p.name for p in path.glob("*.urdf")) if path.is_dir() else []
        has = f" (it holds {', '.join(urdfs)})" if urdfs else ""
        msg = (f"the folder has no robot.yaml{has}: a robot folder is robot.urdf (the open "
               f"tree) plus a {what}; see {FORMAT_DOC}")
    return RobotDescriptionError(str(path), [msg])
