"""``revolute``: a revolute joint at the cut, about the z axes of both frames, 5 rows."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .axes import PointAndAxesClosure

_Z = np.array([0.0, 0.0, 1.0])
_XY = np.eye(3)[:, :2]


@dataclass
class RevoluteClosure(PointAndAxesClosure):
    """Rows ``[p_a - p_b; z_a . x_b; z_a . y_b]`` [m, -]: the origins coincide and frame
    A's z axis stays along frame B's z axis (the joint axis); the rotation about it is free.
    """

    type_name = "revolute"
    ROWS = 5

    def __post_init__(self) -> None:
        super().__post_init__()
        self._u, self._W = _Z, _XY

    def compiled_form(self):
        """kRevolute (src/closures.hpp): the z axes, no data."""
        return 2, None, 0, None
