"""Task coordinates of the end-effector frame.

Coordinates are functions of q with exact derivatives: ``x, y, z`` are the frame's
origin in world axes [m]; ``rx, ry, rz`` are the roll, pitch and yaw of its orientation
R relative to a reference orientation R_ref (default: the world axes) [rad]::

    R_ref^T R = Rz(rz) Ry(ry) Rx(rx)          (URDF's convention, Pinocchio's rpy)

(:mod:`parallel_dyn.model.rotation_coordinates`). Velocities and accelerations are
their time derivatives: ``vrz`` is d(rz)/dt [rad/s], ``arz`` its derivative; the task
Jacobian is the derivative of the coordinates (for the rotation rows
``E(rpy)^-1 R_ref^T J_angular``, E Pinocchio's roll-pitch-yaw Jacobian) and the drift
``J_task_dot v`` is exact. So any subset of the six coordinates can be solved for at
position, velocity and acceleration level: the task error is the coordinates minus the
target (roll and yaw wrapped to (-pi, pi]), zero exactly at the configuration's own
coordinates, and its derivative is the task Jacobian everywhere.

For a rotation about one fixed axis (planar mechanisms) the coordinate of that axis is
the rotation angle and its rate the angular velocity, as before. Singularity: pitch
``ry = +-pi/2`` relative to R_ref (gimbal lock); there the solvers raise
:class:`~parallel_dyn.errors.TaskSingularityError`, which names the frame and the way
out (a reference orientation, ``end_effector.reference`` in robot.yaml, that keeps the
motion away from it). Imported robots whose task is chosen by the importer take the
frame's orientation at the assembled working mode as R_ref, so their rotation
coordinates start at zero, 90 degrees from the singularity.

Task types: :class:`TaskMap` (coordinates of one frame) and :class:`MultiFrameTask`
(coordinates of several frames, e.g. both feet of a biped).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from .. import kernels
from .frames import FrameBatch
from .rotation_coordinates import (inverse_rpy_jacobian, rpy_from_matrix,
                                   rpy_jacobian_derivative, wrap_angle)
from ..validation import InvalidArgumentError, check_frame_ids

TASK_COORDINATES = ("x", "y", "z", "rx", "ry", "rz")
#: Rotation coordinates whose values wrap around (roll and yaw; pitch is in [-pi/2, pi/2]).
PERIODIC_COORDINATES = ("rx", "rz")
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def reference_rotation(rpy) -> np.ndarray:
    """R_ref of roll, pitch, yaw [rad] (``Rz(yaw) Ry(pitch) Rx(roll)``), shape (3, 3)."""
    return pin.rpy.rpyToMatrix(np.asarray(rpy, float).reshape(3))


class TaskMap:
    """Maps a configuration to the chosen task coordinates of one frame.

    Args:
        frame: frame name; frame_id: Pinocchio id; coordinates: names (of
        ``TASK_COORDINATES``); reference: R_ref, the orientation the rotation
        coordinates are measured from, shape (3, 3) (default: the world axes).
    Attributes:
        rows: indices in the 6-vector (linear, angular) of each coordinate;
        reference: R_ref, shape (3, 3).
    """

    def __init__(self, frame: str, frame_id: int, coordinates: list[str],
                 reference: np.ndarray | None = None):
        check_frame_ids([frame_id], 1 << 62, f"task frame {frame!r}")  # an int >= 0
        if isinstance(coordinates, str) or not coordinates or \
                any(c not in TASK_COORDINATES for c in coordinates) or \
                len(set(coordinates)) != len(coordinates):
            raise InvalidArgumentError(f"task coordinates must be distinct names among "
                                       f"{', '.join(TASK_COORDINATES)}, got {coordinates!r}")
        self.frame = frame
        self.frame_id = int(frame_id)
        self.coordinates = list(coordinates)
        self.rows = np.array([TASK_COORDINATES.index(c) for c in self.coordinates])
        self.size = len(self.coordinates)
        self._has_rot = bool(np.any(self.rows >= 3))
        self.reference = np.eye(3) if reference is None else np.array(reference, float)
        self._periodic = np.array([c in PERIODIC_COORDINATES for c in self.coordinates], bool)

    @property
    def needs_rotation(self) -> bool:
        """Whether any coordinate is a rotation (the frame's rotation and, for the drift,
        its angular velocity are then read)."""
        return self._has_rot

    # -- vectorised mathematics --------------------------------------------------------
    def compiled_parts(self) -> list[tuple[int, list[int], list[float]]]:
        """The task as the compiled kernels read it (src/closures.hpp TaskPart): [(frame
        id, rows of (x, y, z, rx, ry, rz), R_ref as 9 numbers row-major)], one part."""
        return [(self.frame_id, [int(x) for x in self.rows],
                 [float(x) for x in np.asarray(self.reference, float).ravel()])]

    def _rpy(self, fb: FrameBatch) -> np.ndarray:
        """Roll, pitch, yaw of R_ref^T R, shape (n, 3)."""
        return rpy_from_matrix(np.einsum("ji,njk->nik", self.reference, fb.col("R", self.frame_id)))

    def value_batch(self, fb: FrameBatch) -> np.ndarray:
        """Task coordinates, shape (n, n_task) [m, rad]."""
        p = fb.col("p", self.frame_id)
        rot = self._rpy(fb) if self._has_rot else np.zeros_like(p)
        return np.concatenate([p, rot], axis=1)[:, self.rows]

    def error_batch(self, fb: FrameBatch, target: np.ndarray) -> np.ndarray:
        """Task error against targets, shape (n, n_task) -> (n, n_task) [m, rad]: the
        coordinates minus the targets, roll and yaw wrapped to (-pi, pi]."""
        err = self.value_batch(fb) - np.asarray(target, float)
        if self._periodic.any():
            err[:, self._periodic] = wrap_angle(err[:, self._periodic])
        return err

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """J_task = d(coordinates)/dq, shape (n, n_task, nv).

        Raises:
            TaskSingularityError: a sample is at gimbal lock (pitch +-pi/2 from R_ref).
        """
        J = fb.col("J", self.frame_id)
        if not self._has_rot:
            return J[:, self.rows]
        fast = kernels.task_terms(self, fb, jacobian=True)  # None: the maths below
        if fast is not None:
            return fast[0]
        Ei = inverse_rpy_jacobian(self._rpy(fb), frame=self.frame)
        rot = np.einsum("nij,kj,nkv->niv", Ei, self.reference, J[:, 3:])
        return np.concatenate([J[:, :3], rot], axis=1)[:, self.rows]

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        """J_task_dot v, shape (n, n_task): the coordinates' acceleration at a = 0.

        Rotation rows: ``E^-1 (R_ref^T omega_dot - E_dot rpy_dot)`` with
        ``rpy_dot = E^-1 R_ref^T omega`` (needs the frame's angular velocity, fb.w).
        """
        acc = fb.col("acc", self.frame_id)
        if not self._has_rot:
            return acc[:, self.rows]
        fast = kernels.task_terms(self, fb, drift=True)
        if fast is not None:
            return fast[1]
        rpy = self._rpy(fb)
        Ei = inverse_rpy_jacobian(rpy, frame=self.frame)
        Rt = self.reference.T
        rd = np.einsum("nij,jk,nk->ni", Ei, Rt, fb.col("w", self.frame_id))
        Ed = rpy_jacobian_derivative(rpy, rd)
        rot = np.einsum("nij,nj->ni", Ei, acc[:, 3:] @ self.reference
                        - np.einsum("nij,nj->ni", Ed, rd))
        return np.concatenate([acc[:, :3], rot], axis=1)[:, self.rows]

    # -- one configuration, read from pin.Data -----------------------------------------
    def _batch(self, model, data: pin.Data, *, jacobian=False, drift=False) -> FrameBatch:
        """A one-sample FrameBatch of this frame from data (placements read as they are)."""
        M = data.oMf[self.frame_id]
        fb = FrameBatch({self.frame_id: 0}, p=M.translation.reshape(1, 1, 3).copy(),
                        R=M.rotation.reshape(1, 1, 3, 3).copy())
        if jacobian:
            fb.J = pin.getFrameJacobian(model, data, self.frame_id, LWA)[None, None]
        if drift:
            fb.acc = pin.getFrameClassicalAcceleration(model, data, self.frame_id,
                                                       LWA).vector.reshape(1, 1, 6)
            fb.w = pin.getFrameVelocity(model, data, self.frame_id,
                                        LWA).angular.reshape(1, 1, 3).copy()
        return fb

    def value(self, data: pin.Data) -> np.ndarray:
        """Task coordinates, shape (n_task,); needs frame placements."""
        return self.value_batch(self._batch(None, data))[0]

    def _check(self, model: pin.Model) -> None:
        if self.frame_id >= model.nframes:  # Pinocchio would crash (issue 9)
            check_frame_ids([self.frame_id], model.nframes, f"task frame '{self.frame}'")

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """J_task, shape (n_task, nv); needs computeJointJacobians and frame placements."""
        self._check(model)
        if not self._has_rot:
            return pin.getFrameJacobian(model, data, self.frame_id, LWA)[self.rows]
        return self.jacobian_batch(self._batch(model, data, jacobian=True))[0]

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """J_task_dot v, shape (n_task,); needs forwardKinematics(q, v, 0) and placements."""
        self._check(model)
        if not self._has_rot:
            acc = pin.getFrameClassicalAcceleration(model, data, self.frame_id, LWA)
            return acc.vector[self.rows]
        return self.drift_batch(self._batch(model, data, drift=True))[0]


class MultiFrameTask(TaskMap):
    """Task coordinates taken from several frames (e.g. both feet of a biped).

    Coordinates are named ``<frame>.<c>`` with c in x, y, z, rx, ry, rz (same
    meaning as :class:`TaskMap`, frame by frame).

    Args:
        parts: [(frame name, frame id, [coordinates])], at least one.
        references: R_ref of each part, shape (3, 3) each (default: the world axes).
    Attributes:
        frame_ids: the frames' ids, in the order of ``parts``.
    """

    def __init__(self, parts, references=None):
        self.parts = [(n, int(i), list(c)) for n, i, c in parts]
        refs = list(references) if references is not None else [None] * len(self.parts)
        name, fid, coords = self.parts[0]
        super().__init__(name, fid, coords, refs[0])
        self.maps = [TaskMap(n, i, c, r) for (n, i, c), r in zip(self.parts, refs)]
        self.coordinates = [f"{n}.{c}" for n, _, cs in self.parts for c in cs]
        self.size = len(self.coordinates)
        self._has_rot = any(m.needs_rotation for m in self.maps)
        self.frame_ids = [i for _, i, _ in self.parts]

    def compiled_parts(self) -> list[tuple[int, list[int], list[float]]]:
        """One part per frame (see :meth:`TaskMap.compiled_parts`)."""
        return [part for m in self.maps for part in m.compiled_parts()]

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
