"""Exceptions of parallel_dyn.

Every error a user can cause derives from :class:`ParallelDynError`; the CLI turns
them into a one-paragraph message and a non-zero exit, never a traceback. Each
subclass carries the data that failed so that scripts can react to it.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


class ParallelDynError(Exception):
    """Base class of every error raised on purpose by parallel_dyn."""


class RobotDescriptionError(ParallelDynError):
    """A robot folder (URDF + robot.yaml) is invalid.

    Attributes:
        problems: every problem found, one human-readable line each.
    """

    def __init__(self, source: str, problems: Sequence[str]):
        self.source = source
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid robot description {source}:\n{lines}")


class URDFParseError(RobotDescriptionError):
    """The URDF file cannot be parsed; the parser's own message is kept."""


def choices_text(names: Iterable[str], limit: int = 40) -> str:
    """Sorted names joined by commas, cut after ``limit`` (for error messages)."""
    names = sorted(names)
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names) - limit} more)" if len(names) > limit else "")


class UnknownNameError(ParallelDynError):
    """A frame, joint, actuation set, ... that does not exist was named."""

    def __init__(self, kind: str, name: str, available: Iterable[str], where: str = ""):
        self.kind = kind
        self.name = name
        self.available = sorted(available)
        loc = f" in {where}" if where else ""
        super().__init__(
            f"unknown {kind} '{name}'{loc}; valid {kind}s: {choices_text(self.available)}"
        )


class AssemblyError(ParallelDynError):
    """The loop closures could not be satisfied from the given guess.

    Attributes:
        residual: final constraint residual norm [m or rad].
        iterations: Newton iterations performed.
    """

    def __init__(self, message: str, residual: float, iterations: int):
        self.residual = residual
        self.iterations = iterations
        super().__init__(f"{message} (residual {residual:.3e} after {iterations} iterations)")


class UnreachableError(ParallelDynError):
    """A trajectory sample lies outside the workspace of the working mode.

    Attributes:
        sample: index of the sample; t: its time [s]; distance: distance from the
        requested task point to the closest reachable one [task units, m for positions].
    """

    def __init__(self, sample: int, t: float, distance: float, target: Sequence[float]):
        self.sample = sample
        self.t = t
        self.distance = distance
        self.target = [float(v) for v in target]
        where = ", ".join(f"{v:.6g}" for v in self.target)
        super().__init__(
            f"trajectory sample {sample} (t = {t:.6g} s) at ({where}) is not reachable: "
            f"it lies {distance:.6g} (m or rad) outside the workspace of this working mode"
        )


class SingularityError(ParallelDynError):
    """A configuration is singular for the requested operation.

    Attributes:
        sample: trajectory sample index (or -1; the later one of a crossing); t: its time
        [s]; kind: 'type I' or 'type II'; measure: smallest singular value (or inverse
        condition number) of the matrix that lost rank; samples: the samples concerned
        (two for a crossing between samples), named in the message itself.
    """

    def __init__(self, message: str, *, sample: int = -1, t: float = float("nan"),
                 kind: str = "", measure: float = float("nan"), samples=()):
        self.samples = tuple(int(k) for k in samples) or ((sample,) if sample >= 0 else ())
        self.sample = sample
        self.t = t
        self.kind = kind
        self.measure = measure
        where = f"trajectory sample {sample} (t = {t:.6g} s): " if sample >= 0 and not samples else ""
        super().__init__(where + message)


class TaskSingularityError(SingularityError):
    """The roll-pitch-yaw task coordinates of a frame are at gimbal lock (pitch +-pi/2).

    Attributes:
        frame: the task frame; index: the sample (of the batch being evaluated);
        pitch: its pitch relative to the reference orientation [rad].
    """

    def __init__(self, frame: str, index: int, pitch: float):
        self.frame = frame
        self.index = index
        self.pitch = pitch
        super().__init__(
            f"the task rotation coordinates of frame '{frame}' are singular: its pitch ry "
            f"relative to the reference orientation is {pitch:.6g} rad ({math.degrees(pitch):.4g} "
            "deg), where roll and yaw turn about the same axis (gimbal lock at +-90 deg); give "
            "end_effector.reference (roll, pitch, yaw of a reference orientation [rad]) so that "
            "the motion stays away from +-90 deg of pitch, or list fewer rotation coordinates",
            kind="task rotation", measure=math.cos(pitch))


class ParallelDynWarning(UserWarning):
    """Base class of the warnings parallel_dyn issues (the CLI prints them as one line)."""


class SingularityWarning(ParallelDynWarning):
    """A path crosses or touches a singularity and the caller asked to go on anyway
    (``singular='warn'``): the affected samples are flagged in the result."""


class TrajectoryError(ParallelDynError):
    """A trajectory (CSV or arrays) is malformed."""


class DistributionError(ParallelDynError):
    """The torque distribution problem has no solution or an unknown objective."""


