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
- Jacobian ``K`` with ``phi_dot = K v``, shape (rows, nv);
- drift ``gamma = K_dot v`` so that ``K a + gamma = 0`` on the manifold;
- multipliers ``lam`` such that ``M a + h = S^T tau + K^T lam``: the loop
  applies the wrench ``W lam`` on body a at the origin of frame A and the
  opposite wrench on body b. ``W`` (6, rows) maps ``lam`` to (force [N],
  torque [N*m]) in world axes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

CLOSURE_ROWS = {"planar_point": 2, "point": 3, "revolute": 5, "frame": 6}
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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

    # -- position level -------------------------------------------------------------
    def residual(self, data: pin.Data) -> np.ndarray:
        """phi(q), shape (rows,); needs frame placements of the current q."""
        Ma, Mb = data.oMf[self.frame_a_id], data.oMf[self.frame_b_id]
        dp = Ma.translation - Mb.translation
        if self.kind == "planar_point":
            return self._E.T @ dp
        if self.kind == "point":
            return dp
        if self.kind == "frame":
            return np.concatenate([dp, pin.log3(Ma.rotation @ Mb.rotation.T)])
        za = Ma.rotation[:, 2]
        return np.concatenate([dp, [Mb.rotation[:, 0] @ za, Mb.rotation[:, 1] @ za]])

    # -- velocity level -------------------------------------------------------------
    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """K, shape (rows, nv); needs computeJointJacobians and frame placements."""
        Ja = pin.getFrameJacobian(model, data, self.frame_a_id, LWA)
        Jb = pin.getFrameJacobian(model, data, self.frame_b_id, LWA)
        dJ = Ja - Jb
        if self.kind == "planar_point":
            return self._E.T @ dJ[:3]
        if self.kind in ("point", "frame"):
            return dJ[: self.rows].copy()
        return np.vstack([dJ[:3], self._rot_rows(data) @ dJ[3:]])

    def _rot_rows(self, data: pin.Data) -> np.ndarray:
        """Rows (2, 3) mapping w_a - w_b to the rates of the revolute axis residual."""
        Ra, Rb = data.oMf[self.frame_a_id].rotation, data.oMf[self.frame_b_id].rotation
        za = Ra[:, 2]
        return np.vstack([np.cross(za, Rb[:, 0]), np.cross(za, Rb[:, 1])])

    # -- acceleration level -----------------------------------------------------------
    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """gamma = K_dot v, shape (rows,); needs forwardKinematics(q, v, 0)."""
        aa = pin.getFrameClassicalAcceleration(model, data, self.frame_a_id, LWA)
        ab = pin.getFrameClassicalAcceleration(model, data, self.frame_b_id, LWA)
        lin = aa.linear - ab.linear
        if self.kind == "planar_point":
            return self._E.T @ lin
        if self.kind == "point":
            return lin
        ang = aa.angular - ab.angular
        if self.kind == "frame":
            return np.concatenate([lin, ang])
        va = pin.getFrameVelocity(model, data, self.frame_a_id, LWA).angular
        vb = pin.getFrameVelocity(model, data, self.frame_b_id, LWA).angular
        Ra, Rb = data.oMf[self.frame_a_id].rotation, data.oMf[self.frame_b_id].rotation
        za, xb, yb = Ra[:, 2], Rb[:, 0], Rb[:, 1]
        wr = va - vb
        dza = np.cross(va, za)
        rows = []
        for e in (xb, yb):
            de = np.cross(vb, e)
            rows.append(np.cross(za, e) @ ang + (np.cross(dza, e) + np.cross(za, de)) @ wr)
        return np.concatenate([lin, rows])

    # -- forces -----------------------------------------------------------------------
    def wrench_map(self, data: pin.Data) -> np.ndarray:
        """W, shape (6, rows): lam -> (force, torque about frame A's origin) on body a."""
        W = np.zeros((6, self.rows))
        if self.kind == "planar_point":
            W[:3] = self._E
        elif self.kind == "point":
            W[:3] = np.eye(3)
        elif self.kind == "frame":
            W[:] = np.eye(6)
        else:
            W[:3, :3] = np.eye(3)
            W[3:, 3:] = self._rot_rows(data).T
        return W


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
