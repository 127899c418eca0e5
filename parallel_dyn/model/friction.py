"""Joint friction: the one model of friction of the library.

Every one-dof joint of the tree (actuated or passive) may have a viscous coefficient
``fv`` [N*m*s/rad, or N*s/m for a prismatic joint] and a Coulomb level ``fc`` [N*m or
N]; an actuated joint may also have a constant offset ``off`` [N*m or N]. The
generalized force the joint's friction takes from the motion (so that the actuators
must supply it, on top of the rigid-body terms) is::

    f_j(v_j) = fv_j v_j + fc_j sign(v_j) + off_j

with ``sign`` 0 for ``|v_j| <= tolerances.COULOMB_DEADBAND`` (the regressor's
convention, :mod:`parallel_dyn.identification.regressor`: the same f is the regressor's
friction columns times the friction parameters). Where it enters:

- inverse dynamics: ``S^T tau + K^T lam = rnea(q, v, a) + f(v)``: the friction of
  every joint of the tree is added to RNEA's generalized forces before the loop
  projection (so ``N tau = G^T (b + f)``; a passive joint's friction is carried by
  the actuators through the loops);
- simulation: ``M a + h = S^T tau - f(v) + K^T lam``;
- an offset is what a motor's torque reading adds to the torque it applies
  (``tau_reading = tau + off``): inverse dynamics gives the readings, a simulation
  takes them.

Friction power: ``f(v) . v = sum_j fv_j v_j^2 + fc_j |v_j| + off_j v_j`` [W]; the
viscous and Coulomb parts dissipate (``fv, fc >= 0``), the offsets are a constant
torque (they do work, they do not dissipate).

robot.yaml (docs/robot-format.md)::

    friction:
      A1: {viscous: 0.02, coulomb: 0.01, offset: 0.005}
      B1: {viscous: 0.001}
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..tolerances import COULOMB_DEADBAND
from ..validation import BOUNDS

#: The keys of one joint's entry in robot.yaml's ``friction`` section.
FRICTION_KEYS = ("viscous", "coulomb", "offset")


def coulomb_sign(v: np.ndarray) -> np.ndarray:
    """sign(v), 0 where ``|v| <= COULOMB_DEADBAND``; same shape as v."""
    v = np.asarray(v, float)
    return np.where(np.abs(v) > COULOMB_DEADBAND, np.sign(v), 0.0)


@dataclass(frozen=True, eq=False)
class JointFriction:
    """The friction of a robot's joints (see the module docstring).

    Attributes:
        joints: the joints with friction (nf), model order; v_index: their index in v,
        shape (nf,); nv: the tree's velocity size; viscous [N*m*s/rad or N*s/m],
        coulomb [N*m or N], offset [N*m or N]: shape (nf,) each.
    """

    joints: tuple[str, ...]
    v_index: np.ndarray
    nv: int
    viscous: np.ndarray
    coulomb: np.ndarray
    offset: np.ndarray

    def __post_init__(self) -> None:
        for name in ("v_index", "viscous", "coulomb", "offset"):
            arr = np.array(getattr(self, name), dtype=int if name == "v_index" else float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def joint_forces(self, vj: np.ndarray) -> np.ndarray:
        """f of the friction joints for their velocities vj, shape (..., nf) [N*m or N]."""
        vj = np.asarray(vj, float)
        return self.viscous * vj + self.coulomb * coulomb_sign(vj) + self.offset

    def generalized_forces(self, v: np.ndarray) -> np.ndarray:
        """f(v) on the tree's coordinates for velocities v (..., nv): shape (..., nv),
        zero on the joints without friction."""
        v = np.asarray(v, float)
        out = np.zeros(v.shape[:-1] + (self.nv,))
        out[..., self.v_index] = self.joint_forces(v[..., self.v_index])
        return out

    def power(self, v: np.ndarray) -> np.ndarray:
        """Friction power f(v) . v [W] for velocities v (..., nv): shape (...,)."""
        vj = np.asarray(v, float)[..., self.v_index]
        return np.sum(self.joint_forces(vj) * vj, axis=-1)

    def to_spec(self) -> dict:
        """The robot.yaml ``friction`` section of this friction (zero terms left out)."""
        out = {}
        for k, j in enumerate(self.joints):
            entry = {key: float(getattr(self, key)[k]) for key in FRICTION_KEYS
                     if getattr(self, key)[k] != 0.0}
            if entry:
                out[j] = entry
        return out


def friction_from_values(model, values: Mapping[str, Mapping[str, float]]) -> JointFriction | None:
    """A :class:`JointFriction` of ``{joint: {viscous, coulomb, offset}}`` on a Pinocchio
    model (values already validated: :func:`friction_problems`); None when every value
    is zero or none is given."""
    joints = [model.names[j] for j in range(1, model.njoints) if model.names[j] in values]
    if not any(float(v) != 0.0 for j in joints for v in values[j].values()):
        return None
    col = {key: [float(values[j].get(key, 0.0)) for j in joints] for key in FRICTION_KEYS}
    return JointFriction(tuple(joints), [model.joints[model.getJointId(j)].idx_v for j in joints],
                         model.nv, col["viscous"], col["coulomb"], col["offset"])


def friction_problems(section, model, actuated: set[str]) -> list[str]:
    """What is wrong with a robot.yaml ``friction`` section (empty list: valid).

    Args:
        section: the section as read; model: the tree; actuated: the joints of every
            actuation set (the only ones that may have an offset).
    """
    if section is None:
        return []
    if not isinstance(section, Mapping):
        return ["'friction' must map joint names to {viscous: FV, coulomb: FC, offset: OFF}"]
    problems = []
    one_dof = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv == 1]
    for joint, entry in section.items():
        where = f"friction of '{joint}'"
        if not isinstance(joint, str) or not model.existJointName(joint):
            problems.append(f"friction: unknown joint {joint!r}; joints with friction: "
                            f"{', '.join(one_dof)}")
            continue
        if joint not in one_dof:
            problems.append(f"{where}: the joint has {model.joints[model.getJointId(joint)].nv} "
                            "dofs; friction is for one-dof joints (revolute, prismatic, "
                            "continuous)")
            continue
        if not isinstance(entry, Mapping) or not entry:
            problems.append(f"{where}: expected a mapping of {', '.join(FRICTION_KEYS)}")
            continue
        unknown = sorted(str(k) for k in set(entry) - set(FRICTION_KEYS))
        if unknown:
            problems.append(f"{where}: unknown key(s) {unknown}; valid: {', '.join(FRICTION_KEYS)}")
        for key in FRICTION_KEYS:
            if key not in entry:
                continue
            value = entry[key]
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
                and np.isfinite(value) and abs(value) <= BOUNDS["torque"]
            if not ok:
                problems.append(f"{where}: {key} must be a finite number of magnitude at most "
                                f"1e12, got {value!r}")
            elif key != "offset" and value < 0:
                problems.append(f"{where}: {key} is {value!r}; friction dissipates: viscous "
                                "and coulomb must be >= 0")
        if "offset" in entry and joint not in actuated:
            problems.append(f"{where}: an offset is for an actuated joint (a motor's torque "
                            f"reading); actuated: {', '.join(sorted(actuated))}")
    return problems
