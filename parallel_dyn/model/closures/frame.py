"""``frame``: the two frames coincide (a weld), 6 rows."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import FrameBatch, log3_batch
from .base import LoopClosure
from .equalities import Weld

_SELECTOR = np.eye(6)
_SELECTOR.setflags(write=False)


@dataclass
class FrameClosure(LoopClosure):
    """Rows ``[p_a - p_b; log3(R_a R_b^T)]`` [m, rad].

    ``K = J_a - J_b``: its rotation rows ``w_a - w_b`` are the derivative of the
    log3 rows on the manifold R_a = R_b (elsewhere the Newton Jacobian, exact at
    the solution).
    """

    type_name = "frame"
    ROWS = 6
    needs_rotations = True

    @property
    def selector(self) -> np.ndarray:
        return _SELECTOR

    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        dp = fb.col("p", self.frame_a_id) - fb.col("p", self.frame_b_id)
        Ra, Rb = fb.col("R", self.frame_a_id), fb.col("R", self.frame_b_id)
        return np.concatenate([dp, log3_batch(Ra @ np.swapaxes(Rb, 1, 2))], axis=1)

    def geometry_problems(self, model, data, where: str) -> list[str]:
        """Where the origins meet, the two frames parallel: a weld holds them equal."""
        if not self._frames_meet(data):
            return []
        return self._rotation_problem(self._relative_angle(data), 0.0,
                                      "its two frames are turned", where,
                                      "a weld holds the two frames equal; draw them parallel")

    def mujoco_equalities(self, *, lever: float) -> list:
        return [Weld()]

    def compiled_form(self):
        """kFrame (src/closures.hpp): no data."""
        return 3, None, 0, None
