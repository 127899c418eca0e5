"""What a trajectory builder may ask about the robot it builds for.

Builders live below the kinematics layer, so they do not see a robot: they get a
:class:`BuildContext`, which the layer that knows the robot implements
(:class:`parallel_dyn.kinematics.motions.RobotContext`), and a test can fake.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..errors import TrajectoryError

#: Base names of translation and rotation task coordinates.
TRANSLATIONS = ("x", "y", "z")
ROTATIONS = ("rx", "ry", "rz")


def coordinate_parts(name: str) -> tuple[str, str]:
    """(frame prefix, base name) of a task coordinate: 'x' -> ('', 'x'),
    'left-foot.rz' -> ('left-foot', 'rz')."""
    prefix, _, base = name.rpartition(".")
    return prefix, base


def is_rotation(name: str) -> bool:
    """Whether a task coordinate is a rotation component [rad] (else a position [m])."""
    return coordinate_parts(name)[1] in ROTATIONS


@dataclass(frozen=True)
class Reach:
    """How far each coordinate can move from the start point, the others held.

    Attributes:
        coordinates: names, shape (k,); home: start values, shape (k,) [m or rad];
        minus, plus: reachable distance below and above home, shape (k,) [m or rad]
            (capped at ``cap``; a lower bound: the sweep stops at the first failure);
        cap: the largest distance the sweep tried, shape (k,);
        bounding_size: largest extent of the assembled tree at home [m];
        method: how the figures were found (one line).
    """

    coordinates: tuple[str, ...]
    home: np.ndarray
    minus: np.ndarray
    plus: np.ndarray
    cap: np.ndarray
    bounding_size: float
    method: str = ""

    def of(self, name: str) -> float:
        """The symmetric reach of one coordinate: min(minus, plus) [m or rad]."""
        if name not in self.coordinates:
            raise TrajectoryError(f"no reach for '{name}'; coordinates: {list(self.coordinates)}")
        i = self.coordinates.index(name)
        return float(min(self.minus[i], self.plus[i]))

    def as_dict(self) -> dict:
        """JSON-ready: per coordinate its home value, minus, plus and cap."""
        return {"bounding_size_m": self.bounding_size, "method": self.method,
                "coordinates": {c: {"home": float(h), "minus": float(m), "plus": float(p),
                                    "cap": float(cp)}
                                for c, h, m, p, cp in zip(self.coordinates, self.home, self.minus,
                                                          self.plus, self.cap)}}


class BuildContext(Protocol):
    """The robot-side services a builder uses.

    Attributes:
        coordinates: the robot's task coordinate names, shape (n_task,);
        home: task values of the working mode's assembled configuration, shape (n_task,);
        joints: actuated joints a joint-space motion drives (a non-redundant set);
        home_joints: their positions at home [rad or m], shape (len(joints),).
    """

    coordinates: tuple[str, ...]
    home: np.ndarray
    joints: tuple[str, ...]
    home_joints: np.ndarray

    def reach(self) -> Reach:
        """Task-space reach around home (may be expensive: computed once)."""

    def joint_reach(self) -> Reach:
        """Reach of each actuated joint of ``joints`` around home."""

    def joint_motion(self, t: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray):
        """The whole robot's motion when ``joints`` follow (q, v, a), shapes (n, k):
        a :class:`~parallel_dyn.kinematics.solvers.KinematicTrajectory`."""
