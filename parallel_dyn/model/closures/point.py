"""``point``: the two frames' origins coincide (a spherical joint at the cut), 3 rows."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import LoopClosure
from .equalities import Connect

_SELECTOR = np.hstack([np.eye(3), np.zeros((3, 3))])
_SELECTOR.setflags(write=False)


@dataclass
class PointClosure(LoopClosure):
    """Rows ``phi = p_a - p_b`` [m] (world axes); ``K = J_a,lin - J_b,lin``.

    The wrench map is the force alone (a spherical joint transmits no moment).
    """

    type_name = "point"
    ROWS = 3
    as_point = True
    linear_residual = True

    @property
    def selector(self) -> np.ndarray:
        return _SELECTOR

    def compiled_form(self):
        """kPoint (src/closures.hpp): no data."""
        return 1, None, 0, None

    def mujoco_equalities(self, *, lever: float) -> list:
        return [Connect()]
