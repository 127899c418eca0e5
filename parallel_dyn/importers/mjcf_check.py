"""MJCF validation by MuJoCo's own compiler, before Pinocchio reads the file.

MuJoCo rejects what Pinocchio's MJCF parser would misread or crash on (a repeated
name, a missing mesh, a zero quaternion, an actuator on an unknown joint, a weld of a
body to itself) with a ValueError that names the element and the line of the
user's file; :func:`mjcf_problems` turns it into one problem line. The compiled
model's masses, inertias and positions are then checked against the plausible
magnitudes of :data:`parallel_dyn.validation.BOUNDS` (a mass of 1e300 makes every
later solve meaningless).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..validation import BOUNDS
from ..fileio import note_input
from ..resources import check_file_size


def check_mjcf_size(path: str | Path) -> None:
    """ResourceLimitError when the MJCF file is larger than the ``file_mb`` limit."""
    note_input(path)
    check_file_size(path, "MJCF file")


def mjcf_problems(path: str | Path) -> list[str]:
    """Every problem MuJoCo's compiler and the magnitude bounds find in an MJCF file.

    Returns an empty list when mujoco is not installed (the optional dependency).
    """
    path = Path(path)
    try:
        import mujoco  # deferred: optional (the 'mujoco' extra), slow to import
    except ImportError:
        return []
    warned: list[str] = []
    previous = mujoco.get_mju_user_warning()
    # MuJoCo's compile warnings would go to stderr and to MUJOCO_LOG.TXT in the user's
    # current folder: collected here instead (the checks below report the cause)
    mujoco.set_mju_user_warning(warned.append)
    try:
        mj = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo's compile errors, with element and line
        text = " ".join(str(exc).replace("XML Error:", "").split())
        return [f"MuJoCo cannot compile the model: {text}"]
    finally:
        mujoco.set_mju_user_warning(previous)
    problems = []
    for b in range(1, mj.nbody):
        name = mj.body(b).name or f"body {b}"
        checks = (("mass", mj.body_mass[b], "mass", "kg"),
                  ("inertia", mj.body_inertia[b], "inertia", "kg*m^2"),
                  ("position", mj.body_pos[b], "length", "m"),
                  ("centre of mass", mj.body_ipos[b], "length", "m"))
        for what, value, kind, unit in checks:
            v = np.abs(np.asarray(value, float))
            if not np.all(np.isfinite(v)) or v.max(initial=0.0) > BOUNDS[kind]:
                problems.append(f"body '{name}': its compiled {what} {np.asarray(value).tolist()} "
                                f"{unit} is not finite or beyond the plausible magnitude "
                                f"{BOUNDS[kind]:.0e} {unit}; check the units")
    return problems
