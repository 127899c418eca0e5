"""Inverse dynamics in chunks of samples: flat memory, and chunks on a thread pool.

:func:`inverse_dynamics_chunked` is the run of :mod:`.run` that
:func:`~.pipeline.inverse_dynamics` makes in one chunk, in chunks of ``chunk_size``
samples: each chunk's motion (velocities, accelerations, the frames and
``[K; J_task]``), inverse dynamics and distribution are computed, reduced to what the
outputs need (q, v, a, the torques, the passive joints' reaction forces, sigma_N, the
path measures) and dropped; peak memory is then that of a few hundred bytes per
sample plus a constant per chunk, instead of every intermediate array of the whole
trajectory (about 7 kB per sample on the 3-RRR).

Every step after the positions computes each sample alone (the kernels, the
batched NumPy algebra, the distribution's closed form), so the chunks are
independent and their results are bit for bit those of the whole trajectory in
one piece, for any chunk size and number of threads (tested). The exception is a
sample whose limits are active: ProxSuite solves those as one stacked QP per
chunk, to its tolerance (1e-13), so they agree with the unchunked run to that
tolerance and not necessarily bit for bit.

What needs the whole trajectory is done on the whole (:mod:`.run`): the positions,
the type I crossing check on det [K; J_task] and the singular-path check (on the
measures gathered chunk by chunk, so that a crossing or a dip between two chunks is
found). An error is raised by the chunk that meets it, naming the trajectory's sample,
in the order the run in one piece raises them: no second run.

The chunk size is ``chunk_size``, else ``$PARALLEL_DYN_CHUNK``, else
:data:`DEFAULT_CHUNK`; ``threads`` chunks run at a time on a thread pool (the
kernels release the GIL and run one thread each inside the pool).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..errors import InvalidArgumentError
from ..resources import check_memory, robot_bytes_per_sample
from ..kinematics.solvers import KinematicTrajectory
from ..model.robot import ParallelRobot
from .objectives import SUMMED_REGULARISATION
from .pipeline import TorqueViews, prepare
from .run import given_motions, run, task_motions


#: Environment variable setting the chunk size (samples) of chunked runs.
CHUNK_ENV = "PARALLEL_DYN_CHUNK"
#: Samples per chunk by default.
DEFAULT_CHUNK = 4096


def chunk_size(value: int | None = None) -> int:
    """The chunk size: ``value``, else ``$PARALLEL_DYN_CHUNK``, else :data:`DEFAULT_CHUNK`.

    Raises:
        InvalidArgumentError: not a positive integer.
    """
    text = os.environ.get(CHUNK_ENV, "").strip() if value is None else value
    if text in ("", None):
        return DEFAULT_CHUNK
    try:
        size = int(text)
    except (TypeError, ValueError):
        size = 0
    if size < 1 or (isinstance(text, float) and text != size):
        src = f"${CHUNK_ENV}" if value is None else "chunk_size"
        raise InvalidArgumentError(f"{src}={text!r} is not a chunk size; valid: a positive "
                                   "number of samples")
    return size


_size = chunk_size  # what inverse_dynamics_chunked calls: its argument has the same name


@dataclass
class _Limits:
    """The parts of a DistributionProblem that the summary reports."""

    regularisation: dict
    lower: np.ndarray | None
    upper: np.ndarray | None


@dataclass
class _Measures:
    """The part of a ClosedLoopDynamics that the summary reports."""

    sigma_N: np.ndarray
    actuated_rates: np.ndarray


@dataclass
class ChunkedInverseDynamics(TorqueViews):
    """What the outputs of an inverse-dynamics run need, gathered chunk by chunk.

    It answers what :mod:`parallel_dyn.report.tables` and :mod:`~parallel_dyn.report.plots`
    ask of an :class:`~.pipeline.InverseDynamicsResult` (``t``, ``tau``,
    ``joint_force``, ``motion.q/v/a``, ``problem.regularisation``/``lower``/``upper``,
    ``dynamics.sigma_N``), without the per-sample matrices.

    Attributes: those of :class:`~.pipeline.TorqueViews` (``motion``: t, x, q, v, a,
        det_A; no frames, no A), and
        dynamics, problem: the reported parts; tau: actuator efforts [N*m or N,
        ``effort_units``], shape (n, n_act); forces: reaction forces of the passive
        joints [N], world axes, shape (n, n_passive, 3).
    """

    dynamics: _Measures
    problem: _Limits
    tau: np.ndarray
    forces: np.ndarray

    def joint_force(self, joint: str) -> np.ndarray:
        """Reaction force at a passive joint [N], world axes, shape (n, 3)."""
        return self.forces[:, self.passive_joints.index(joint)]


@dataclass
class _Kept:
    """One chunk's dynamics, reduced to what the outputs need."""

    tau: np.ndarray
    forces: np.ndarray
    sigma: np.ndarray
    rates: np.ndarray
    regularisation: dict
    lower: np.ndarray | None
    upper: np.ndarray | None


