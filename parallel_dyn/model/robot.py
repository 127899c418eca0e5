"""The ParallelRobot: an open-tree Pinocchio model plus its loop closures.

A loaded robot is immutable and may be shared by threads: its fields cannot be
reassigned (``dataclasses.replace`` makes a changed copy) and its dictionaries are
read-only views. The Pinocchio ``Data`` that the computations write into is not part
of the robot's state: ``robot.data`` is a workspace of the calling thread, created on
first use, so two threads never write into the same ``Data`` (the pattern of pink's
``Configuration``: the model apart from what it is evaluated at). ``robot.model``
is a ``pin.Model``, which Python cannot freeze: treat it as read-only.
"""
from __future__ import annotations

import threading
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from .closures import LoopConstraints
from .friction import JointFriction
from ..errors import UnknownNameError
from .tasks import TaskMap
from .frames import FrameSampler
from ..validation import check_frame_ids, InvalidArgumentError, require_instance, string_tuple
from ..units import effort_unit, joint_kind


@dataclass(frozen=True)
class WorkingMode:
    """A working mode (assembly branch): a configuration guess and where it holds.

    Attributes:
        name: mode name; q_guess: configuration guess, shape (nq,) (once loaded: the
        assembled configuration); task: task coordinates near which the guess
        assembles, shape (n_task,) or None; guess: the configuration robot.yaml
        declared, shape (nq,), when it declared one (kept after assembly, to tell a
        branch jump); branch: the branch requirement ({'max_jump': X, 'signs':
        {joint: 1 or -1}}, see :mod:`parallel_dyn.kinematics.branches`) or None.
    """

    name: str
    q_guess: np.ndarray
    task: np.ndarray | None = None
    guess: np.ndarray | None = None
    branch: dict | None = None


#: Fields held as read-only mappings (given as dicts, exposed as MappingProxyType).
_MAPPINGS = ("actuation_sets", "working_modes", "limits", "meta")


