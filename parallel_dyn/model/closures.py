"""Loop-closure constraints between two frames of the open tree.

A closure binds frame A (on body a) to frame B (on body b). Each type has
full-rank rows on the constraint manifold:

==============  ====  =====================================================
type            rows  what is kept equal
==============  ====  =====================================================
planar_point    2     the in-plane components of the two origins (plane given
                      by ``normal``): planar mechanisms
point           3     the two origins (a spherical joint)
revolute        5     the origins, and frame A's z axis with frame B's z axis
frame           6     the two frames (a weld)
==============  ====  =====================================================

Conventions (all world-aligned, SI):
- residual ``phi(q)`` [m, rad], shape (rows,);
- Jacobian ``K`` with ``phi_dot = K v``, shape (rows, nv) (for ``frame``, whose
  rotation rows are ``w_a - w_b``, this holds on the manifold R_a = R_b; elsewhere
  ``K`` is the Newton Jacobian of the rotation error, exact at the solution);
- drift ``gamma = K_dot v`` so that ``K a + gamma = 0`` on the manifold;
- multipliers ``lam`` such that ``M a + h = S^T tau + K^T lam``: the loop
  applies the wrench ``W lam`` on body a at the origin of frame A and the
  opposite wrench on body b. ``W`` (6, rows) maps ``lam`` to (force [N],
  torque [N*m]) in world axes.

The mathematics is written once, vectorised over samples, on a
:class:`~parallel_dyn.model.frames.FrameBatch` (the ``*_batch`` methods); the
single-configuration methods read the current ``pin.Data`` into a one-sample batch.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .frames import FrameBatch, FrameSampler, log3_batch

CLOSURE_ROWS = {"planar_point": 2, "point": 3, "revolute": 5, "frame": 6}
ROTATIONAL = ("revolute", "frame")


def plane_basis(normal) -> np.ndarray:
    """Orthonormal in-plane basis E, shape (3, 2), of the plane with this normal."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    seed = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = seed - n * (seed @ n)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return np.column_stack([e1, e2])


