"""The loop-closure base class: what every closure type provides.

A closure binds frame A (on body a) to frame B (on body b). Conventions (world
axes, SI):

- residual ``phi(q)`` [m, rad], shape (rows,);
- Jacobian ``K`` with ``phi_dot = K v``, shape (rows, nv) (for rotation rows written
  with ``log3``, ``K`` is the Newton Jacobian, exact on the constraint manifold);
- drift ``gamma = K_dot v`` so that ``K a + gamma = 0`` on the manifold;
- multipliers ``lam`` such that ``M a + h = S^T tau + K^T lam``: the loop applies
  the wrench ``W lam`` on body a, with its moment about frame A's origin, and the
  opposite wrench (same point) on body b. ``W`` (6, rows) maps ``lam`` to (force [N],
  torque [N*m]) in world axes.

The mathematics is written once per type, vectorised over samples, on a
:class:`~parallel_dyn.model.frames.FrameBatch` (the ``*_batch`` methods). A type whose
rows are a constant combination of the two frames' world-aligned Jacobians
(``K = S (J_a - J_b)``, ``gamma = S (acc_a - acc_b)``) declares that matrix ``S`` as
its :attr:`~LoopClosure.selector`; the base class then derives the Jacobian and the
drift from it, and :class:`~parallel_dyn.model.closures.constraints.LoopConstraints`
evaluates all such closures of a robot with one matrix product.

Capabilities other layers ask for, instead of type names:

- :attr:`needs_rotations`, :attr:`needs_angular_velocity`,
  :attr:`needs_linear_velocity`: what the frame batch must hold;
- :attr:`as_point` with :meth:`substitute_problems`: whether a 3-D point
  coincidence of the two origins (Pinocchio's CONTACT_3D) may stand in for the
  closure, and why not at a given configuration;
- :meth:`mujoco_equalities`: the MuJoCo equality constraints that express it
  (see :mod:`parallel_dyn.model.closures.equalities`), or None with
  :attr:`mujoco_note` saying why none do;
- :meth:`compiled_form`: its code and data for the C++ kernels (src/closures.hpp),
  or None when they have no counterpart of its mathematics (every compiled path then
  says so once and computes in Python).

A new type is one module with a subclass and one line in
:mod:`parallel_dyn.model.closures.registry`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np
import pinocchio as pin

from ..frames import FrameBatch, FrameSampler
from ...validation import BOUNDS  # plausible magnitude: no overflow in the norm
from ...tolerances import CLOSURE_ANGLE_TOL, CLOSURE_MEET_TOL


class ClosureFrames(NamedTuple):
    """The fields every closure has, validated by the robot.yaml reader.

    Attributes:
        name: loop name; frame_a, frame_b: frame names; frame_a_id, frame_b_id:
        Pinocchio frame ids; joint_a, joint_b: the joints whose bodies carry them.
    """

    name: str
    frame_a: str
    frame_b: str
    frame_a_id: int
    frame_b_id: int
    joint_a: int
    joint_b: int


def unit_vector(value, where: str, key: str, problems: list[str]) -> np.ndarray | None:
    """``value`` as a unit 3-vector, or None with a problem appended (robot.yaml fields)."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        v = None
    if v is None or v.shape != (3,) or not np.all(np.isfinite(v)) or \
            np.abs(v).max() > BOUNDS["length"] or np.linalg.norm(v) < 1e-12:
        problems.append(f"{where}: '{key}' must be a non-zero 3-vector, got {value!r}")
        return None
    return v / np.linalg.norm(v)


