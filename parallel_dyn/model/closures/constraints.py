"""The stack of a robot's loop closures: phi, K and gamma of all loops at once.

Two ways in, one mathematics (each closure type's):

- vectorised over samples on a :class:`~parallel_dyn.model.frames.FrameBatch`
  (``*_batch``: the kinematics and inverse dynamics of whole trajectories); on the
  compiled kernels the stack is computed in C++ for every closure type
  (:func:`parallel_dyn.kernels.loop_terms`, src/closures.cpp, the same formulas),
  on the Python ones by each closure's ``*_batch`` methods;
- at one configuration, read from a ``pin.Data`` (``residual``, ``jacobian``,
  ``drift``: the simulator's every evaluation, Newton steps, checks). This is the
  fast path: every closure with a constant :attr:`~LoopClosure.selector` ``S``
  (point, planar_point, frame) is evaluated by one product with the stacked
  selector ``Sel`` (m, 6 F) of the F frames involved, ``K = Sel [J_f]``,
  ``gamma = Sel [a_f]`` and, for those whose residual is linear,
  ``phi = Sel_pos [p_f]``; the other closures by their own ``*_batch`` methods on
  one batch read from the data. Both give the same values (a test checks it).
  A caller that evaluates many times (the simulator) passes a :class:`LoopWorkspace`
  of its own, so that the stacked frame Jacobians are not allocated at every call;
  the constraints themselves hold no mutable state and can be shared.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ... import kernels
from ..frames import FrameBatch, FrameSampler
from .base import LoopClosure

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _unique_frames(closures) -> list[int]:
    return list(dict.fromkeys(f for c in closures for f in (c.frame_a_id, c.frame_b_id)))


def _sampler(closures) -> FrameSampler:
    return FrameSampler(_unique_frames(closures),
                        rotations=any(c.needs_rotations for c in closures),
                        angular_velocity=any(c.needs_angular_velocity for c in closures),
                        linear_velocity=any(c.needs_linear_velocity for c in closures))


class LoopWorkspace:
    """Scratch arrays of one caller of the one-configuration path (not shared).

    Attributes:
        J: stacked frame Jacobians, shape (6 F, nv); acc: stacked bias accelerations,
        shape (6 F,), F the frames of the selector closures.
    """

    def __init__(self, frames: int, nv: int):
        self.J = np.zeros((6 * frames, nv))
        self.acc = np.zeros(6 * frames)


class LoopConstraints:
    """The stack of all loop closures of a robot.

    Args:
        closures: the closures, in declaration order.
        extra_frames: frame ids the robot's batches must also read (e.g. the frames
            of a multi-frame task beyond its first).
    Attributes:
        closures; rows: total rows m; slices: row slice of each closure in the stack;
        frame_ids: frames the closures read; rotational, needs_angular_velocity,
        needs_linear_velocity: what a frame batch must hold for them.
    """

    def __init__(self, closures: list[LoopClosure], extra_frames=()):
        self.closures = list(closures)
        self.slices = []
        start = 0
        for c in self.closures:
            self.slices.append(slice(start, start + c.rows))
            start += c.rows
        self.rows = start
        self.frame_ids = [f for c in self.closures for f in (c.frame_a_id, c.frame_b_id)]
        self.frame_ids += [int(f) for f in extra_frames]
        self.rotational = any(c.needs_rotations for c in self.closures)
        self.needs_angular_velocity = any(c.needs_angular_velocity for c in self.closures)
        self.needs_linear_velocity = any(c.needs_linear_velocity for c in self.closures)
        self._build_fast_path()

    def _build_fast_path(self) -> None:
        pairs = list(zip(self.closures, self.slices))
        linear = [(c, sl) for c, sl in pairs if c.selector is not None]
        self._generic = [(c, sl) for c, sl in pairs if c.selector is None]
        self._own_residual = [(c, sl) for c, sl in pairs
                              if c.selector is None or not c.linear_residual]
        self._frames = _unique_frames(c for c, _ in linear)
        F, m = len(self._frames), self.rows
        sel = np.zeros((m, 6 * F))
        col = {f: 6 * i for i, f in enumerate(self._frames)}
        for c, sl in linear:
            S = c.selector
            ia, ib = col[c.frame_a_id], col[c.frame_b_id]
            sel[sl, ia:ia + 6] += S
            sel[sl, ib:ib + 6] -= S
        self._sel = sel if linear else None
        self._sel_pos = sel.reshape(m, F, 6)[:, :, :3].reshape(m, -1) if linear else None
        self._generic_sampler = _sampler([c for c, _ in self._generic])
        self._residual_sampler = _sampler([c for c, _ in self._own_residual])

    def workspace(self, nv: int) -> LoopWorkspace:
        """Scratch arrays for :meth:`jacobian` and :meth:`drift` (nv velocity dofs)."""
        return LoopWorkspace(len(self._frames), nv)

    # -- vectorised ---------------------------------------------------------------------
    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        """phi, shape (n, m)."""
        n = fb.p.shape[0]
        if not self.closures:
            return np.zeros((n, 0))
        fast = kernels.loop_terms(self, fb, residual=True)  # None: the closures' own maths
        if fast is not None:
            return fast[0]
        return np.concatenate([c.residual_batch(fb) for c in self.closures], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """K, shape (n, m, nv)."""
        if not self.closures:
            return np.zeros((fb.J.shape[0], 0, fb.J.shape[-1]))
        fast = kernels.loop_terms(self, fb, jacobian=True)
        if fast is not None:
            return fast[1]
        return np.concatenate([c.jacobian_batch(fb) for c in self.closures], axis=1)

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        """gamma, shape (n, m)."""
        if not self.closures:
            return np.zeros((fb.acc.shape[0], 0))
        fast = kernels.loop_terms(self, fb, drift=True)
        if fast is not None:
            return fast[2]
        return np.concatenate([c.drift_batch(fb) for c in self.closures], axis=1)

    # -- one configuration (the fast path) ------------------------------------------------
    def residual(self, data: pin.Data) -> np.ndarray:
        """phi(q), shape (m,) [m, rad]; needs frame placements in ``data``."""
        if not self.rows:
            return np.zeros(0)
        if self._sel_pos is not None:
            oMf = data.oMf
            phi = self._sel_pos @ np.concatenate([oMf[f].translation for f in self._frames])
        else:
            phi = np.zeros(self.rows)
        if self._own_residual:
            fb = self._residual_sampler.from_data(None, data)
            for c, sl in self._own_residual:
                phi[sl] = c.residual_batch(fb)[0]
        return phi

    def jacobian(self, model: pin.Model, data: pin.Data, *,
                 work: LoopWorkspace | None = None) -> np.ndarray:
        """K, shape (m, nv); needs joint Jacobians and frame placements in ``data``.

        Args:
            work: the caller's scratch arrays (:meth:`workspace`), or None to allocate.
        """
        if not self.rows:
            return np.zeros((0, model.nv))
        if self._sel is not None:
            J = np.empty((6 * len(self._frames), model.nv)) if work is None else work.J
            jac = pin.getFrameJacobian
            for i, f in enumerate(self._frames):
                J[6 * i:6 * i + 6] = jac(model, data, f, LWA)
            K = self._sel @ J
        else:
            K = np.zeros((self.rows, model.nv))
        if self._generic:
            fb = self._generic_sampler.from_data(model, data, jacobians=True)
            for c, sl in self._generic:
                K[sl] = c.jacobian_batch(fb)[0]
        return K

    def drift(self, model: pin.Model, data: pin.Data, *,
              work: LoopWorkspace | None = None) -> np.ndarray:
        """gamma = K_dot v, shape (m,); needs forwardKinematics(q, v, 0) and placements.

        Args:
            work: the caller's scratch arrays (:meth:`workspace`), or None to allocate.
        """
        if not self.rows:
            return np.zeros(0)
        if self._sel is not None:
            acc = np.empty(6 * len(self._frames)) if work is None else work.acc
            cla = pin.getFrameClassicalAcceleration
            for i, f in enumerate(self._frames):
                acc[6 * i:6 * i + 6] = cla(model, data, f, LWA).vector
            g = self._sel @ acc
        else:
            g = np.zeros(self.rows)
        if self._generic:
            fb = self._generic_sampler.from_data(model, data, accelerations=True)
            for c, sl in self._generic:
                g[sl] = c.drift_batch(fb)[0]
        return g

    def substitute_problems(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> list[str]:
        """Every closure's :meth:`~LoopClosure.substitute_problems` at configuration q
        (computed into ``data``): why another engine's constraints in their place
        would differ from them there; one line each."""
        pin.computeJointJacobians(model, data, np.asarray(q, float))
        pin.updateFramePlacements(model, data)
        return [p for c in self.closures for p in c.substitute_problems(model, data)]

    def geometry_problems(self, model: pin.Model, data: pin.Data, q: np.ndarray,
                          where: str) -> list[str]:
        """Every closure's :meth:`~LoopClosure.geometry_problems` at configuration q
        (computed into ``data``); ``where`` names q in the messages."""
        pin.computeJointJacobians(model, data, np.asarray(q, float))
        pin.updateFramePlacements(model, data)
        return [p for c in self.closures for p in c.geometry_problems(model, data, where)]

    def closure_at_row(self, row: int) -> LoopClosure:
        """The closure that owns row ``row`` of the stack."""
        return next(c for c, sl in zip(self.closures, self.slices) if sl.start <= row < sl.stop)