@dataclass
class LoopClosure:
    """One loop closure.

    Attributes:
        name: user name of the loop; kind: one of ``CLOSURE_ROWS``;
        frame_a, frame_b: frame names; frame_a_id, frame_b_id: Pinocchio frame ids;
        joint_a, joint_b: the joints whose bodies carry the frames;
        normal: plane normal for ``planar_point`` (world axes).
    """

    name: str
    kind: str
    frame_a: str
    frame_b: str
    frame_a_id: int
    frame_b_id: int
    joint_a: int
    joint_b: int
    normal: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.rows = CLOSURE_ROWS[self.kind]
        self._E = plane_basis(self.normal) if self.kind == "planar_point" else None
        self._sampler: FrameSampler | None = None

    # -- vectorised mathematics -------------------------------------------------------
    def _rot_rows(self, fb: FrameBatch) -> np.ndarray:
        """Rows (n, 2, 3) mapping w_a - w_b to the rates of the revolute axis residual."""
        za = fb.col("R", self.frame_a_id)[:, :, 2]
        Rb = fb.col("R", self.frame_b_id)
        return np.stack([np.cross(za, Rb[:, :, 0]), np.cross(za, Rb[:, :, 1])], axis=1)

    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        """phi, shape (n, rows); needs positions (and rotations for revolute/frame)."""
        dp = fb.col("p", self.frame_a_id) - fb.col("p", self.frame_b_id)
        if self.kind == "planar_point":
            return dp @ self._E
        if self.kind == "point":
            return dp
        Ra, Rb = fb.col("R", self.frame_a_id), fb.col("R", self.frame_b_id)
        if self.kind == "frame":
            return np.concatenate([dp, log3_batch(Ra @ np.swapaxes(Rb, 1, 2))], axis=1)
        za = Ra[:, :, 2]
        return np.concatenate([dp, np.einsum("nij,ni->nj", Rb[:, :, :2], za)], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """K, shape (n, rows, nv); needs Jacobians (and rotations for revolute)."""
        dJ = fb.col("J", self.frame_a_id) - fb.col("J", self.frame_b_id)
        if self.kind == "planar_point":
            return np.einsum("ir,nix->nrx", self._E, dJ[:, :3])
        if self.kind in ("point", "frame"):
            return dJ[:, : self.rows]
        return np.concatenate([dJ[:, :3], self._rot_rows(fb) @ dJ[:, 3:]], axis=1)

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        """gamma, shape (n, rows); needs bias accelerations (and rotations, angular
        velocities for revolute)."""
        da = fb.col("acc", self.frame_a_id) - fb.col("acc", self.frame_b_id)
        lin = da[:, :3]
        if self.kind == "planar_point":
            return lin @ self._E
        if self.kind == "point":
            return lin
        if self.kind == "frame":
            return da
        wa, wb = fb.col("w", self.frame_a_id), fb.col("w", self.frame_b_id)
        Ra, Rb = fb.col("R", self.frame_a_id), fb.col("R", self.frame_b_id)
        za = Ra[:, :, 2]
        wr = wa - wb
        dza = np.cross(wa, za)
        rows = []
        for e in (Rb[:, :, 0], Rb[:, :, 1]):
            de = np.cross(wb, e)
            rows.append(np.sum(np.cross(za, e) * da[:, 3:], axis=1)
                        + np.sum((np.cross(dza, e) + np.cross(za, de)) * wr, axis=1))
        return np.concatenate([lin, np.stack(rows, axis=1)], axis=1)

    def wrench_map_batch(self, fb: FrameBatch) -> np.ndarray:
        """W, shape (n, 6, rows): lam -> (force, torque about frame A's origin) on body a."""
        n = fb.p.shape[0] if fb.p is not None else fb.J.shape[0]
        W = np.zeros((n, 6, self.rows))
        if self.kind == "planar_point":
            W[:, :3] = self._E
        elif self.kind == "point":
            W[:, :3] = np.eye(3)
        elif self.kind == "frame":
            W[:] = np.eye(6)
        else:
            W[:, :3, :3] = np.eye(3)
            W[:, 3:, 3:] = np.swapaxes(self._rot_rows(fb), 1, 2)
        return W

    # -- one configuration, read from pin.Data -----------------------------------------
    @property
    def sampler(self) -> FrameSampler:
        """The sampler of this closure's two frames."""
        if self._sampler is None:
            self._sampler = FrameSampler([self.frame_a_id, self.frame_b_id],
                                         rotations=self.kind in ROTATIONAL,
                                         angular_velocity=self.kind == "revolute")
        return self._sampler

    def residual(self, data: pin.Data) -> np.ndarray:
        """phi(q), shape (rows,); needs frame placements of the current q."""
        return self.residual_batch(self.sampler.from_data(None, data))[0]

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """K, shape (rows, nv); needs computeJointJacobians and frame placements."""
        fb = self.sampler.from_data(model, data, placements=self.kind == "revolute",
                                    jacobians=True)
        return self.jacobian_batch(fb)[0]

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """gamma = K_dot v, shape (rows,); needs forwardKinematics(q, v, 0) and placements."""
        fb = self.sampler.from_data(model, data, placements=self.kind == "revolute",
                                    accelerations=True)
        return self.drift_batch(fb)[0]

    def wrench_map(self, data: pin.Data) -> np.ndarray:
        """W, shape (6, rows), at the current placements."""
        return self.wrench_map_batch(self.sampler.from_data(None, data))[0]


class LoopConstraints:
    """The stack of all loop closures of a robot.

    Attributes:
        closures: the closures, in declaration order; rows: total rows m;
        slices: row slice of each closure in the stack.
    """

    def __init__(self, closures: list[LoopClosure]):
        self.closures = closures
        self.slices = []
        start = 0
        for c in closures:
            self.slices.append(slice(start, start + c.rows))
            start += c.rows
        self.rows = start
        self.frame_ids = [f for c in closures for f in (c.frame_a_id, c.frame_b_id)]
        self.rotational = any(c.kind in ROTATIONAL for c in closures)
        self.needs_angular_velocity = any(c.kind == "revolute" for c in closures)

    # -- vectorised ---------------------------------------------------------------------
    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        """phi, shape (n, m)."""
        n = fb.p.shape[0]
        if not self.closures:
            return np.zeros((n, 0))
        return np.concatenate([c.residual_batch(fb) for c in self.closures], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """K, shape (n, m, nv)."""
        if not self.closures:
            return np.zeros((fb.J.shape[0], 0, fb.J.shape[-1]))
        return np.concatenate([c.jacobian_batch(fb) for c in self.closures], axis=1)

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        """gamma, shape (n, m)."""
        if not self.closures:
            return np.zeros((fb.acc.shape[0], 0))
        return np.concatenate([c.drift_batch(fb) for c in self.closures], axis=1)

    # -- one configuration --------------------------------------------------------------
    def residual(self, data: pin.Data) -> np.ndarray:
        """phi(q), shape (m,)."""
        if not self.closures:
            return np.zeros(0)
        return np.concatenate([c.residual(data) for c in self.closures])

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """K, shape (m, nv)."""
        if not self.closures:
            return np.zeros((0, model.nv))
        return np.vstack([c.jacobian(model, data) for c in self.closures])

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """gamma, shape (m,)."""
        if not self.closures:
            return np.zeros(0)
        return np.concatenate([c.drift(model, data) for c in self.closures])