class InfeasibleLimitsError(DistributionError):
    """Actuator limits leave no torques that produce the motion.

    Attributes:
        sample, t: where it happened; joint: the joint whose limit is violated most
        by the closest solution; excess: by how much, limit: that limit [unit];
        unit: the joint's effort unit, 'N*m' (revolute) or 'N' (prismatic), None when
        the raiser does not know the joint's type (then the message says both).
    """

    def __init__(self, sample: int, t: float, joint: str, excess: float, limit: float,
                 unit: str | None = None):
        self.sample = sample
        self.t = t
        self.joint = joint
        self.excess = excess
        self.limit = limit
        self.unit = unit
        u = unit or "N*m or N"
        super().__init__(
            f"trajectory sample {sample} (t = {t:.6g} s): the actuator limits are infeasible; "
            f"joint '{joint}' would need {excess:.6g} {u} beyond its limit of {limit:.6g} {u}"
        )

    def with_unit(self, unit: str) -> "InfeasibleLimitsError":
        """The same error, its message in the joint's effort unit."""
        return InfeasibleLimitsError(self.sample, self.t, self.joint, self.excess, self.limit, unit)


class InfeasiblePathError(DistributionError):
    """No time law along a path keeps within the limits (time-optimal planning).

    Attributes:
        point: the first grid point concerned; s: its path position in [0, 1];
        constraint: the binding constraint ('A1 upper', 'controllable set', ...).
    """

    def __init__(self, point: int, s: float, constraint: str, why: str):
        self.point = point
        self.s = s
        self.constraint = constraint
        super().__init__(f"the path is infeasible within the limits at grid point {point} "
                         f"(s = {s:.6g}), binding constraint '{constraint}': {why}")


# -- forward simulation and verification (issue 3) -------------------------------------
class TorqueInputError(ParallelDynError):
    """Actuator torques (a torques.csv or a callable) are malformed or do not match the robot."""


class SimulationError(ParallelDynError):
    """A forward simulation cannot go on.

    Attributes:
        t: simulated time at which it happened [s] (NaN before the first step);
        reason: what went wrong, in words.
    """

    def __init__(self, message: str, *, t: float = float("nan"), engine: str = ""):
        self.t = t
        self.reason = message
        self.engine = engine
        who = f"{engine} simulation" if engine else "simulation"
        when = f" at t = {t:.9g} s" if t == t else ""
        super().__init__(f"{who} failed{when}: {message}")


class ExportError(ParallelDynError):
    """A robot cannot be written as an equivalent model for another engine (MJCF).

    Attributes:
        robot: robot name; problems: one line per problem found.
    """

    def __init__(self, robot: str, problems):
        self.robot = robot
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"robot '{robot}' cannot be exported to MJCF:\n{lines}")


class ViewerError(ParallelDynError):
    """A view cannot be made: an invalid motion folder, a missing viewer package,
    or a Meshcat server that does not start. The message names what to fix."""


class OutputError(ParallelDynError):
    """An output path that cannot be written (a file, a foreign non-empty folder, ...)."""


class SettingError(ParallelDynError):
    """An environment variable of parallel_dyn (``PARALLEL_DYN_*``) with a value that is not
    valid; the message names the variable and its valid values
    (:mod:`parallel_dyn.cli.environment` lists them)."""


class InvalidArgumentError(ParallelDynError, ValueError, TypeError):
    """An argument of the Python API (or an option of the command line) of the wrong type,
    shape or range; the message names the argument and what is valid. It is also a
    ValueError and a TypeError, so code written against the raw errors keeps working."""


class ResourceLimitError(ParallelDynError):
    """A computation refused before it starts because it would exceed a resource limit
    (memory, file size, simulation steps, trajectory samples, model size).

    Attributes:
        limit: the name of the limit (``--limit NAME=VALUE`` raises it);
        needed: what the input asks for; allowed: the current limit (same units).
    """

    def __init__(self, message: str, *, limit: str, needed: float, allowed: float):
        self.limit = limit
        self.needed = needed
        self.allowed = allowed
        super().__init__(f"{message} (limit '{limit}' = {allowed:.6g}; raise it with "
                         f"--limit {limit}=VALUE or parallel_dyn.resources.set_limits"
                         f"({limit}=VALUE) if the machine can afford it)")



class IdentificationError(ParallelDynError):
    """A dynamic identification that cannot be done: a malformed or unusable log (columns,
    time, length, values, a motion outside the workspace) or one that does not excite
    the base parameters.

    Attributes:
        parameters: the base parameters the log cannot identify (empty when the problem
        is elsewhere).
    """

    def __init__(self, message: str, *, parameters=()):
        self.parameters = list(parameters)
        super().__init__(message)


class ComparisonError(ParallelDynError):
    """Two outputs that cannot be compared: a folder that is not an output, or a file in
    it that is malformed (a short row, not UTF-8, not JSON), named with its line."""
