"""Task coordinates of the end-effector frame.

Coordinates are components of the frame's world pose: ``x, y, z`` are its origin
[m]; ``rx, ry, rz`` are the components of ``log3(R)`` [rad] (for a rotation about
one fixed axis, as in planar mechanisms, this is the rotation angle). Velocities
are the world-aligned linear and angular velocity components, so ``rz_dot`` is
the angular rate about z [rad/s].
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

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
