"""Inverse dynamics in chunks of samples: flat memory, and chunks on a thread pool.

:func:`inverse_dynamics_chunked` computes what :func:`~.pipeline.inverse_dynamics`
computes, chunk by chunk after the positions: each chunk's motion (velocities,
accelerations, the frames and ``[K; J_task]``), inverse dynamics and distribution
are computed, reduced to what the outputs need (q, v, a, the torques, the passive
joints' reaction forces, sigma_N, the path measures) and dropped; peak memory is
then that of a few hundred bytes per sample plus a constant per chunk, instead of
every intermediate array of the whole trajectory (about 7 kB per sample on the
3-RRR).

Every step after the positions computes each sample alone (the kernels, the
batched NumPy algebra, the distribution's closed form), so the chunks are
independent and their results are bit for bit those of the whole trajectory in
one piece, for any chunk size and number of threads (tested). The exception is a
sample whose limits are active: ProxSuite solves those as one stacked QP per
chunk, to its tolerance (1e-13), so they agree with the unchunked run to that
tolerance and not necessarily bit for bit.

What needs the whole trajectory is done on the whole: the positions (Newton's
continuation from sample to sample), the type I crossing check on det [K; J_task],
and the singular-path check (:func:`~parallel_dyn.kinematics.singularity.check_path`,
on the measures gathered chunk by chunk, so that a crossing or a dip between two
chunks is found). When a chunk raises an error, the run is repeated unchunked so
that the error (which sample, which message) is exactly the unchunked run's.

The chunk size is ``chunk_size``, else ``$PARALLEL_DYN_CHUNK``, else
:data:`DEFAULT_CHUNK`; ``threads`` chunks run at a time on a thread pool (the
kernels release the GIL and run one thread each inside the pool).
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import kernels
from ..errors import InvalidArgumentError, ParallelDynError
from ..resources import check_memory, robot_bytes_per_sample
from ..kinematics.solvers import (KinematicTrajectory, check_type_one_crossings, track_motion,
                                  track_positions)
from ..model.robot import ParallelRobot
from .distribution import build_problem, solve
from .inverse import closed_loop_dynamics
from .objectives import SUMMED_REGULARISATION
from .pipeline import TorqueViews, prepare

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
        raise InvalidArgumentError(f"{src}={text!r} is not a chunk size (a positive number "
                                   "of samples)")
    return size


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

    Attributes:
        tau: actuator efforts [N*m or N, ``effort_units``], shape (n, n_act); forces: reaction forces of the
        passive joints [N], world axes, shape (n, n_passive, 3); motion: the joint
        motion (t, x, q, v, a, det_A; no frames, no A); problem, dynamics: the
        reported parts; singular_samples: as InverseDynamicsResult's.
    """

    robot_name: str
    objective: str
    actuation: str
    actuated: tuple[str, ...]
    motion: KinematicTrajectory
    dynamics: _Measures
    problem: _Limits
    tau: np.ndarray
    forces: np.ndarray
    passive_joints: tuple[str, ...]
    singular_samples: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    effort_units: tuple[str, ...] = ()

    @property
    def t(self) -> np.ndarray:
        return self.motion.t

    def joint_force(self, joint: str) -> np.ndarray:
        """Reaction force at a passive joint [N], world axes, shape (n, 3)."""
        return self.forces[:, self.passive_joints.index(joint)]


@dataclass
class _Chunk:
    """One chunk's reduced results (or the error it raised)."""

    v: np.ndarray | None = None
    a: np.ndarray | None = None
    det_A: np.ndarray | None = None
    measures: object = None
    tau: np.ndarray | None = None
    forces: np.ndarray | None = None
    sigma: np.ndarray | None = None
    rates: np.ndarray | None = None
    regularisation: dict | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    error: BaseException | None = None


def _path_measures(robot: ParallelRobot, motion: KinematicTrajectory, actuated):
    from ..kinematics.singularity import path_measures
    return path_measures(robot, motion, actuated)


def _slice_motion(motion: KinematicTrajectory, s: int, e: int) -> KinematicTrajectory:
    """Samples [s, e) of a tracked motion (its frames and A too, when it has them)."""
    from ..model.frames import FrameBatch
    fb = motion.frames
    if fb is not None:
        fb = FrameBatch(fb.ids, *(None if getattr(fb, k) is None else getattr(fb, k)[s:e]
                                  for k in ("p", "R", "J", "acc", "w", "v")))
    return KinematicTrajectory(*(None if x is None else x[s:e] for x in (
        motion.t, motion.x, motion.x_dot, motion.x_ddot, motion.q, motion.v, motion.a,
        motion.det_A, motion.A)), fb)


