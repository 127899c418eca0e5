"""What both engines record: :class:`SimulationResult`, the recording times, the recorder.

The recorder measures every engine's states on one scale: the loop residual is
our ``phi(q)`` (:class:`~parallel_dyn.model.closures.LoopConstraints`) and the end
effector our task map, unless the engine gives its own end-effector reading
(MuJoCo's site).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import SimulationError, TorqueInputError
from ..model.robot import ParallelRobot
from ..tolerances import TIME_REL_TOL
from ..resources import check_steps  # refused before the work (issue 9)


@dataclass
class SimulationResult:
    """A recorded simulation.

    Attributes:
        engine: 'pinocchio' or 'mujoco'; robot_name; actuated: joint names (n_act);
        t: recorded times [s], shape (n,); q: shape (n, nq); v: shape (n, nv);
        x: end-effector task coordinates, shape (n, n_task) [m, rad];
        loop_residual: max |phi(q)| of our loop closures at each record [m, rad],
        shape (n,); tau: torques applied at the recorded times, shape (n, n_act);
        dt: largest step [s]; steps: steps taken; wall_time_s: integration time [s];
        settings: engine settings (tolerances, integrator, solref...).
    """

    engine: str
    robot_name: str
    actuated: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    x: np.ndarray
    loop_residual: np.ndarray
    tau: np.ndarray
    dt: float
    steps: int
    wall_time_s: float
    settings: dict = field(default_factory=dict)

    @property
    def max_loop_residual(self) -> float:
        """Largest loop residual over the run [m, rad]."""
        return float(np.max(self.loop_residual)) if len(self.loop_residual) else 0.0

    @property
    def us_per_step(self) -> float:
        """Mean wall time of one step, recording included [us]."""
        return 1e6 * self.wall_time_s / max(self.steps, 1)


def output_times(t0: float, t_end: float, dt: float, t_out) -> np.ndarray:
    """Recording times: ``t_out`` clipped to [t0, t_end], or every ``dt`` from t0."""
    if t_out is None:
        n = max(int(math.ceil((t_end - t0) / dt - TIME_REL_TOL)), 1)
        return np.linspace(t0, t_end, n + 1)
    t_out = np.asarray(t_out, float)
    if t_out.ndim != 1 or t_out.size == 0 or np.any(np.diff(t_out) <= 0):
        raise SimulationError("the recording times must be a non-empty, strictly increasing "
                              "sequence")
    t_out = t_out[(t_out >= t0) & (t_out <= t_end + 1e-12 * max(1.0, abs(t_end)))]
    if t_out.size == 0 or t_out[0] > t0:
        t_out = np.concatenate([[t0], t_out])
    return t_out


def with_jumps(times: np.ndarray, torques) -> tuple[np.ndarray, np.ndarray]:
    """(stepping times, which of them are recording times): the recording times with the
    torque table's jumps inside them added, so that no step straddles a jump."""
    jumps = getattr(torques, "jumps", None)
    if jumps is None or not len(jumps):
        return times, np.ones(len(times), dtype=bool)
    inside = jumps[(jumps > times[0]) & (jumps < times[-1])]
    grid = np.union1d(times, inside)
    return grid, np.isin(grid, times)


def substeps(t_a: float, t_b: float, dt: float) -> tuple[int, float]:
    """(number, length) of equal steps of at most ``dt`` that cover [t_a, t_b]."""
    n = max(int(math.ceil((t_b - t_a) / dt * (1 - TIME_REL_TOL))), 1)
    return n, (t_b - t_a) / n


def resolve_time_span(torques, t0, t_end, dt) -> tuple[float, float, float]:
    """(t0, t_end, dt): defaults from a torque table (its span, its sample interval).

    Raises:
        TorqueInputError: a span that leaves a torque table (t0 before its first
            sample or t_end after its last, beyond the table's relative margin TIME_REL_TOL):
            there are no torques to integrate there.
        SimulationError: a missing t_end or dt for a torque function, a bad step or
            t_end not after t0.
    """
    t0 = (torques.t_start if torques.t_start is not None else 0.0) if t0 is None else float(t0)
    if t_end is None:
        if torques.t_end is None:
            raise SimulationError("t_end is required with torques given as a function")
        t_end = torques.t_end
    t_end = float(t_end)
    if torques.t is not None:
        lo, hi = torques.t_start, torques.t_end
        margin = TIME_REL_TOL * (hi - lo)  # as TorqueTable.__call__
        if t_end > hi + margin:
            raise TorqueInputError(f"{torques.source}: the torques end at t = {hi!r} s, before "
                                   f"the requested end time {t_end!r} s; give an end time "
                                   f"<= {hi!r} s or torques up to {t_end!r} s")
        if t0 < lo - margin:
            raise TorqueInputError(f"{torques.source}: the torques start at t = {lo!r} s, after "
                                   f"the requested start time {t0!r} s; give torques from "
                                   f"{t0!r} s")
    if dt is None:
        if torques.t is None:
            raise SimulationError("dt is required with torques given as a function")
        dt = float(np.min(np.diff(torques.times)))
    if not (dt > 0 and math.isfinite(dt)):
        raise SimulationError(f"the step must be a positive number of seconds, got {dt!r}")
    if not t_end > t0:
        raise SimulationError(f"t_end = {t_end!r} s must be after t0 = {t0!r} s")
    check_steps((t_end - t0) / dt, what=f"the simulation ({t_end - t0:.6g} s at dt = {dt:.3g} s)")
    return t0, float(t_end), float(dt)


class Recorder:
    """Fills the arrays of a SimulationResult at the recording times.

    Args:
        robot: the robot; n: number of records; n_act: number of torques.
    """

    def __init__(self, robot: ParallelRobot, n: int, n_act: int):
        self.robot = robot
        model = robot.model
        self.t = np.zeros(n)
        self.q = np.zeros((n, model.nq))
        self.v = np.zeros((n, model.nv))
        self.x = np.zeros((n, robot.task.size))
        self.res = np.zeros(n)
        self.tau = np.zeros((n, n_act))

    def add(self, k: int, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
            x: np.ndarray | None = None) -> None:
        """Record sample k: time [s], state, torques, and the end effector ``x``
        (default: our task map at q) [m, rad]; the loop residual is computed here."""
        robot = self.robot
        pin.framesForwardKinematics(robot.model, robot.data, q)
        phi = robot.loops.residual(robot.data)
        self.t[k], self.q[k], self.v[k], self.tau[k] = t, q, v, tau
        self.x[k] = robot.task.value(robot.data) if x is None else x
        self.res[k] = float(np.max(np.abs(phi))) if phi.size else 0.0

    def result(self, engine: str, actuated: Sequence[str], dt: float, steps: int, wall: float,
               settings: dict) -> SimulationResult:
        """The SimulationResult of the records."""
        return SimulationResult(engine, self.robot.name, tuple(actuated), self.t, self.q, self.v,
                                self.x, self.res, self.tau, dt, steps, wall, dict(settings))
