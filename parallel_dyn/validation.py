"""One validation layer for numbers and arguments, before any arithmetic.

Every physical value that enters parallel_dyn (a URDF mass, a link length of
``generate``, a robot.yaml length, a trajectory sample, an option of the command
line) is checked here: it must be a finite number within a plausible magnitude for
its kind (:data:`BOUNDS`, SI units). Beyond those magnitudes the arithmetic
overflows (a length of 1e308 squared), loses every digit (an inertia of 1e300
beside one of 1e-7) or silently drops the value (urdfdom reads ``mass="nan"`` as
"no inertial"). The bounds are wide enough for any real machine; they are
documented in docs/robustness.md.

The argument helpers (:func:`as_array`, :func:`require_instance`, ...) give the
public Python API the library's own errors instead of a raw TypeError,
IndexError or Boost.Python ArgumentError (or a segfault, for a frame id out of
range).
"""
from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np


from .errors import InvalidArgumentError

#: Largest magnitude accepted per kind of quantity (SI units).
BOUNDS = {
    "length": 1e4,            # [m]: positions, link lengths, sizes, radii
    "angle": 1e4,             # [rad]: rpy angles, joint positions
    "mass": 1e6,              # [kg]
    "inertia": 1e9,           # [kg*m^2]
    "density": 1e5,           # [kg/m^3] (osmium: 2.3e4)
    "section": 1e2,           # [m^2]
    "gravity": 1e3,           # [m/s^2]
    "velocity": 1e6,          # [m/s, rad/s]: task and joint rates
    "acceleration": 1e10,     # [m/s^2, rad/s^2]
    "torque": 1e12,           # [N*m, N]: actuator torques and efforts
    "time": 1e9,              # [s]
    "number": 1e300,          # any other finite value
}
#: Unit of each kind, for messages.
UNITS = {"length": "m", "angle": "rad", "mass": "kg", "inertia": "kg*m^2",
         "density": "kg/m^3", "section": "m^2", "gravity": "m/s^2", "velocity": "m/s or rad/s",
         "acceleration": "m/s^2 or rad/s^2", "torque": "N*m or N", "time": "s", "number": ""}

#: A decimal number as C's strtod and urdfdom read it without loss: no whitespace,
#: no underscores, no hexadecimal, no 'inf'/'nan'.
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")


def strict_float(text: str) -> float | None:
    """The value of a strictly written decimal number, or None.

    ``float()`` accepts ``" 2 "``, ``"1_0"``, ``"infinity"`` and Unicode digits;
    urdfdom does not (it drops the element holding them), so a value read from a
    file must pass this stricter form.
    """
    if not isinstance(text, str) or not _DECIMAL.match(text):
        return None
    return float(text)


def value_problem(value: float, kind: str, *, positive: bool = False,
                  non_negative: bool = False) -> str | None:
    """Why a number is not acceptable as a ``kind`` (None when it is).

    Args:
        value: the number; kind: a key of :data:`BOUNDS`;
        positive / non_negative: also require > 0 / >= 0.
    """
    unit = UNITS[kind]
    if not math.isfinite(value):
        return f"is {value}; it must be a finite number"
    if abs(value) > BOUNDS[kind]:
        return (f"is {value:.6g}, beyond the plausible magnitude of a {kind} "
                f"({BOUNDS[kind]:.0e} {unit}); check the units")
    if positive and not value > 0:
        return f"is {value:.6g}; it must be positive"
    if non_negative and value < 0:
        return f"is {value:.6g}; it must be >= 0"
    return None


def check_number(name: str, value, kind: str = "number", *, positive: bool = False,
                 non_negative: bool = False, error=InvalidArgumentError) -> float:
    """A finite, plausible float, or ``error`` naming ``name`` and the valid range.

    Args:
        name: what the value is, for the message (an option, a key, an argument).
        value: a number (int, float, NumPy scalar); a bool or a string is refused.
        kind: a key of :data:`BOUNDS`.
    Raises:
        error (InvalidArgumentError by default): not a number, not finite, beyond
        the bound of its kind, or of the wrong sign.
    """
    if isinstance(value, bool) or not _is_real(value):
        raise error(f"{name} must be a number [{UNITS[kind] or '-'}], got {value!r}")
    value = float(value)
    why = value_problem(value, kind, positive=positive, non_negative=non_negative)
    if why:
        raise error(f"{name} {why}")
    return value


