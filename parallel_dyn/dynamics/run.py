"""The one orchestration of an inverse-dynamics run, over chunks of samples.

Every run is :func:`run` over the chunks [start, stop) of the trajectory's samples:
:func:`~.pipeline.inverse_dynamics` with one chunk (the whole trajectory, its results
kept whole), :func:`~.chunked.inverse_dynamics_chunked` (the CLI's) with chunks of a few
thousand samples reduced to what the outputs need, and
:func:`~.pipeline.dynamics_along` (a motion just tracked) with one chunk. The stages:

1. the positions, on the whole trajectory (Newton's continuation from sample to sample,
   :func:`task_motions`; a ready-made motion has them, :func:`given_motions`);
2. per chunk, its motion (velocities, accelerations, frames, ``A = [K; J_task]``; a
   ready-made motion checked to close the loops) and the path measures of the
   actuation set;
3. on the whole, after the last chunk's motion: the type I crossing check on
   det [K; J_task] (a tracked trajectory) and the singular-path check on the measures of
   every chunk (:func:`~parallel_dyn.kinematics.singularity.check_path`);
4. per chunk, the dynamics: :func:`tree_dynamics` (RNEA on the open tree, projected on
   the loops) then :func:`distribution` (the QPs), handed to the caller's ``keep``,
   which keeps what it needs and lets the rest go. The chunks before the last do it
   right after their step 2 (their motion is then dropped), the last one after step 3.

Errors are raised by the chunk that meets them, naming the sample's index and time
in the whole trajectory (the stages take the chunk's first index), with no second
run, and in the order in which the run in one piece meets them, whatever the
chunking: a chunk's motion error first (it stops the run: every earlier chunk's motion
was fine), then a type I crossing, then a singular path, then the first chunk's error
of the dynamics (after it, later chunks compute step 2 only, what could still raise an
earlier stage's error). So a run in chunks raises what the run in one piece raises,
worded alike.

With ``threads`` (a chunked run) chunks run ``threads`` at a time on a thread pool, each
one's kernels on one thread (``kernels.single_thread``); without, one chunk runs
here with the kernels' own threads.
"""
from __future__ import annotations

import contextlib
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from itertools import islice
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from .. import kernels
from ..errors import InfeasibleLimitsError, ParallelDynError, TaskSingularityError
from ..kinematics.closed_motion import with_checked_frames
from ..kinematics.singularity import PathMeasures, check_path, path_measures
from ..kinematics.solvers import (KinematicTrajectory, check_type_one_crossings, track_motion,
                                  track_positions)
from ..model.frames import FrameBatch
from ..model.robot import ParallelRobot
from .distribution import DistributionProblem, DistributionSolution, build_problem, solve
from .inverse import ClosedLoopDynamics, closed_loop_dynamics

#: What a chunk's stage hands to the orchestration to raise in its turn (anything else
#: is a bug, raised at once).
CHUNK_ERRORS = (ParallelDynError, ArithmeticError, np.linalg.LinAlgError, ValueError)

_MEASURES = ("type_I", "det_I", "type_II", "det_II")


@dataclass(frozen=True)
class Motions:
    """Where a run's chunks take their motion from.

    Attributes:
        t: times [s], shape (n,); q: the positions of the whole trajectory, shape (n, nq);
        motion_of: ``motion_of(start, stop)``, the motion of samples [start, stop) with
            its frames and ``A`` (a KinematicTrajectory); it raises the errors of those
            samples, named by their index in the whole trajectory;
        det_is_I: the motions' ``det_A`` is det [K; J_task] (tracked: the path check
            reuses it);
        crossings: the signs of det_A are checked on the whole (a trajectory tracked here).
    """

    t: np.ndarray
    q: np.ndarray
    motion_of: Callable[[int, int], KinematicTrajectory]
    det_is_I: bool
    crossings: bool


def task_motions(robot: ParallelRobot, trajectory, *, working_mode: str | None = None,
                 progress=None) -> Motions:
    """A task trajectory's motions: the positions solved here on the whole trajectory
    (:func:`~parallel_dyn.kinematics.solvers.track_positions`, ``progress`` called per
    sample), the rest per chunk (:func:`~parallel_dyn.kinematics.solvers.track_motion`)."""
    q, checked = track_positions(robot, trajectory, working_mode=working_mode,
                                 progress=progress)

    def motion_of(start: int, stop: int) -> KinematicTrajectory:
        return track_motion(robot, trajectory, q, checked=checked, start=start, stop=stop,
                            check_crossings=False)
    return Motions(np.asarray(trajectory.t, float), q, motion_of, True, True)


