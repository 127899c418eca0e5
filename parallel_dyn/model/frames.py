"""World quantities of the frames the loops and the task read, for one or many samples.

Loop closures and task maps are evaluated on a :class:`FrameBatch`: the frames'
positions, rotations, Jacobians and bias accelerations stacked over samples, so that
their mathematics runs vectorised over a whole trajectory and Pinocchio is only
called to fill the batch (a few calls per sample, no small NumPy operations).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import kernels
from ..validation import check_frame_ids

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class FrameBatch:
    """Per-sample quantities of a set of frames (world-aligned, SI).

    Attributes:
        ids: frame id -> column in the arrays below;
        p: origins [m], shape (n, F, 3); R: rotations, shape (n, F, 3, 3) or None;
        J: LOCAL_WORLD_ALIGNED Jacobians, shape (n, F, 6, nv) or None;
        acc: classical bias accelerations (a = 0) [m/s^2, rad/s^2], shape (n, F, 6) or None;
        w: angular velocities [rad/s], shape (n, F, 3) or None;
        v: linear velocities of the frames' origins [m/s], shape (n, F, 3) or None.
    """

    ids: dict
    p: np.ndarray | None = None
    R: np.ndarray | None = None
    J: np.ndarray | None = None
    acc: np.ndarray | None = None
    w: np.ndarray | None = None
    v: np.ndarray | None = None

    def col(self, name: str, frame_id: int) -> np.ndarray:
        """The array ``name`` of one frame, shape (n, ...)."""
        return getattr(self, name)[:, self.ids[frame_id]]


class FrameSampler:
    """Fills FrameBatch objects for a fixed set of frames of a model.

    Args:
        frame_ids: the frames (duplicates removed);
        rotations: whether rotations are needed; angular_velocity, linear_velocity:
        whether the frames' angular / linear velocities are needed (with the
        accelerations: the drift of closures such as revolute or prismatic).
    """

    def __init__(self, frame_ids, *, rotations: bool, angular_velocity: bool,
                 linear_velocity: bool = False):
        frame_ids = list(frame_ids)
        check_frame_ids(frame_ids, 1 << 62, "FrameSampler")  # integers >= 0
        self.frame_ids = list(dict.fromkeys(int(f) for f in frame_ids))
        self._nframes_checked = -1
        self.ids = {f: i for i, f in enumerate(self.frame_ids)}
        self.rotations = rotations
        self.angular_velocity = angular_velocity
        self.linear_velocity = linear_velocity

    def check(self, nframes: int) -> None:
        """InvalidArgumentError unless every frame id is below ``nframes``: Pinocchio does
        not check, and an id out of range crashes the process (issue 9)."""
        if nframes != self._nframes_checked:
            check_frame_ids(self.frame_ids, nframes, "FrameSampler")
            self._nframes_checked = nframes

    def empty(self, n: int, nv: int = 0, *, placements=True, jacobians=False,
              accelerations=False) -> FrameBatch:
        """A FrameBatch of n samples (nv velocity dofs) with zeroed requested parts."""
        F = len(self.frame_ids)
        return FrameBatch(
            self.ids,
            p=np.zeros((n, F, 3)) if placements else None,
            R=np.zeros((n, F, 3, 3)) if placements and self.rotations else None,
            J=np.zeros((n, F, 6, nv)) if jacobians else None,
            acc=np.zeros((n, F, 6)) if accelerations else None,
            w=np.zeros((n, F, 3)) if accelerations and self.angular_velocity else None,
            v=np.zeros((n, F, 3)) if accelerations and self.linear_velocity else None)

    def read_placements(self, data: pin.Data, fb: FrameBatch, k: int) -> None:
        """Fill sample k's positions (and rotations) from data (after frame placements)."""
        self.check(len(data.oMf))
        for i, f in enumerate(self.frame_ids):
            M = data.oMf[f]
            fb.p[k, i] = M.translation
            if fb.R is not None:
                fb.R[k, i] = M.rotation

    def read_jacobians(self, model: pin.Model, data: pin.Data, fb: FrameBatch, k: int) -> None:
        """Fill sample k's Jacobians from data (after computeJointJacobians)."""
        self.check(model.nframes)
        fb.J[k] = [pin.getFrameJacobian(model, data, f, LWA) for f in self.frame_ids]

    def read_accelerations(self, model: pin.Model, data: pin.Data, fb: FrameBatch, k: int) -> None:
        """Fill sample k's bias accelerations (after forwardKinematics(q, v, 0))."""
        self.check(model.nframes)
        for i, f in enumerate(self.frame_ids):
            fb.acc[k, i] = pin.getFrameClassicalAcceleration(model, data, f, LWA).vector
            if fb.w is not None or fb.v is not None:
                vel = pin.getFrameVelocity(model, data, f, LWA)
                if fb.w is not None:
                    fb.w[k, i] = vel.angular
                if fb.v is not None:
                    fb.v[k, i] = vel.linear

    def sample_positions(self, model: pin.Model, data: pin.Data, Q: np.ndarray) -> FrameBatch:
        """Placements and Jacobians of every configuration of Q, shape (n, nq).

        Computed by :func:`parallel_dyn.kernels.frame_placements` (``data`` is only
        used, and left changed, by the Python kernels).
        """
        self.check(model.nframes)
        p, R, J = kernels.frame_placements(model, Q, self.frame_ids, rotations=self.rotations,
                                           jacobians=True, data=data)
        return FrameBatch(self.ids, p=p, R=R, J=J)

    def sample_accelerations(self, model: pin.Model, data: pin.Data, Q: np.ndarray,
                             V: np.ndarray, fb: FrameBatch) -> None:
        """Fill fb.acc (and fb.w, fb.v) with the bias accelerations (and the frames'
        velocities) of every (q, v)."""
        self.check(model.nframes)
        fb.acc, fb.w, fb.v = kernels.frame_bias(model, Q, V, self.frame_ids,
                                                angular_velocity=self.angular_velocity,
                                                linear_velocity=self.linear_velocity, data=data)

    def from_data(self, model: pin.Model | None, data: pin.Data, *, placements=True,
                  jacobians=False, accelerations=False) -> FrameBatch:
        """A one-sample FrameBatch read from the current content of data.

        ``model`` may be None when only placements are read.
        """
        nv = model.nv if model is not None else 0
        fb = self.empty(1, nv, placements=placements, jacobians=jacobians,
                        accelerations=accelerations)
        if placements:
            self.read_placements(data, fb, 0)
        if jacobians:
            self.read_jacobians(model, data, fb, 0)
        if accelerations:
            self.read_accelerations(model, data, fb, 0)
        return fb


def log3_batch(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotations R, shape (n, 3, 3) -> (n, 3) [rad]."""
    return np.array([pin.log3(Rk) for Rk in R]).reshape(len(R), 3)
