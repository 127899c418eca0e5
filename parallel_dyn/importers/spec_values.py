"""Values of a schema-1 robot.yaml read against the tree model: joint coordinates of a
working mode (continuous joints as angles), the task's reference orientation, the
URDF's effort limits as the default actuator limits, and the ``analytic_ik`` block
(docs/robot-format.md)."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..validation import BOUNDS
from ..model.tasks import reference_rotation


def finite_vector(value, n: int, kind: str = "length") -> np.ndarray | None:
    """``value`` as n finite numbers within the plausible magnitude of ``kind``
    (validation.BOUNDS: 1e4 for lengths [m] and angles [rad]), or None."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
    ok = arr.shape == (n,) and np.all(np.isfinite(arr)) and \
        np.all(np.abs(arr) <= BOUNDS[kind])
    return arr if ok else None


#: Pinocchio's joint models of URDF joint types whose coordinates are not one number each,
#: and what a working-mode configuration gives for them (docs/robot-format.md).
UNIT_COMPLEX_JOINTS = ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
                       "JointModelRevoluteUnboundedUnaligned")


def joint_coordinates(jm, value) -> np.ndarray | str:
    """The coordinates (nq,) of one joint from a robot.yaml value, or what is wrong.

    A ``continuous`` joint (Pinocchio: nq = 2, the unit complex (cos, sin) of its angle)
    takes its angle [rad], or the pair [cos, sin] when it is a unit vector (to 1e-9).
    Every other joint takes its nq numbers (one for revolute and prismatic).

    Returns:
        the coordinates, or a message (beginning with a verb) naming the fix.
    """
    unbounded = jm.shortname() in UNIT_COMPLEX_JOINTS
    if unbounded:
        if not isinstance(value, (list, tuple)):
            angle = finite_vector(np.atleast_1d(value), 1) if not isinstance(value, (str, dict)) else None
            if angle is None:
                return f"is continuous: give its angle [rad] (one finite number), got {value!r}"
            return np.array([np.cos(angle[0]), np.sin(angle[0])])
        pair = finite_vector(value, 2)
        if pair is None or abs(float(np.hypot(*pair)) - 1.0) > 1e-9:
            return (f"is continuous, which Pinocchio stores as (cos, sin) of its angle: give the "
                    f"angle [rad] (e.g. 0.5), or [cos, sin] with cos^2 + sin^2 = 1; got {value!r}")
        return pair / np.hypot(*pair)
    vals = finite_vector(np.atleast_1d(value), jm.nq) if not isinstance(value, (str, dict)) else None
    if vals is None:
        kind = {7: " (a floating joint: [x, y, z, qx, qy, qz, qw], unit quaternion)",
                4: " (a planar joint: [x, y, cos, sin] of its angle)"}.get(jm.nq, "")
        return (f"needs {jm.nq} finite number(s) of magnitude at most 1e4 [rad or m]{kind}, "
                f"got {value!r}")
    return vals


def task_reference(value, problems: list[str]) -> np.ndarray | None:
    """R_ref of ``end_effector.reference`` (roll, pitch, yaw [rad]), or None (world axes)."""
    if value is None:
        return None
    rpy = finite_vector(value, 3) if not isinstance(value, (str, dict)) else None
    if rpy is None:
        problems.append(f"end_effector.reference must be 3 numbers, the roll, pitch and yaw "
                        f"[rad] of the orientation rotation coordinates are measured from; got "
                        f"{value!r}")
        return None
    return reference_rotation(rpy)


def urdf_effort_limits(model: pin.Model, joints) -> dict[str, tuple[float, float]]:
    """{joint: (-E, E)} [N*m or N] for the one-dof joints whose URDF <limit> gives a
    finite effort E > 0 (Pinocchio's ``model.effortLimit``; inf without a <limit>)."""
    out = {}
    for j in sorted(joints):
        e = float(model.effortLimit[model.joints[model.getJointId(j)].idx_v])
        if np.isfinite(e) and e > 0:
            out[j] = (-e, e)
    return out


def analytic_problems(an: dict, joints: list[str]) -> list[str]:
    """Problems of an ``analytic_ik: {type: planar_rr_chains, ...}`` block."""
    problems = []
    chains = an.get("chains")
    if not isinstance(chains, list) or not chains:
        return ["analytic_ik.chains must be a non-empty list of {proximal, distal, pivot, l1, l2, sign}"]
    for k, ch in enumerate(chains):
        where = f"analytic_ik.chains[{k}]"
        if not isinstance(ch, dict):
            problems.append(f"{where} must be a mapping {{proximal, distal, pivot, l1, l2, sign}}")
            continue
        for key in ("proximal", "distal"):
            if ch.get(key) not in joints:
                problems.append(f"{where}: unknown joint {ch.get(key)!r}; joints: {', '.join(joints)}")
        if finite_vector(ch.get("pivot"), 2) is None:
            problems.append(f"{where}: 'pivot' must be 2 finite numbers of magnitude at most 1e4 [m]")
        for key in ("l1", "l2"):
            v = finite_vector([ch.get(key)], 1) if not isinstance(ch.get(key), (list, dict, str)) else None
            if v is None or not v[0] > 0:
                problems.append(f"{where}: '{key}' must be a positive length of at most 1e4 m")
        if ch.get("sign") not in (1, -1):
            problems.append(f"{where}: 'sign' must be 1 or -1")
    for j in an.get("point_joints", []) or []:
        if j not in joints:
            problems.append(f"analytic_ik.point_joints: unknown joint {j!r}")
    return problems


#: Gravity of an imported model whose description names none [m/s^2].
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)


def gravity_vector(spec: dict, problems: list[str]) -> np.ndarray:
    """The ``gravity`` entry of a robot.yaml [m/s^2], shape (3,) (default: -9.81 along z).

    A malformed value appends a problem to ``problems`` and gives the default.
    """
    g = spec.get("gravity", list(DEFAULT_GRAVITY))
    try:
        return np.asarray(g, float).reshape(3)
    except (TypeError, ValueError):
        problems.append(f"'gravity' must be 3 numbers [m/s^2], got {g!r}")
        return np.array(DEFAULT_GRAVITY)