def _is_real(value) -> bool:
    if isinstance(value, np.generic):
        return bool(np.isrealobj(value)) and np.issubdtype(type(value), np.number)
    return isinstance(value, (int, float))


def check_int(name: str, value, *, minimum: int | None = None, maximum: int | None = None,
              error=InvalidArgumentError) -> int:
    """An integer (not a bool, not a float) in [minimum, maximum]."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise error(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        lo = "" if minimum is None else f">= {minimum}"
        hi = "" if maximum is None else f"<= {maximum}"
        raise error(f"{name} must be an integer {' and '.join(p for p in (lo, hi) if p)}, "
                    f"got {value}")
    return value


def as_array(name: str, value, shape: tuple, kind: str = "number", *,
             error=InvalidArgumentError):
    """A float array of the given shape with finite, plausible entries.

    Args:
        shape: the expected shape; ``None`` in it accepts any length on that axis.
    Raises:
        error: not convertible to floats, wrong shape (both shapes named), or an
        entry that is not finite or beyond the bound of ``kind`` (its index named).
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(f"{name} must be an array of numbers of shape {_shape_text(shape)}, "
                    f"got {type(value).__name__}") from None
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        raise error(f"{name} must have shape {_shape_text(shape)}, got {arr.shape}")
    bad = np.argwhere(~np.isfinite(arr) | (np.abs(arr) > BOUNDS[kind]))
    if bad.size:
        idx = tuple(int(i) for i in bad[0])
        where = f"[{', '.join(map(str, idx))}]" if idx else ""
        raise error(f"{name}{where} {value_problem(float(arr[idx]), kind)}")
    return arr


def _shape_text(shape) -> str:
    return "(" + ", ".join("n" if s is None else str(s) for s in shape) + \
        ("," if len(shape) == 1 else "") + ")"


def require_instance(name: str, value, cls, what: str | None = None) -> None:
    """InvalidArgumentError unless ``value`` is an instance of ``cls``."""
    if not isinstance(value, cls):
        names = " or ".join(c.__name__ for c in (cls if isinstance(cls, tuple) else (cls,)))
        raise InvalidArgumentError(f"{name} must be {what or 'a ' + names}, got "
                                   f"{type(value).__name__}")


def check_choice(name: str, value, choices: Iterable[str]) -> str:
    """``value`` if it is one of ``choices``; InvalidArgumentError listing them otherwise."""
    choices = list(choices)
    if not isinstance(value, str) or value not in choices:
        raise InvalidArgumentError(f"{name} must be one of {', '.join(map(str, choices))}; "
                                   f"got {value!r}")
    return value


def string_tuple(name: str, value, *, single: bool = True) -> tuple[str, ...]:
    """A sequence of names as a tuple (one name alone when ``single``), or
    InvalidArgumentError naming the argument (an int, None, a list holding numbers)."""
    if isinstance(value, str):
        if single:
            return (value,)
        raise InvalidArgumentError(f"{name} must be a sequence of names such as ('a', 'b'), "
                                   f"got the string {value!r}")
    try:
        items = tuple(value)
    except TypeError:
        raise InvalidArgumentError(f"{name} must be a sequence of names, got "
                                   f"{type(value).__name__} {value!r}") from None
    bad = [v for v in items if not isinstance(v, str)]
    if bad:
        raise InvalidArgumentError(f"{name} must hold names (text), got {bad[0]!r} in {value!r}")
    return items


def check_frame_ids(ids: Iterable[int], nframes: int, where: str = "") -> None:
    """InvalidArgumentError unless every frame id is an integer in [0, nframes).

    Pinocchio does not check frame ids: one out of range reaches
    ``pin.updateFramePlacement`` or ``pin.getFrameJacobian`` and crashes the process.
    """
    for f in ids:
        if isinstance(f, bool) or not isinstance(f, (int, np.integer)) or not 0 <= f < nframes:
            loc = f" ({where})" if where else ""
            raise InvalidArgumentError(f"frame id {f!r}{loc} is not a frame of the model: "
                                       f"valid ids are 0..{nframes - 1}")