def given_motions(robot: ParallelRobot, motion: KinematicTrajectory, *, check: bool,
                  tracked: bool = False) -> Motions:
    """A motion given whole: ``check``: ready-made, each chunk must close the loops
    (:func:`~parallel_dyn.kinematics.closed_motion.with_checked_frames`, which computes
    its frames and ``A``); else trusted as it is (a motion just tracked, with its frames
    and ``A``; ``tracked``: its det_A is det [K; J_task])."""
    n = len(motion.t)

    def motion_of(start: int, stop: int) -> KinematicTrajectory:
        part = motion if (start, stop) == (0, n) else slice_motion(motion, start, stop)
        return with_checked_frames(robot, part, first=start) if check else part
    return Motions(np.asarray(motion.t, float), motion.q, motion_of, tracked, False)


def slice_motion(motion: KinematicTrajectory, s: int, e: int) -> KinematicTrajectory:
    """Samples [s, e) of a motion (its frames and A too, when it has them; no LU)."""
    fb = motion.frames
    if fb is not None:
        fb = FrameBatch(fb.ids, *(None if getattr(fb, k) is None else getattr(fb, k)[s:e]
                                  for k in ("p", "R", "J", "acc", "w", "v")))
    return KinematicTrajectory(*(None if x is None else x[s:e] for x in (
        motion.t, motion.x, motion.x_dot, motion.x_ddot, motion.q, motion.v, motion.a,
        motion.det_A, motion.A)), fb)


def tree_dynamics(robot: ParallelRobot, motion: KinematicTrajectory, plan) -> ClosedLoopDynamics:
    """The dynamics step: RNEA on the open tree, projected on the loops
    (:func:`~.inverse.closed_loop_dynamics`), for the plan's actuation set."""
    return closed_loop_dynamics(robot, motion, plan.joints, wrench_joints=plan.wrench_joints)


def distribution(dyn: ClosedLoopDynamics, objective: str, plan, *, first: int = 0
                 ) -> tuple[DistributionProblem, DistributionSolution]:
    """The distribution step: the QPs of the samples built and solved (``first``: the
    index of dyn's sample 0 in the trajectory, named by the errors)."""
    prob = build_problem(dyn, objective, passive_joints=plan.passive, limits=plan.limits,
                         first=first)
    return prob, solve(prob)


def in_effort_units(robot: ParallelRobot, exc: BaseException) -> BaseException:
    """``exc``, an InfeasibleLimitsError whose message says the joint's effort unit
    (N*m or N, from the robot); any other exception unchanged."""
    if isinstance(exc, InfeasibleLimitsError) and exc.unit is None:
        return exc.with_unit(robot.effort_units([exc.joint])[exc.joint])
    return exc


@dataclass
class Piece:
    """One chunk's share of a run: samples [start, stop), the motion's v, a, det_A
    (shapes (k, nv), (k, nv), (k,)), the path measures of the set and what ``keep``
    returned (None until the dynamics ran; ``error``: what they raised)."""

    start: int
    stop: int
    v: np.ndarray
    a: np.ndarray
    det_A: np.ndarray | None
    measures: PathMeasures
    kept: object = None
    error: BaseException | None = None


def _kernel_threads(chunked: bool):
    return kernels.single_thread() if chunked else contextlib.nullcontext()


def _in_order(fn: Callable, items: list, threads: int) -> Iterator:
    """fn(item) for each item, in order, at most ``threads`` at a time on a pool (here
    for 1); once the caller stops reading, no more are started."""
    if threads <= 1 or len(items) <= 1:
        yield from map(fn, items)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        todo = iter(items)
        running = deque(pool.submit(fn, x) for x in islice(todo, threads))
        while running:
            done = running.popleft().result()
            running.extend(pool.submit(fn, x) for x in islice(todo, 1))
            yield done


def _joined(parts: list[PathMeasures]) -> PathMeasures:
    if len(parts) == 1:
        return parts[0]
    return PathMeasures(*(np.concatenate([getattr(p, f) for p in parts]) for f in _MEASURES),
                        exact_below=min(p.exact_below for p in parts))


