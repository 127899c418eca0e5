"""The one way a stage is timed, and inverse dynamics stage by stage.

:func:`best_of` is what every benchmark (suites, and the scripts of benchmarks/)
uses to time a piece of work: wall-clock ``time.perf_counter``, best of ``repeat``
runs (the least disturbed by the machine's other load). :func:`staged_inverse_dynamics`
runs the pipeline of :func:`parallel_dyn.dynamics.pipeline.inverse_dynamics` with the
same calls in the same order (so its results are the same to the bit), timing each
stage: kinematics (``track``), inverse dynamics (RNEA + projection), distribution
(QP build + ProxSuite solve), joint forces (the passive joints' reaction forces).
"""
from __future__ import annotations

import time

from ...dynamics.distribution import distribute
from ...dynamics.inverse import closed_loop_dynamics
from ...dynamics.pipeline import InverseDynamicsResult, resolve_actuation
from ...kinematics.solvers import KinematicTrajectory, track

#: Stages of the inverse-dynamics pipeline, in order.
STAGES = ("kinematics", "inverse_dynamics", "distribution", "joint_forces")


def best_of(fn, repeat: int = 1):
    """(best wall-clock seconds over ``repeat`` calls of fn(), the last call's result)."""
    best, out = float("inf"), None
    for _ in range(max(1, int(repeat))):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def staged_inverse_dynamics(robot, trajectory, objective: str, *, actuation: str | None = None,
                            limits=None, working_mode: str | None = None, repeat: int = 1,
                            state: dict | None = None) -> tuple[InverseDynamicsResult, dict]:
    """Inverse dynamics as :func:`~parallel_dyn.dynamics.pipeline.inverse_dynamics`, timed.

    Args:
        trajectory: a TaskTrajectory, or a KinematicTrajectory (then the kinematics
            stage is not run, and its time is None).
        limits: {joint: (lower, upper)} [N*m], None for the robot's own.
        repeat: best of how many runs of each stage.
        state: a dict whose 'stage' is set to the stage being run (for error reports).
    Returns:
        (result, {stage: seconds or None}).
    """
    state = {} if state is None else state
    set_name = resolve_actuation(robot, objective, actuation)
    joints = robot.actuation(set_name)
    seconds: dict = {}
    state["stage"] = "kinematics"
    if isinstance(trajectory, KinematicTrajectory):
        motion, seconds["kinematics"] = trajectory, None
    else:
        seconds["kinematics"], motion = best_of(
            lambda: track(robot, trajectory, working_mode=working_mode), repeat)
    passive = tuple(robot.passive_joints)
    state["stage"] = "inverse_dynamics"
    seconds["inverse_dynamics"], dyn = best_of(
        lambda: closed_loop_dynamics(robot, motion, joints, wrench_joints=passive), repeat)
    lim = robot.limits if limits is None else limits
    state["stage"] = "distribution"
    seconds["distribution"], (prob, sol) = best_of(
        lambda: distribute(dyn, objective, passive_joints=passive, limits=lim), repeat)
    state["stage"] = "joint_forces"
    seconds["joint_forces"], _ = best_of(lambda: dyn.joint_wrenches(sol.tau), repeat)
    result = InverseDynamicsResult(robot.name, objective, set_name, joints, motion, dyn, prob,
                                   sol, passive_joints=passive,
                                   effort_units=tuple(robot.effort_units(joints).values()))
    return result, seconds
