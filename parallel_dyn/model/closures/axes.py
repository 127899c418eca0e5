"""The mathematics shared by ``revolute`` and ``universal``: a point coincidence plus
rows that keep an axis of frame A orthogonal to axes of frame B.

Rows ``phi = [p_a - p_b; (R_a u) . (R_b w_k)]`` for one axis ``u`` (frame A's axes) and
one or two axes ``w_k`` (frame B's axes), [m, -]. With ``u_a = R_a u`` and
``w_k = R_b w_k`` in world axes, the rotation rows' rates are
``(u_a x w_k) . (omega_a - omega_b)``, so ``K_k = (u_a x w_k)^T (J_a,ang - J_b,ang)``
exactly, and the drift differentiates ``u_a x w_k`` along the motion. The wrench map
applies the force and a moment about each ``u_a x w_k``: the directions in which the
cut transmits torque.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..frames import FrameBatch
from .base import LoopClosure
from .equalities import Connect, Distance


@dataclass
class PointAndAxesClosure(LoopClosure):
    """Base of the point + axis-orthogonality closures (see the module docstring).

    Subclasses set ``_u`` (shape (3,), frame A's axes) and ``_W`` (shape (3, k), the
    axes w_k of frame B as columns) in ``__post_init__``.
    """

    needs_rotations: ClassVar[bool] = True
    needs_angular_velocity: ClassVar[bool] = True

    def _axes(self, fb: FrameBatch):
        """(u_a (n, 3), W_b (n, 3, k), R_a, R_b) in world axes."""
        Ra, Rb = fb.col("R", self.frame_a_id), fb.col("R", self.frame_b_id)
        return Ra @ self._u, Rb @ self._W, Ra, Rb

    def _rot_rows(self, fb: FrameBatch) -> np.ndarray:
        """Rows (n, k, 3) mapping w_a - w_b to the rates of the axis residuals."""
        ua, Wb, _, _ = self._axes(fb)
        return np.stack([np.cross(ua, Wb[:, :, k]) for k in range(Wb.shape[2])], axis=1)

    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        dp = fb.col("p", self.frame_a_id) - fb.col("p", self.frame_b_id)
        ua, Wb, _, _ = self._axes(fb)
        return np.concatenate([dp, np.einsum("nij,ni->nj", Wb, ua)], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        dJ = fb.col("J", self.frame_a_id) - fb.col("J", self.frame_b_id)
        return np.concatenate([dJ[:, :3], self._rot_rows(fb) @ dJ[:, 3:]], axis=1)

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        da = fb.col("acc", self.frame_a_id) - fb.col("acc", self.frame_b_id)
        wa, wb = fb.col("w", self.frame_a_id), fb.col("w", self.frame_b_id)
        ua, Wb, _, _ = self._axes(fb)
        wr = wa - wb
        dua = np.cross(wa, ua)
        rows = []
        for k in range(Wb.shape[2]):
            e = Wb[:, :, k]
            de = np.cross(wb, e)
            rows.append(np.sum(np.cross(ua, e) * da[:, 3:], axis=1)
                        + np.sum((np.cross(dua, e) + np.cross(ua, de)) * wr, axis=1))
        return np.concatenate([da[:, :3], np.stack(rows, axis=1)], axis=1)

    def wrench_map_batch(self, fb: FrameBatch) -> np.ndarray:
        n = fb.p.shape[0] if fb.p is not None else fb.J.shape[0]
        W = np.zeros((n, 6, self.rows))
        W[:, :3, :3] = np.eye(3)
        W[:, 3:, 3:] = np.swapaxes(self._rot_rows(fb), 1, 2)
        return W

    def geometry_problems(self, model, data, where: str) -> list[str]:
        """Where the two frames meet: a universal joint's axes u (frame A) and w (frame B)
        orthogonal; a revolute joint's z axes along one line (either sense)."""
        if not self._frames_meet(data):
            return []
        ua = data.oMf[self.frame_a_id].rotation @ self._u
        Wb = data.oMf[self.frame_b_id].rotation @ self._W
        if self._W.shape[1] == 1:  # universal: u_a . w_b = 0
            w = Wb[:, 0]
            angle = float(np.arctan2(np.linalg.norm(np.cross(ua, w)), ua @ w))
            return self._rotation_problem(angle, np.pi / 2, "its axes axis_a and axis_b are",
                                          where, "a Cardan joint's axes are orthogonal; check "
                                          "axis_a (frame A's axes) and axis_b (frame B's)")
        zb = np.cross(Wb[:, 0], Wb[:, 1])  # revolute: z_a along z_b
        angle = float(np.arctan2(np.linalg.norm(np.cross(ua, zb)), abs(ua @ zb)))
        return self._rotation_problem(angle, 0.0, "the z axes of its two frames are", where,
                                      "the joint's axis is the z axis of both frames; draw "
                                      "them along one line")

    def mujoco_equalities(self, *, lever: float) -> list:
        """A ``connect`` of the origins and, per axis pair, the distance between the
        points ``lever * u`` of frame A and ``lever * w_k`` of frame B, held at
        ``lever * sqrt(2)`` (with the origins together, ``|L u_a - L w_k|^2 =
        2 L^2 (1 - u_a . w_k)``, so the distance row is the orthogonality row up to a
        non-zero factor)."""
        u = tuple(float(x) * lever for x in self._u)
        out: list = [Connect()]
        for k in range(self._W.shape[1]):
            w = tuple(float(x) * lever for x in self._W[:, k])
            out.append(Distance(u, w, lever * np.sqrt(2.0)))
        return out