def _reduced(passive: tuple[str, ...], motion, dyn, prob, sol) -> _Kept:
    """A chunk's torques, passive forces, sigma_N, rates and limits (the rest is dropped)."""
    idx = [dyn.joint_index(j) for j in passive]
    forces = np.ascontiguousarray(dyn.joint_wrenches(sol.tau)[:, idx, :3])
    return _Kept(sol.tau, forces, dyn.sigma_N, dyn.actuated_rates, prob.regularisation,
                 prob.lower, prob.upper)


def kept_bytes_per_sample(robot: ParallelRobot) -> float:
    """Bytes a chunked run keeps per sample until its outputs are written (generous):
    the trajectory, q, v, a, torques, passive forces, sigma_N, the path measures,
    twice (the output tables are built from them)."""
    model = robot.model
    na = max((len(s) for s in robot.actuation_sets.values()), default=1)
    floats = 1 + 3 * robot.task.size + model.nq + 2 * model.nv + na + \
        3 * len(robot.passive_joints) + 6
    return 8.0 * 2 * floats


def _merge_regularisation(parts: list[dict]) -> dict:
    """One regularisation dict for the chunks: counts of samples summed, the rest shared."""
    merged = dict(parts[0])
    for key in SUMMED_REGULARISATION:
        if key in merged:
            merged[key] = sum(p[key] for p in parts)
    return merged


def inverse_dynamics_chunked(robot: ParallelRobot, trajectory, objective: str = "min-force", *,
                             actuation: str | None = None, passive_joints=None, limits=None,
                             working_mode: str | None = None, wrench_joints=None,
                             progress=None, singular: str = "error",
                             chunk_size: int | None = None,
                             threads: int = 1) -> ChunkedInverseDynamics:
    """:func:`~.pipeline.inverse_dynamics` chunk by chunk (see the module docstring).

    Args: as :func:`~.pipeline.inverse_dynamics` (a task trajectory, or a tracked
        motion: a joint-space trajectory), and
        chunk_size: samples per chunk (default: ``$PARALLEL_DYN_CHUNK`` or 4096);
        threads: chunks computed at a time (a thread pool; 1: in this thread).
    Returns:
        a :class:`ChunkedInverseDynamics` (what the CLI's outputs need).
    Raises:
        the errors of :func:`~.pipeline.inverse_dynamics`, identical to its own.
    """
    size = _size(chunk_size)
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InvalidArgumentError(f"threads must be a positive integer, got {threads!r}")
    plan = prepare(robot, trajectory, objective, actuation=actuation,
                   passive_joints=passive_joints, limits=limits, wrench_joints=wrench_joints,
                   progress=progress, bytes_per_sample=kept_bytes_per_sample(robot))
    check_memory(min(size, len(trajectory.t)) * robot_bytes_per_sample(robot),
                 f"a chunk of {size} samples")
    tracked = isinstance(trajectory, KinematicTrajectory)
    if tracked:  # ready-made: each chunk checks that it closes the loops
        motions = given_motions(robot, trajectory, check=True)
    else:
        motions = task_motions(robot, trajectory, working_mode=working_mode)
    pieces, flagged, _ = run(robot, motions, objective, plan, size=size,
                             keep=partial(_reduced, plan.passive), singular=singular,
                             threads=int(threads), progress=progress)
    cat = np.concatenate
    kept = [p.kept for p in pieces]
    if tracked:
        motion = trajectory
    else:
        motion = KinematicTrajectory(motions.t, np.asarray(trajectory.x, float),
                                     trajectory.x_dot, trajectory.x_ddot, motions.q,
                                     cat([p.v for p in pieces]), cat([p.a for p in pieces]),
                                     cat([p.det_A for p in pieces]))
    return ChunkedInverseDynamics(
        robot.name, objective, plan.set_name, plan.joints, motion,
        _Measures(cat([k.sigma for k in kept]), cat([k.rates for k in kept])),
        _Limits(_merge_regularisation([k.regularisation for k in kept]), kept[0].lower,
                kept[0].upper),
        cat([k.tau for k in kept]), cat([k.forces for k in kept]), passive_joints=plan.passive,
        singular_samples=flagged, effort_units=tuple(robot.effort_units(plan.joints).values()))