# -- the arguments of the public API ---------------------------------------------------------

def require_path(name: str, value):
    """A non-empty str or os.PathLike as a Path (bytes, None, numbers refused)."""
    if isinstance(value, bytes) or not isinstance(value, (str, os.PathLike)) or \
            str(value).strip() == "":
        raise InvalidArgumentError(f"{name} must be a non-empty path or name (str or "
                                   f"pathlib.Path), got {value!r}")
    return Path(value)


def require_robot(robot, name: str = "robot") -> None:
    """InvalidArgumentError unless ``robot`` is a ParallelRobot (or a subclass).

    Checked by the class's qualified name, so this foundation module does not import
    the model layer above it.
    """
    if not any(c.__name__ == "ParallelRobot" and c.__module__ == "parallel_dyn.model.robot"
               for c in type(robot).__mro__):
        hint = " (load it first: parallel_dyn.load_robot(name))" if isinstance(robot, str) else ""
        raise InvalidArgumentError(f"{name} must be a ParallelRobot{hint}, got "
                                   f"{type(robot).__name__}")


def require_trajectory(trajectory, name: str = "trajectory") -> None:
    """InvalidArgumentError unless ``trajectory`` has t, x, x_dot and x_ddot arrays (a
    TaskTrajectory or a tracked KinematicTrajectory)."""
    missing = [a for a in ("t", "x", "x_dot", "x_ddot") if not hasattr(trajectory, a)]
    if missing:
        hint = (" (read a CSV with parallel_dyn.load_trajectory_csv, or use "
                "parallel_dyn.reference_spiral())" if isinstance(trajectory, str) else "")
        raise InvalidArgumentError(f"{name} must be a TaskTrajectory (t, x, x_dot, x_ddot) or a "
                                   f"KinematicTrajectory{hint}, got {type(trajectory).__name__}")


def require_callable(name: str, value) -> None:
    """InvalidArgumentError unless ``value`` is None or callable."""
    if value is not None and not callable(value):
        raise InvalidArgumentError(f"{name} must be a callable or None, got {type(value).__name__}")


def configuration(robot, q, name: str = "q"):
    """A configuration of the robot's model as a float array, shape (nq,)."""
    return as_array(name, q, (robot.model.nq,), "angle")


def configurations(robot, Q, name: str = "q"):
    """Configurations, shape (n, nq)."""
    return as_array(name, Q, (None, robot.model.nq), "angle")


def limits_dict(robot, limits, joints=None) -> dict:
    """Validated actuator limits {joint: (lower, upper)} [N*m or N].

    Args:
        joints: the joints that may be limited (default: every actuated joint of the robot).
    Raises:
        InvalidArgumentError: not a mapping, an unknown or unactuated joint, bounds that
        are not two numbers with lower < upper (infinite bounds mean no limit).
    """
    if not isinstance(limits, dict):
        raise InvalidArgumentError(f"limits must map joint names to (lower, upper) [N*m for a "
                                   f"revolute joint, N for a prismatic one], got "
                                   f"{type(limits).__name__}")
    allowed = set(joints) if joints is not None else \
        {j for s in robot.actuation_sets.values() for j in s}
    out = {}
    for j, bounds in limits.items():
        if j not in allowed:
            raise InvalidArgumentError(f"limits: '{j}' is not an actuated joint; actuated: "
                                       f"{', '.join(sorted(allowed))}")
        try:
            lo, hi = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"limits of '{j}' must be (lower, upper) numbers "
                                       f"[{robot.effort_units([j])[j]}], got {bounds!r}") from None
        if math.isnan(lo) or math.isnan(hi) or not lo < hi:
            raise InvalidArgumentError(f"limits of '{j}': lower {lo} must be below upper {hi}")
        out[j] = (lo, hi)
    return out