@dataclass(frozen=True, eq=False)
class ParallelRobot:
    """A parallel mechanism: open tree, loop closures, actuation and end effector.

    Attributes:
        name: robot name; model: Pinocchio model of the open tree (SI units);
        loops: the loop-closure constraints (m rows in all);
        actuation_sets: named tuples of actuated joint names (first is the default);
        passive_joints: joints whose reaction forces are reported and minimised;
        task: the end-effector task map; working_modes: named assembly branches;
        limits: actuator effort limits {joint: (lower, upper)} [N*m or N];
        analytic_ik: optional closed-form description (see ``analytic``);
        folder: the robot folder it was loaded from; meta: free-form metadata;
        friction: the joints' friction (robot.yaml ``friction``,
        :class:`~parallel_dyn.model.friction.JointFriction`) or None: inverse dynamics
        adds it to the tree's generalized forces, simulation subtracts it.
    """

    name: str
    model: pin.Model
    loops: LoopConstraints
    actuation_sets: dict[str, tuple[str, ...]]
    passive_joints: tuple[str, ...]
    task: TaskMap
    working_modes: dict[str, WorkingMode]
    limits: dict[str, tuple[float, float]] = field(default_factory=dict)
    analytic_ik: dict | None = None
    folder: Path | None = None
    meta: dict = field(default_factory=dict)
    visual_model: object | None = None
    friction: JointFriction | None = None

    def __post_init__(self) -> None:
        self._validate()
        for name in _MAPPINGS:
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))
        object.__setattr__(self, "_local", threading.local())
        object.__setattr__(self, "frame_sampler", FrameSampler(
            self.loops.frame_ids + list(getattr(self.task, "frame_ids", [self.task.frame_id])),
            rotations=self.loops.rotational or self.task.needs_rotation,
            # rotation coordinates' drift reads the frame's angular velocity
            angular_velocity=self.loops.needs_angular_velocity or self.task.needs_rotation,
            linear_velocity=self.loops.needs_linear_velocity))

    def _validate(self) -> None:
        """The parts must fit the model: a frame id out of range would reach
        ``pin.updateFramePlacement`` and crash the process (issue 9)."""
        require_instance("model", self.model, pin.Model, "a pinocchio.Model")
        require_instance("loops", self.loops, LoopConstraints, "a LoopConstraints")
        require_instance("task", self.task, TaskMap, "a TaskMap")
        nframes = self.model.nframes
        check_frame_ids(getattr(self.task, "frame_ids", [self.task.frame_id]), nframes,
                        f"the task frame '{self.task.frame}'")
        check_frame_ids(self.loops.frame_ids, nframes, "a loop closure frame")
        for c in getattr(self.loops, "closures", ()):
            for attr in ("joint_a", "joint_b"):
                j = getattr(c, attr, 0)
                if not 0 <= int(j) < self.model.njoints:
                    raise InvalidArgumentError(f"loop '{c.name}': {attr} {j} is not a joint id "
                                               f"of the model (0..{self.model.njoints - 1})")
        if not isinstance(self.actuation_sets, Mapping) or not self.actuation_sets:
            raise InvalidArgumentError("actuation_sets must map set names to joint names")
        names = set(self.model.names[1:])
        for sname, joints in self.actuation_sets.items():
            unknown = [j for j in joints if j not in names]
            if unknown or isinstance(joints, str):
                raise UnknownNameError("joint", str(unknown[0] if unknown else joints), names,
                                       where=f"actuation set '{sname}'")
        if self.friction is not None:
            require_instance("friction", self.friction, JointFriction, "a JointFriction")
            if self.friction.nv != self.model.nv:
                raise InvalidArgumentError(f"friction is for nv = {self.friction.nv}, the "
                                           f"model has nv = {self.model.nv}")
        for mode in self.working_modes.values():
            if np.shape(mode.q_guess) != (self.model.nq,):
                raise InvalidArgumentError(f"working mode '{mode.name}': q_guess must have shape "
                                           f"({self.model.nq},), got {np.shape(mode.q_guess)}")

    @property
    def data(self) -> pin.Data:
        """The calling thread's Pinocchio workspace for ``model`` (created on first use).

        Computations write their intermediate results here; each thread has its own.
        """
        data = getattr(self._local, "data", None)
        if data is None:
            data = self.model.createData()
            self._local.data = data
        return data

    def new_data(self) -> pin.Data:
        """A fresh Pinocchio workspace for ``model``, owned by the caller."""
        return self.model.createData()

    def __reduce__(self):
        """Pickle the fields only (the per-thread workspaces are not state)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in _MAPPINGS:
            values[name] = dict(values[name])
        return (_rebuild, (type(self), values))

    # -- names and indices ------------------------------------------------------------
    @property
    def joint_names(self) -> list[str]:
        """Names of the tree's joints (excluding the universe), in model order."""
        return list(self.model.names[1:])

    @property
    def dof(self) -> int:
        """Mobility of the closed mechanism = number of task coordinates."""
        return self.task.size

    def joint_id(self, name: str) -> int:
        """Pinocchio joint id of a joint name, with a clear error for unknown names."""
        if not isinstance(name, str) or not self.model.existJointName(name):
            raise UnknownNameError("joint", str(name), self.joint_names, where=f"robot '{self.name}'")
        return self.model.getJointId(name)

    def v_index(self, name: str) -> int:
        """Index in v of a one-dof joint."""
        return self.model.joints[self.joint_id(name)].idx_v

    def joint_kind(self, name: str) -> str | None:
        """'revolute', 'prismatic' (one-dof joints) or None, from the joint's Pinocchio
        model (:func:`parallel_dyn.units.joint_kind`)."""
        return joint_kind(self.model.joints[self.joint_id(name)].shortname())

    def effort_units(self, joints=None) -> dict[str, str]:
        """{joint: 'N*m' or 'N'}: the unit of each joint's effort (torque of a revolute
        joint, force of a prismatic one), for ``joints`` (default: every joint of an
        actuation set). The one place outputs ask for an actuator's unit."""
        if joints is None:
            joints = dict.fromkeys(j for s in self.actuation_sets.values() for j in s)
        return {j: effort_unit(self.model.joints[self.joint_id(j)].shortname()) for j in joints}

    def actuation(self, set_name: str | None = None) -> tuple[str, ...]:
        """Joint names of an actuation set (default: the first declared)."""
        return self._named("actuation set", self.actuation_sets, set_name)

    def actuation_name(self, kind: str) -> str:
        """Name of the robot's non-redundant or redundant actuation set.

        Args:
            kind: 'non_redundant' (as many actuators as DOF) or 'redundant' (more).
                  A robot with no redundant set falls back to its non-redundant one.
        """
        n = self.dof
        square = [k for k, v in self.actuation_sets.items() if len(v) == n]
        over = [k for k, v in self.actuation_sets.items() if len(v) > n]
        if kind == "redundant" and over:
            return over[0]
        if square:
            return square[0]
        return next(iter(self.actuation_sets))

    def joint_positions(self, q: np.ndarray, joints: tuple[str, ...]) -> np.ndarray:
        """Positions of one-dof joints in configuration q [rad or m], shape (n,).

        A continuous joint (nq = 2: cos, sin) gives its angle atan2(sin, cos) in (-pi, pi].
        """
        out = np.empty(len(joints))
        for k, j in enumerate(joints):
            jm = self.model.joints[self.joint_id(j)]
            out[k] = q[jm.idx_q] if jm.nq == 1 else np.arctan2(q[jm.idx_q + 1], q[jm.idx_q])
        return out

    def with_joint_positions(self, q: np.ndarray, joints: tuple[str, ...],
                             values: np.ndarray) -> np.ndarray:
        """A copy of q with one-dof joints set to ``values`` [rad or m], shape (n,)."""
        q = np.array(q, float)
        for j, val in zip(joints, np.asarray(values, float)):
            jm = self.model.joints[self.joint_id(j)]
            if jm.nq == 1:
                q[jm.idx_q] = val
            else:
                q[jm.idx_q: jm.idx_q + 2] = np.cos(val), np.sin(val)
        return q

    def selection(self, joints: tuple[str, ...]) -> np.ndarray:
        """Selection matrix S, shape (n_act, nv), with tau_tree = S^T tau."""
        joints = string_tuple("joints", joints, single=False)
        S = np.zeros((len(joints), self.model.nv))
        for k, j in enumerate(joints):
            S[k, self.v_index(j)] = 1.0
        return S

    def working_mode(self, name: str | None = None) -> WorkingMode:
        """A working mode by name (default: the first declared)."""
        return self._named("working mode", self.working_modes, name)

    def _named(self, what: str, table: dict, name: str | None):
        """``table[name]``, the first entry when name is None; an unknown name raises
        UnknownNameError naming ``what`` and the valid names."""
        if name is None:
            return next(iter(table.values()))
        if name not in table:
            raise UnknownNameError(what, name, table, where=f"robot '{self.name}'")
        return table[name]

    def summary(self) -> dict:
        """Catalog metadata: dof, loops, rows, actuation sets, sizes, source."""
        return {
            "name": self.name,
            "dof": self.dof,
            "nq": self.model.nq,
            "nv": self.model.nv,
            "joints": self.model.njoints - 1,
            "loops": len(self.loops.closures),
            "constraint_rows": self.loops.rows,
            "actuation_sets": {k: list(v) for k, v in self.actuation_sets.items()},
            "end_effector": {"frame": self.task.frame, "coordinates": self.task.coordinates},
            "source": self.meta.get("source", ""),
            "license": self.meta.get("license", ""),
        }


def _rebuild(cls, values: dict) -> "ParallelRobot":
    """Unpickle a robot (see :meth:`ParallelRobot.__reduce__`)."""
    return cls(**values)
