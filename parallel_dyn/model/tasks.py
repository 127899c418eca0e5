"""Task coordinates of the end-effector frame.

Coordinates are components of the frame's world pose: ``x, y, z`` are its origin
[m]; ``rx, ry, rz`` are the components of the rotation vector ``r = log3(R)`` [rad]
(for a rotation about one fixed axis, as in planar mechanisms, the rotation angle).
Velocities and accelerations are the world-aligned linear and angular velocity
and acceleration components: ``vrz`` is the angular rate about z [rad/s], which is
the derivative of ``rz`` only for rotations about a fixed axis.

Position solvers therefore do not subtract rotation vectors: the task *error*
of a configuration against a target ``r*`` is, for the rotation rows, the world
orientation error ``log3(R exp3(r*)^T)`` (unlisted rotation components of r*
taken as zero), whose derivative at the target is exactly the angular velocity,
i.e. the rows of :meth:`TaskMap.jacobian`. Newton on this error converges
quadratically for any orientation.

Task types: :class:`TaskMap` (coordinates of one frame) and :class:`MultiFrameTask`
(coordinates of several frames, e.g. both feet of a biped).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from .frames import FrameBatch, log3_batch

TASK_COORDINATES = ("x", "y", "z", "rx", "ry", "rz")
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class TaskMap:
    """Maps a configuration to the chosen task coordinates of one frame.

    Attributes:
        frame: frame name; frame_id: Pinocchio id; coordinates: names, shape (n_task,);
        rows: indices in the 6-vector (linear, angular) of each coordinate.
    """

    def __init__(self, frame: str, frame_id: int, coordinates: list[str]):
        self.frame = frame
        self.frame_id = frame_id
        self.coordinates = list(coordinates)
        self.rows = np.array([TASK_COORDINATES.index(c) for c in self.coordinates])
        self.size = len(self.coordinates)
        self._has_rot = bool(np.any(self.rows >= 3))

    @property
    def needs_rotation(self) -> bool:
        """Whether any coordinate is a rotation."""
        return self._has_rot

    def value_batch(self, fb: FrameBatch) -> np.ndarray:
        """Task coordinates, shape (n, n_task)."""
        p = fb.col("p", self.frame_id)
        rot = log3_batch(fb.col("R", self.frame_id)) if self._has_rot else np.zeros_like(p)
        return np.concatenate([p, rot], axis=1)[:, self.rows]

    def error_batch(self, fb: FrameBatch, target: np.ndarray) -> np.ndarray:
        """Task error against targets, shape (n, n_task) -> (n, n_task) [m, rad].

        Translation rows: position minus target. Rotation rows: components of the
        world orientation error log3(R exp3(r*)^T) (see the module docstring).
        """
        target = np.asarray(target, float)
        p = fb.col("p", self.frame_id)
        err = np.zeros((len(p), 6))
        err[:, :3] = p
        lin = self.rows < 3
        if self._has_rot:
            r_star = np.zeros((len(p), 3))
            rot = ~lin
            r_star[:, self.rows[rot] - 3] = target[:, rot]
            R = fb.col("R", self.frame_id)
            E = np.array([Rk @ pin.exp3(rk).T for Rk, rk in zip(R, r_star)]).reshape(len(p), 3, 3)
            err[:, 3:] = log3_batch(E)
        out = err[:, self.rows]
        out[:, lin] -= target[:, lin]
        return out

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """J_task, shape (n, n_task, nv): d(error)/dq at zero error (angular velocity rows)."""
        return fb.col("J", self.frame_id)[:, self.rows]

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        """J_task_dot v, shape (n, n_task)."""
        return fb.col("acc", self.frame_id)[:, self.rows]

    def value(self, data: pin.Data) -> np.ndarray:
        """Task coordinates, shape (n_task,); needs frame placements."""
        M = data.oMf[self.frame_id]
        pose = np.concatenate([M.translation, pin.log3(M.rotation)]) if self._has_rot \
            else np.concatenate([M.translation, np.zeros(3)])
        return pose[self.rows]

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """J_task, shape (n_task, nv); needs computeJointJacobians."""
        return pin.getFrameJacobian(model, data, self.frame_id, LWA)[self.rows]

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """J_task_dot v, shape (n_task,); needs forwardKinematics(q, v, 0)."""
        acc = pin.getFrameClassicalAcceleration(model, data, self.frame_id, LWA)
        return acc.vector[self.rows]


class MultiFrameTask(TaskMap):
    """Task coordinates taken from several frames (e.g. both feet of a biped).

    Coordinates are named ``<frame>.<c>`` with c in x, y, z, rx, ry, rz (same
    meaning as :class:`TaskMap`, frame by frame).

    Args:
        parts: [(frame name, frame id, [coordinates])], at least one.
    Attributes:
        frame_ids: the frames' ids, in the order of ``parts``.
    """

    def __init__(self, parts):
        self.parts = [(n, int(i), list(c)) for n, i, c in parts]
        name, fid, coords = self.parts[0]
        super().__init__(name, fid, coords)
        self.maps = [TaskMap(n, i, c) for n, i, c in self.parts]
        self.coordinates = [f"{n}.{c}" for n, _, cs in self.parts for c in cs]
        self.size = len(self.coordinates)
        self._has_rot = any(m.needs_rotation for m in self.maps)
        self.frame_ids = [i for _, i, _ in self.parts]

    def value_batch(self, fb: FrameBatch) -> np.ndarray:
        return np.concatenate([m.value_batch(fb) for m in self.maps], axis=1)

    def error_batch(self, fb: FrameBatch, target: np.ndarray) -> np.ndarray:
        cuts = np.cumsum([0] + [m.size for m in self.maps])
        return np.concatenate([m.error_batch(fb, target[:, a:b])
                               for m, a, b in zip(self.maps, cuts[:-1], cuts[1:])], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        return np.concatenate([m.jacobian_batch(fb) for m in self.maps], axis=1)

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        return np.concatenate([m.drift_batch(fb) for m in self.maps], axis=1)

    def value(self, data: pin.Data) -> np.ndarray:
        return np.concatenate([m.value(data) for m in self.maps])

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        return np.vstack([m.jacobian(model, data) for m in self.maps])

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        return np.concatenate([m.drift(model, data) for m in self.maps])
