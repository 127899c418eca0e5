"""``prismatic``: a slider at the cut, 5 rows.

Frame B slides along the axis ``u`` fixed in frame A (``axis``, frame A's axes,
default z) and keeps frame A's orientation. With ``d = p_a - p_b`` and ``e_1, e_2``
an orthonormal basis of the plane normal to ``u`` (fixed in frame A, world axes
``e_i(q) = R_a e_i``), the rows are::

    phi = [e_1 . d;  e_2 . d;  log3(R_a R_b^T)]         [m, m, rad]

B's origin stays on the line through A's origin along ``u`` and the orientations
are equal; the translation ``s = u_a . (p_b - p_a)`` along the axis is free. Since
the line turns with body a, the translation rows are

    K_i = e_i^T (J_a,lin - J_b,lin) + (e_i x d)^T J_a,ang

exactly (the lever ``d`` is the slider's extension), the rotation rows
``J_a,ang - J_b,ang`` (exact on the manifold, as for ``frame``). The wrench map is
the dual of K: the force ``E lam_lin`` acts at B's origin (its moment about A's
origin is ``e_i x d`` per row) and the moment ``lam_rot``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import FrameBatch, log3_batch
from .base import LoopClosure, unit_vector
from .equalities import SlideWeld
from .planar_point import plane_basis


def along_axes(fb: FrameBatch, ia: int, ib: int, E: np.ndarray, *, jacobian: bool = False,
               drift: bool = False):
    """``c = (R_a E)^T (p_a - p_b)`` for directions E (3, k) fixed in frame A.

    Returns:
        (c (n, k) [m], dc/dq (n, k, nv) if ``jacobian`` else None, its drift (n, k)
        [m/s^2] if ``drift`` else None); the drift ``(d/dt dc/dq) v`` is exact for any
        velocity. Needs positions and rotations, Jacobians for ``jacobian``, and bias
        accelerations and the frames' velocities for ``drift``.
    """
    Ra = fb.col("R", ia)
    Ea = Ra @ E                                          # (n, 3, k)
    d = fb.col("p", ia) - fb.col("p", ib)
    value = np.einsum("nik,ni->nk", Ea, d)
    jac = rate = None
    if jacobian:
        Ja, Jb = fb.col("J", ia), fb.col("J", ib)
        lever = np.cross(np.swapaxes(Ea, 1, 2), d[:, None, :])     # (n, k, 3): e_i x d
        jac = np.swapaxes(Ea, 1, 2) @ (Ja[:, :3] - Jb[:, :3]) + lever @ Ja[:, 3:]
    if drift:
        wa = fb.col("w", ia)
        dd = fb.col("v", ia) - fb.col("v", ib)
        da = fb.col("acc", ia) - fb.col("acc", ib)
        acc_wa = fb.col("acc", ia)[:, 3:]
        cols = []
        for k in range(E.shape[1]):
            e = Ea[:, :, k]
            de = np.cross(wa, e)
            cols.append(np.sum(de * dd, axis=1) + np.sum(e * da[:, :3], axis=1)
                        + np.sum((np.cross(de, d) + np.cross(e, dd)) * wa, axis=1)
                        + np.sum(np.cross(e, d) * acc_wa, axis=1))
        rate = np.stack(cols, axis=1)
    return value, jac, rate


@dataclass
class PrismaticClosure(LoopClosure):
    """A slider along ``axis`` (frame A's axes), orientation locked (module docstring).

    Attributes:
        axis: u, unit, frame A's axes, shape (3,) (robot.yaml ``axis``, default [0, 0, 1]).
    """

    axis: np.ndarray | None = None

    type_name = "prismatic"
    ROWS = 5
    spec_keys = ("axis",)
    needs_rotations = True
    needs_angular_velocity = True
    needs_linear_velocity = True

    def __post_init__(self) -> None:
        super().__post_init__()
        u = np.array([0.0, 0.0, 1.0]) if self.axis is None else np.asarray(self.axis, float)
        self.axis = u / np.linalg.norm(u)
        self._E = plane_basis(self.axis)                 # (3, 2), normal to u, frame A

    @property
    def normal_basis(self) -> np.ndarray:
        """E, shape (3, 2): the orthonormal basis of the plane normal to the axis, frame
        A's axes (the rows' directions; what the compiled kernels read)."""
        return self._E

    def compiled_form(self):
        """kPrismatic (src/closures.hpp): B = E (3, 2) row-major, frame A's axes."""
        return 5, None, 0, np.asarray(self._E, float).ravel()

    @classmethod
    def parse_fields(cls, spec: dict, where: str, problems: list[str]) -> dict:
        return {"axis": unit_vector(spec.get("axis", [0, 0, 1]), where, "axis", problems)}

    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        lin, _, _ = along_axes(fb, self.frame_a_id, self.frame_b_id, self._E)
        Ra, Rb = fb.col("R", self.frame_a_id), fb.col("R", self.frame_b_id)
        return np.concatenate([lin, log3_batch(Ra @ np.swapaxes(Rb, 1, 2))], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        _, lin, _ = along_axes(fb, self.frame_a_id, self.frame_b_id, self._E,
                            jacobian=True)
        dJ = fb.col("J", self.frame_a_id) - fb.col("J", self.frame_b_id)
        return np.concatenate([lin, dJ[:, 3:]], axis=1)

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        _, _, lin = along_axes(fb, self.frame_a_id, self.frame_b_id, self._E, drift=True)
        da = fb.col("acc", self.frame_a_id) - fb.col("acc", self.frame_b_id)
        return np.concatenate([lin, da[:, 3:]], axis=1)

    def wrench_map_batch(self, fb: FrameBatch) -> np.ndarray:
        Ra = fb.col("R", self.frame_a_id)
        d = fb.col("p", self.frame_a_id) - fb.col("p", self.frame_b_id)
        Ea = Ra @ self._E                                    # (n, 3, 2)
        n = len(Ra)
        W = np.zeros((n, 6, 5))
        W[:, :3, :2] = Ea
        W[:, 3:, :2] = np.swapaxes(np.cross(np.swapaxes(Ea, 1, 2), d[:, None, :]), 1, 2)
        W[:, 3:, 2:] = np.eye(3)
        return W

    def slide_batch(self, fb: FrameBatch, *, jacobian: bool = False, drift: bool = False):
        """The free translation ``s = u_a . (p_b - p_a)`` [m]: (s (n,), ds/dq (n, nv) or
        None, its drift (n,) or None), as :func:`along_axes` gives them."""
        s, J, g = along_axes(fb, self.frame_a_id, self.frame_b_id, self.axis[:, None],
                             jacobian=jacobian, drift=drift)
        return -s[:, 0], None if J is None else -J[:, 0], None if g is None else -g[:, 0]

    def geometry_problems(self, model, data, where: str) -> list[str]:
        """Where frame B's origin is on the rail (the line through A's origin along the
        axis), the two frames parallel: a slider keeps the block's orientation."""
        if not self._frames_meet(data, self.axis):
            return []
        return self._rotation_problem(self._relative_angle(data), 0.0,
                                      "the rail's frame A and the block's frame B are", where,
                                      "a slider keeps the block parallel to its rail; draw "
                                      "the two frames parallel")

    def mujoco_equalities(self, *, lever: float) -> list:
        return [SlideWeld(tuple(float(x) for x in self.axis))]

    def mujoco_auxiliary(self, fb: FrameBatch, *, jacobian: bool = False, drift: bool = False):
        """The auxiliary body's slide: ``s`` of :meth:`slide_batch`, shape (n, 1)."""
        s, J, g = self.slide_batch(fb, jacobian=jacobian, drift=drift)
        return s[:, None], None if J is None else J[:, None], None if g is None else g[:, None]
