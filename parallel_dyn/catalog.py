"""The robot catalog: every built-in robot with its metadata."""
from __future__ import annotations

from .description import builtin_robots, load_robot
from .errors import ParallelDynError


def catalog() -> list[dict]:
    """One entry per built-in robot: name, dof, loops, rows, actuation sets, source."""
    out = []
    for name in builtin_robots():
        try:
            s = load_robot(name).summary()
            s["name"] = name
            out.append(s)
        except ParallelDynError as exc:
            out.append({"name": name, "error": str(exc)})
    return out