def run(robot: ParallelRobot, motions: Motions, objective: str, plan, *, size: int,
        keep: Callable, singular: str = "error", threads: int | None = None,
        progress=None) -> tuple[list[Piece], np.ndarray, KinematicTrajectory]:
    """The stages of the module docstring over chunks of ``size`` samples.

    Args:
        motions: :func:`task_motions` or :func:`given_motions`; plan:
            :func:`~.pipeline.prepare`'s; keep: ``keep(motion, dyn, problem, solution)``
            of a chunk, what its :class:`Piece` keeps; singular: as ``check_path``'s
            ``on_singular``; threads: chunks at a time (None: one chunk at a time,
            the kernels on their own threads); progress: ``progress(stop - 1)`` after
            each chunk.
    Returns:
        (the pieces in order, the samples flagged by the path check (k,), the last
        chunk's motion: the whole one when there is one chunk).
    """
    r = _Run(robot, motions, objective, plan, keep, threads is not None)
    n = len(motions.t)
    r.bounds = [(s, min(n, s + size)) for s in range(0, max(n, 1), size)]
    last = len(r.bounds) - 1
    pieces, final = r.pieces, None
    for i, out in enumerate(_in_order(r.chunk, list(range(last + 1)), threads or 1)):
        if isinstance(out, BaseException):
            raise out  # a motion error: the first, every earlier chunk's motion was fine
        piece, final = out
        pieces.append(piece)
        if piece.error is not None and r.failed is None:
            r.failed = i
        if progress is not None and i < last:
            progress(piece.stop - 1)
    r.final = final
    if motions.crossings:
        check_type_one_crossings(motions.t, np.concatenate([p.det_A for p in pieces]))
    flagged = check_path(robot, SimpleNamespace(t=motions.t), plan.set_name,
                         on_singular=singular, measures_of=r.measures_of)
    if r.failed is None:
        r.dynamics(last, final, pieces[-1])
    error = pieces[last if r.failed is None else r.failed].error
    if error is not None:
        raise in_effort_units(robot, error)
    if progress is not None:
        progress(n - 1)
    return pieces, flagged, final


@dataclass
class _Run:
    """The state of one :func:`run`: its chunks' bounds and pieces, the first chunk whose
    dynamics raised, and the last chunk's motion (kept for its dynamics after the
    whole-trajectory checks)."""

    robot: ParallelRobot
    motions: Motions
    objective: str
    plan: object
    keep: Callable
    chunked: bool  # on a pool: each chunk's kernels on one thread
    bounds: list = field(default_factory=list)
    pieces: list = field(default_factory=list)
    failed: int | None = None
    final: KinematicTrajectory | None = None

    def chunk(self, i: int):
        """Chunk i's motion and path measures, and its dynamics unless it is the last
        chunk or an earlier chunk's dynamics raised: (Piece, its motion if the last), or
        the motion's error."""
        start, stop = self.bounds[i]
        with _kernel_threads(self.chunked):
            try:
                motion = self.motions.motion_of(start, stop)
            except TaskSingularityError as exc:  # its index is the chunk's
                return TaskSingularityError(exc.frame, start + exc.index, exc.pitch)
            except CHUNK_ERRORS as exc:
                return exc
            det_I = motion.det_A if self.motions.det_is_I else None
            piece = Piece(start, stop, motion.v, motion.a, motion.det_A,
                          path_measures(self.robot, motion, self.plan.joints, det_I=det_I))
            if i == len(self.bounds) - 1:
                return piece, motion
            if self.failed is None or self.failed > i:  # (read by the pool's threads)
                self.dynamics(i, motion, piece)
            return piece, None

    def dynamics(self, i: int, motion: KinematicTrajectory, piece: Piece) -> None:
        """Chunk i's dynamics and distribution into ``piece`` (what keep keeps, or the
        error)."""
        with _kernel_threads(self.chunked):
            try:
                dyn = tree_dynamics(self.robot, motion, self.plan)
                prob, sol = distribution(dyn, self.objective, self.plan, first=self.bounds[i][0])
                piece.kept = self.keep(motion, dyn, prob, sol)
            except CHUNK_ERRORS as exc:
                piece.error = exc

    def measures_of(self, actuated) -> PathMeasures:
        """The path measures of an actuation set on the whole trajectory: the run's own set
        gathered from the pieces, another one (an alternative a message names) computed
        per piece, the last from its motion, the others from the positions."""
        if tuple(actuated) == tuple(self.plan.joints):
            return _joined([p.measures for p in self.pieces])
        parts = []
        for p in self.pieces:
            src = self.final if p is self.pieces[-1] else _positions_A(
                self.robot, self.motions.t, self.motions.q, p)
            parts.append(path_measures(self.robot, src, actuated,
                                       det_I=p.det_A if self.motions.det_is_I else None))
        return _joined(parts)


def _positions_A(robot: ParallelRobot, t: np.ndarray, q: np.ndarray, p: Piece):
    """Times and ``A = [K; J_task]`` of a piece's samples, from the positions (what
    path_measures reads)."""
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, q[p.start:p.stop])
    A = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)], axis=1)
    return SimpleNamespace(t=t[p.start:p.stop], A=A)
