"""Whether a joint motion given from outside closes the robot's loops.

A joint motion (q, v, a per sample) handed to inverse dynamics ready-made -- a
:class:`~parallel_dyn.kinematics.solvers.KinematicTrajectory` built by the user, or
a call of the control-rate API's ``from_joints`` -- must be a motion of the closed
mechanism: off the loops, the projection would give the torques of some other
mechanism, with no error. Checked: the loop residual ``|phi(q)|`` and the loop
velocity ``|K(q) v| / (1 + |v|)``, both at most
:data:`parallel_dyn.tolerances.JOINT_MOTION_TOL` (the accelerations are not checked:
``K a + gamma`` needs the bias accelerations, a second pass over the frames), and that
q, v and a are finite (a NaN acceleration would give NaN torques).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import InvalidArgumentError
from ..model.robot import ParallelRobot
from ..tolerances import JOINT_MOTION_TOL

#: Samples whose frames are computed at once (bounded memory on long motions).
CHUNK = 4096


def check_loop_values(phi: np.ndarray, K: np.ndarray, v: np.ndarray, *, first: int = 0,
                      tol: float = JOINT_MOTION_TOL) -> None:
    """Raise InvalidArgumentError at the first sample whose loops are open.

    Args:
        phi: loop residuals [m, rad], shape (n, m); K: loop Jacobians, shape (n, m, nv);
        v: joint velocities, shape (n, nv); first: the index of row 0 in the motion.
    """
    if phi.size == 0:
        return
    res = np.max(np.abs(phi), axis=1)
    kv = np.max(np.abs(np.einsum("kmv,kv->km", K, v)), axis=1) / \
        (1.0 + np.max(np.abs(v), axis=1))
    bad = np.flatnonzero(~((res <= tol) & (kv <= tol)))
    if bad.size:
        k = int(bad[0])
        raise InvalidArgumentError(
            f"the joint motion does not close the loops at sample {first + k}: "
            f"|phi(q)| = {res[k]:.3e} (m or rad), |K v| / (1 + |v|) = {kv[k]:.3e}; both "
            f"must be at most {tol:.0e} (tolerances.JOINT_MOTION_TOL): give q, v of the "
            "closed mechanism (kinematics.solvers.track, or a task trajectory)")


def check_finite(q: np.ndarray, v: np.ndarray, a: np.ndarray, *, first: int = 0) -> None:
    """Raise InvalidArgumentError at the first sample of a joint motion with a value that
    is not finite. q: (n, nq); v, a: (n, nv); first: the index of row 0 in the motion."""
    arrays = {"q": np.asarray(q), "v": np.asarray(v), "a": np.asarray(a)}
    finite = {name: np.isfinite(arr) for name, arr in arrays.items()}
    bad = np.flatnonzero(~np.logical_and.reduce([f.all(axis=1) for f in finite.values()]))
    if bad.size:
        k = int(bad[0])
        name = next(n for n, f in finite.items() if not f[k].all())
        j = int(np.flatnonzero(~finite[name][k])[0])
        raise InvalidArgumentError(
            f"the joint motion is not finite at sample {first + k}: {name}[{j}] = "
            f"{arrays[name][k, j]}; every value of q, v and a must be finite")


def with_checked_frames(robot: ParallelRobot, motion, *, first: int = 0):
    """A ready-made motion checked (:func:`check_loop_values`, then :func:`check_finite`:
    a NaN q or v is named as loops left open) and returned with the frames
    and ``A = [K; J_task]`` of its q, computed once here for the check, the path measures
    and the dynamics (a motion's own ``frames`` and ``A``, if any, are replaced: they may
    not be those of its q). A robot without loops has nothing to check.

    Args:
        motion: a :class:`~parallel_dyn.kinematics.solvers.KinematicTrajectory`; first:
            the index of its sample 0 in the whole motion (for the error's sample).
    """
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, motion.q)
    K = robot.loops.jacobian_batch(fb)
    if robot.loops.rows:
        check_loop_values(robot.loops.residual_batch(fb), K, motion.v, first=first)
    check_finite(motion.q, motion.v, motion.a, first=first)
    A = np.concatenate([K, robot.task.jacobian_batch(fb)], axis=1)
    return dataclasses.replace(motion, A=A, frames=fb, lu=None)


def check_closed_motion(robot: ParallelRobot, q: np.ndarray, v: np.ndarray) -> None:
    """:func:`check_loop_values` on a whole motion, q (n, nq), v (n, nv), by chunks."""
    if robot.loops.rows == 0:
        return
    for s in range(0, len(q), CHUNK):
        fb = robot.frame_sampler.sample_positions(robot.model, robot.data, q[s:s + CHUNK])
        check_loop_values(robot.loops.residual_batch(fb), robot.loops.jacobian_batch(fb),
                          v[s:s + CHUNK], first=s)