def _run_chunk(robot, trajectory, q, checked, start, stop, objective, plan) -> _Chunk:
    """Motion, measures, dynamics and distribution of samples [start, stop)."""
    out = _Chunk()
    try:
        with kernels.single_thread():
            if isinstance(trajectory, KinematicTrajectory):  # already tracked
                motion = _slice_motion(trajectory, start, stop)
            else:
                motion = track_motion(robot, trajectory, q, checked=checked, start=start,
                                      stop=stop, check_crossings=False)
            out.v, out.a, out.det_A = motion.v, motion.a, motion.det_A
            out.measures = _path_measures(robot, motion, plan.joints)
            dyn = closed_loop_dynamics(robot, motion, plan.joints, wrench_joints=plan.wrench_joints)
            prob = build_problem(dyn, objective, passive_joints=plan.passive, limits=plan.limits)
            sol = solve(prob)
            idx = [dyn.joint_index(j) for j in plan.passive]
            wrenches = dyn.joint_wrenches(sol.tau)
            out.tau, out.forces = sol.tau, np.ascontiguousarray(wrenches[:, idx, :3])
            out.sigma, out.rates = dyn.sigma_N, dyn.actuated_rates
            out.regularisation, out.lower, out.upper = prob.regularisation, prob.lower, prob.upper
    except (ParallelDynError, ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
        out.error = exc
    return out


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
    from ..kinematics.singularity import PathMeasures, check_path
    from .pipeline import inverse_dynamics
    size = globals()["chunk_size"](chunk_size)
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InvalidArgumentError(f"threads must be a positive integer, got {threads!r}")
    kwargs = dict(actuation=actuation, passive_joints=passive_joints, limits=limits,
                  wrench_joints=wrench_joints)
    plan = prepare(robot, trajectory, objective, progress=progress,
                   bytes_per_sample=kept_bytes_per_sample(robot), **kwargs)
    check_memory(min(size, len(trajectory.t)) * robot_bytes_per_sample(robot),
                 f"a chunk of {size} samples")
    tracked = isinstance(trajectory, KinematicTrajectory)
    if tracked:  # ready-made: it must close the loops
        from ..kinematics.closed_motion import check_closed_motion
        check_closed_motion(robot, trajectory.q, trajectory.v)
        q, checked = trajectory.q, True
    else:
        q, checked = track_positions(robot, trajectory, working_mode=working_mode)
    n = len(q)
    bounds = [(s, min(n, s + size)) for s in range(0, n, size)]

    def work(b):
        return _run_chunk(robot, trajectory, q, checked, b[0], b[1], objective, plan)
    chunks = []

    def gather(results):  # in this thread, in order: progress is called from here only
        for b, res in zip(bounds, results):
            chunks.append(res)
            if progress is not None:
                progress(b[1] - 1)
    if threads == 1 or len(bounds) == 1:
        gather(map(work, bounds))
    else:
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=int(threads)) as pool:
            gather(pool.map(work, bounds))

    def unchunked():
        """The same run in one piece: raises the error the chunks met, as it words it."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            inverse_dynamics(robot, trajectory, objective, working_mode=working_mode,
                             singular=singular, **kwargs)

    kin_failed = [c for c in chunks if c.v is None]
    if kin_failed:
        unchunked()
        raise kin_failed[0].error
    t = np.asarray(trajectory.t, float)
    det_A = None if any(c.det_A is None for c in chunks) else \
        np.concatenate([c.det_A for c in chunks])
    try:
        if not tracked:  # (inverse_dynamics does not check a given motion either)
            check_type_one_crossings(t, det_A)
    except ParallelDynError:
        unchunked()
        raise
    cat = np.concatenate
    mine = PathMeasures(*(cat([getattr(c.measures, f) for c in chunks])
                          for f in ("type_I", "det_I", "type_II", "det_II")))

    def measures_of(actuated):
        if tuple(actuated) == tuple(plan.joints):
            return mine
        parts = []
        for s, e in bounds:  # another set (the advice of a message): from the positions
            fb = robot.frame_sampler.sample_positions(robot.model, robot.data, q[s:e])
            A = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)],
                               axis=1)
            parts.append(_path_measures(robot, _Slice(t[s:e], A), actuated))
        return PathMeasures(*(cat([getattr(p, f) for p in parts])
                              for f in ("type_I", "det_I", "type_II", "det_II")))
    if tracked:
        motion = trajectory
    else:
        motion = KinematicTrajectory(t, np.asarray(trajectory.x, float), trajectory.x_dot,
                                     trajectory.x_ddot, q, cat([c.v for c in chunks]),
                                     cat([c.a for c in chunks]), det_A)
    flagged = check_path(robot, motion, plan.set_name, on_singular=singular,
                         measures_of=measures_of)
    dyn_failed = [c for c in chunks if c.error is not None]
    if dyn_failed:
        unchunked()
        from .pipeline import in_effort_units
        raise in_effort_units(robot, dyn_failed[0].error)
    first = chunks[0]
    return ChunkedInverseDynamics(
        robot.name, objective, plan.set_name, plan.joints, motion,
        _Measures(cat([c.sigma for c in chunks]), cat([c.rates for c in chunks])),
        _Limits(_merge_regularisation([c.regularisation for c in chunks]), first.lower,
                first.upper),
        cat([c.tau for c in chunks]), cat([c.forces for c in chunks]), plan.passive, flagged,
        tuple(robot.effort_units(plan.joints).values()))


@dataclass
class _Slice:
    """A motion's times and [K; J_task] (what path_measures reads)."""

    t: np.ndarray
    A: np.ndarray