@dataclass
class LoopClosure:
    """One loop closure (the base class of every type; see the module docstring).

    Attributes:
        name: user name of the loop; kind: the type's registry name (``type`` in
        robot.yaml); frame_a, frame_b: frame names; frame_a_id, frame_b_id: Pinocchio
        frame ids; joint_a, joint_b: the joints whose bodies carry the frames;
        rows: number of rows (set by each type).
    """

    name: str
    kind: str
    frame_a: str
    frame_b: str
    frame_a_id: int
    frame_b_id: int
    joint_a: int
    joint_b: int

    #: The type's name in robot.yaml and in the registry.
    type_name: ClassVar[str] = ""
    #: Rows of the type (a type whose row count depends on its data sets ``rows`` itself).
    ROWS: ClassVar[int] = 0
    #: Extra robot.yaml fields the type reads (besides name, frame_a, frame_b, type).
    spec_keys: ClassVar[tuple[str, ...]] = ()
    #: The frame batch must hold rotations / angular velocities / linear velocities.
    needs_rotations: ClassVar[bool] = False
    needs_angular_velocity: ClassVar[bool] = False
    needs_linear_velocity: ClassVar[bool] = False
    #: A 3-D point coincidence of the two frames' origins may stand in for this closure
    #: (where :meth:`substitute_problems` finds nothing).
    as_point: ClassVar[bool] = False
    #: The residual is ``S[:, :3] (p_a - p_b)`` (linear in the origins; needs ``selector``).
    linear_residual: ClassVar[bool] = False
    #: Why MuJoCo cannot express the closure, when :meth:`mujoco_equalities` is None.
    mujoco_note: ClassVar[str] = ""

    def __post_init__(self) -> None:
        if self.type_name and self.kind != self.type_name:
            raise ValueError(f"{type(self).__name__} has kind {self.type_name!r}, "
                             f"got {self.kind!r}")
        self.rows = self.ROWS
        self._sampler: FrameSampler | None = None

    # -- reading robot.yaml -----------------------------------------------------------
    @classmethod
    def from_spec(cls, spec: dict, frames: ClosureFrames) -> tuple[LoopClosure | None, list[str]]:
        """Build the closure from its robot.yaml entry, validating the type's own fields.

        Args:
            spec: the loop's mapping (``name``, ``frame_a``, ``frame_b``, ``type`` and
                the fields in :attr:`spec_keys`); frames: the validated common fields.
        Returns:
            (closure, problems): the closure is None when a problem was found; each
            problem is one line naming the loop, the field and what is valid.
        """
        problems: list[str] = []
        fields = cls.parse_fields(spec, f"loop '{frames.name}'", problems)
        if problems:
            return None, problems
        return cls(frames.name, cls.type_name, frames.frame_a, frames.frame_b, frames.frame_a_id,
                   frames.frame_b_id, frames.joint_a, frames.joint_b, **fields), []

    @classmethod
    def parse_fields(cls, spec: dict, where: str, problems: list[str]) -> dict:
        """The type's own constructor fields from a robot.yaml entry; problems appended."""
        return {}

    def to_spec(self) -> dict:
        """The closure as a robot.yaml ``loops`` entry (what :meth:`from_spec` reads back):
        name, type, frame_a, frame_b and the type's own fields (numbers as lists)."""
        out = {"name": self.name, "type": self.kind, "frame_a": self.frame_a,
               "frame_b": self.frame_b}
        for key in self.spec_keys:
            value = getattr(self, key)
            if value is not None:
                out[key] = np.asarray(value, float).tolist()
        return out

    # -- the mathematics, vectorised ----------------------------------------------------
    @property
    def selector(self) -> np.ndarray | None:
        """S, shape (rows, 6): K = S (J_a - J_b), gamma = S (acc_a - acc_b) at every
        configuration (world-aligned Jacobians and classical accelerations); None when
        the rows are not such a constant combination."""
        return None

    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        """phi, shape (n, rows) [m, rad]."""
        if not self.linear_residual:
            raise NotImplementedError(f"{type(self).__name__} defines no residual")
        dp = fb.col("p", self.frame_a_id) - fb.col("p", self.frame_b_id)
        return dp @ self.selector[:, :3].T

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """K, shape (n, rows, nv)."""
        S = self.selector
        if S is None:
            raise NotImplementedError(f"{type(self).__name__} defines no Jacobian")
        dJ = fb.col("J", self.frame_a_id) - fb.col("J", self.frame_b_id)
        return np.einsum("ri,nix->nrx", S, dJ)

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        """gamma = K_dot v, shape (n, rows)."""
        S = self.selector
        if S is None:
            raise NotImplementedError(f"{type(self).__name__} defines no drift")
        return (fb.col("acc", self.frame_a_id) - fb.col("acc", self.frame_b_id)) @ S.T

    def wrench_map_batch(self, fb: FrameBatch) -> np.ndarray:
        """W, shape (n, 6, rows): lam -> (force, torque about frame A's origin) on body a."""
        S = self.selector
        if S is None:
            raise NotImplementedError(f"{type(self).__name__} defines no wrench map")
        n = fb.p.shape[0] if fb.p is not None else fb.J.shape[0]
        return np.broadcast_to(S.T, (n, 6, self.rows)).copy()

    # -- capabilities ---------------------------------------------------------------------
    def compiled_form(self) -> tuple[int, np.ndarray | None, int, np.ndarray | None] | None:
        """How the compiled kernels know this closure: ``(code, E, r, B)`` with code the
        ClosureKind of src/closures.hpp (0-7), E (3, 2) the planar basis of code 0 (else
        None), r the rows of a subspace closure (codes 6, 7; else 0) and B at most 36
        numbers of the type's data (src/closures.hpp says what each code reads; None
        when it reads none). None: the C++ has no counterpart of this type's
        mathematics, and the compiled paths leave it to Python. A subclass that changes
        the mathematics must return None (or its own form)."""
        return None

    def substitute_problems(self, model: pin.Model, data: pin.Data) -> list[str]:
        """Why the constraints another engine puts in this closure's place (a 3-D point
        for :attr:`as_point`, MuJoCo's equalities) would differ from it at the
        configuration in ``data`` (placements and joint Jacobians computed); one line
        each, empty when they agree."""
        return []

    def geometry_problems(self, model: pin.Model, data: pin.Data, where: str) -> list[str]:
        """Why the type's geometric precondition fails at the configuration in ``data``
        (frame placements and joint Jacobians computed), one line each naming the angle
        or distance and its tolerance; ``where`` names the configuration. Empty when it
        holds or the type has none (``point``)."""
        return []

    def _rotation_problem(self, angle: float, target: float, what: str, where: str,
                          fix: str) -> list[str]:
        """The line of an orientation precondition: ``angle`` must be ``target`` [rad]."""
        if abs(angle - target) <= CLOSURE_ANGLE_TOL:
            return []
        return [f"loop '{self.name}' ({self.kind}): {what} at {np.degrees(angle):.6g} deg at "
                f"{where}, where its frames meet; it must be {np.degrees(target):g} deg "
                f"(error {abs(angle - target):.3g} rad, CLOSURE_ANGLE_TOL = "
                f"{CLOSURE_ANGLE_TOL:g} rad): {fix}"]

    def _frames_meet(self, data: pin.Data, axis: np.ndarray | None = None) -> bool:
        """Frame B's origin on frame A's (or on the line through it along ``axis``, frame
        A's axes) within CLOSURE_MEET_TOL: the joint drawn assembled."""
        Ma, Mb = data.oMf[self.frame_a_id], data.oMf[self.frame_b_id]
        d = Ma.rotation.T @ (Mb.translation - Ma.translation)
        if axis is not None:
            d = d - axis * (axis @ d)
        return bool(np.linalg.norm(d) <= CLOSURE_MEET_TOL)

    def _relative_angle(self, data: pin.Data) -> float:
        """The rotation angle of frame B relative to frame A [rad]."""
        Ma, Mb = data.oMf[self.frame_a_id], data.oMf[self.frame_b_id]
        return float(np.linalg.norm(pin.log3(Ma.rotation.T @ Mb.rotation)))

    def mujoco_equalities(self, *, lever: float) -> list | None:
        """The MuJoCo equality constraints that express this closure, or None.

        Args:
            lever: length [m] for the points the equalities may place along the
                frames' axes (see :mod:`parallel_dyn.model.closures.equalities`).
        """
        return None

    def mujoco_auxiliary(self, fb: FrameBatch, *, jacobian: bool = False, drift: bool = False):
        """Coordinates of the joints :meth:`mujoco_equalities` adds to MuJoCo's model
        (an auxiliary body's slide, for instance), as functions of the tree's state.

        Returns:
            (values (n, k) [m or rad], d values/dq (n, k, nv) if ``jacobian``, their drift
            (n, k) if ``drift``), or None when the closure adds no joint.
        """
        return None

    # -- one configuration, read from pin.Data --------------------------------------------
    @property
    def sampler(self) -> FrameSampler:
        """The sampler of this closure's two frames."""
        if self._sampler is None:
            self._sampler = FrameSampler([self.frame_a_id, self.frame_b_id],
                                         rotations=self.needs_rotations,
                                         angular_velocity=self.needs_angular_velocity,
                                         linear_velocity=self.needs_linear_velocity)
        return self._sampler

    def residual(self, data: pin.Data) -> np.ndarray:
        """phi(q), shape (rows,); needs frame placements of the current q."""
        return self.residual_batch(self.sampler.from_data(None, data))[0]

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """K, shape (rows, nv); needs computeJointJacobians and frame placements."""
        return self.jacobian_batch(self.sampler.from_data(model, data, jacobians=True))[0]

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """gamma = K_dot v, shape (rows,); needs forwardKinematics(q, v, 0) and placements."""
        return self.drift_batch(self.sampler.from_data(model, data, accelerations=True))[0]

    def wrench_map(self, data: pin.Data) -> np.ndarray:
        """W, shape (6, rows), at the current placements."""
        return self.wrench_map_batch(self.sampler.from_data(None, data))[0]
