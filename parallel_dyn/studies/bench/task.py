"""One run of a suite -> one row (executed on a worker, or in this process).

:func:`execute_run` is the task function the executor runs: it loads the robot
(memoised per process), builds the trajectory, runs the staged inverse dynamics,
computes the quality figures, replays the torques in the engines asked for, times
the naive baseline when asked, and returns a flat dict. A failure at any stage is
caught here and becomes the row's status, stage and message: one broken run is one
row, never the end of the suite. A run over several workers is split into chunks
of samples (:func:`execute_chunk`), merged by :func:`merge_chunks`.
"""
from __future__ import annotations

import functools
import os
import time
import traceback
from datetime import datetime, timezone

import numpy as np

from ...errors import ParallelDynError
from ..checks import round_trip
from ...kinematics.solvers import KinematicTrajectory
from .figures import Stats, figures, result_stats
from .plan import RunSpec, base_row
from .stages import STAGES, best_of, staged_inverse_dynamics
from ...trajectories.base import reference_spiral, TaskTrajectory
from ...kinematics.motions import resolve_trajectory, RobotContext
from ...trajectories.registry import builder
from ...trajectories.spec import parse_spec
from ...studies.verify import mujoco_id_agreement, replay, VerificationTargets
from ...dynamics.time_optimal import time_optimal
from .baseline import naive_inverse_dynamics
from ...dynamics.objectives import objective_names
from ...importers import load_robot


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


@functools.lru_cache(maxsize=32)
def _context(source, working_mode):
    return RobotContext(source.load(), working_mode)


def build_trajectory(spec: RunSpec):
    """(seconds to build, the trajectory) of a run; the reach estimate it may use is
    computed before the clock starts (once per robot and process)."""
    ctx = _context(spec.robot, spec.working_mode)
    tspec = parse_spec(spec.trajectory)
    kind = builder(tspec.builder).kind
    try:  # warm the reach estimate (errors are the builder's to report)
        if kind in ("task", "auto") and tspec.builder != "spiral":
            ctx.reach()
        if kind in ("joint", "auto"):
            ctx.joint_reach()
    except ParallelDynError:
        pass
    return best_of(lambda: resolve_trajectory(ctx.robot, tspec, working_mode=spec.working_mode,
                                              context=ctx), spec.repeats)


def identity_row(spec: RunSpec) -> dict:
    """The identity fields of a run's row."""
    return base_row(spec.suite, spec.robot, run_id=spec.run_id, trajectory=spec.trajectory,
                    requested_samples=spec.samples, distribution=spec.distribution,
                    actuation=spec.actuation, limits=spec.limits.text,
                    working_mode=spec.working_mode or "", engines=",".join(spec.engines),
                    baseline=spec.baseline, round_trip=spec.round_trip, workers=spec.workers,
                    time_optimal=spec.time_optimal,
                    repeats=spec.repeats)


def model_sizes(robot, set_name: str) -> dict:
    """dof, nq, nv, joints, loops, rows, actuators and redundancy of a robot and set."""
    n_act = len(robot.actuation(set_name))
    return {"dof": robot.dof, "nq": robot.model.nq, "nv": robot.model.nv,
            "joints": robot.model.njoints - 1, "loops": len(robot.loops.closures),
            "constraint_rows": robot.loops.rows, "n_act": n_act, "redundancy": n_act - robot.dof}


def _limits(robot, spec: RunSpec, trajectory, row: dict, state: dict):
    """The limits dict of a run ({} for none, None for the robot's own)."""
    if spec.limits.kind == "none":
        return {}
    if spec.limits.kind == "robot":
        return None
    state["stage"] = "limits"
    free, _ = staged_inverse_dynamics(robot, trajectory, spec.distribution,
                                      actuation=spec.actuation, limits={},
                                      working_mode=spec.working_mode)
    limit = spec.limits.fraction * float(np.abs(free.tau).max())
    row["effort_limit"] = limit  # [the row's effort_unit]
    return {j: (-limit, limit) for j in free.actuated}


def _trajectory_fields(traj, seconds: float, row: dict, timings: dict) -> None:
    n = len(traj.t)
    row["trajectory_kind"] = "joint" if isinstance(traj, KinematicTrajectory) else "task"
    row["samples"] = n
    row["duration_s"] = float(traj.t[-1] - traj.t[0])
    if isinstance(traj, KinematicTrajectory):
        timings["trajectory"] = None
        timings["joint_motion"] = seconds  # the joint motion is the kinematics
    else:
        timings["trajectory"] = seconds


def timing_fields(timings: dict, n: int) -> dict:
    """us/sample of every stage, and their total (kinematics + ID + distribution + forces)."""
    out = {}
    kin = timings.get("kinematics")
    if kin is None:
        kin = timings.get("joint_motion")
    stage_s = {"kinematics": kin, **{s: timings.get(s) for s in STAGES[1:]}}
    for s in ("trajectory",) + STAGES:
        v = timings.get("trajectory") if s == "trajectory" else stage_s[s]
        out[f"{s}_us_per_sample"] = None if v is None else 1e6 * v / n
    out["total_us_per_sample"] = 1e6 * sum(v for v in stage_s.values() if v is not None) / n
    return out


def _replay(robot, result, spec: RunSpec, row: dict) -> None:
    n = len(result.t)
    for engine in spec.engines:
        seconds, mode = best_of(lambda e=engine: replay(robot, result, engines=(e,), id_samples=0,
                                                        refine_steps=False), 1)
        err = np.abs(mode.error(engine))
        row[f"replay_{engine}_error_max"] = float(err.max())
        row[f"replay_{engine}_loop_max"] = float(mode.runs[engine].max_loop_residual)
        row[f"replay_{engine}_us_per_sample"] = 1e6 * seconds / n
        if engine == "mujoco":
            row["mujoco_id_residual"] = mujoco_id_agreement(robot, result)["relative_residual_max"]
    row["quality_flags"] = quality_flags(row)


def quality_flags(row: dict) -> str:
    """The row's replay figures beyond verify's default targets
    (:class:`~parallel_dyn.studies.verify.VerificationTargets`), one "figure value >
    target" each, joined by '; ' ('' when every figure keeps within its target): a row
    is 'ok' when it ran; its flags say whether its replay reproduced the motion."""
    tg = VerificationTargets()

    def target_of(col: str) -> float:
        if col.endswith("_error_max"):
            return tg.ee_error
        engine = col[len("replay_"):-len("_loop_max")]  # each engine's own loop target
        return tg.loop_target(engine)[0] if hasattr(tg, "loop_target") else tg.loop_residual
    out = []
    for col, target in sorted((c, target_of(c)) for c in row if c.startswith("replay_") and
                              (c.endswith("_error_max") or c.endswith("_loop_max"))):
        v = row.get(col)
        if isinstance(v, (int, float)) and not v <= target:
            out.append(f"{col} {v:.3g} > target {target:g} (m or rad)")
    return "; ".join(out)


def _time_optimal(robot, traj, spec: RunSpec, limits, row: dict) -> None:
    """The time-optimal law along the run's path (its samples the grid) within the run's
    limits (the robot's when the run has none): its duration, and its cost per grid
    point (best of the run's repeats)."""
    seconds, law = best_of(lambda: time_optimal(
        robot, traj, actuation=spec.actuation, distribution=spec.distribution,
        torque_limits=limits or None, working_mode=spec.working_mode), spec.repeats)
    row["time_optimal_duration_s"] = law.duration
    row["time_optimal_us_per_sample"] = 1e6 * seconds / len(law.s)


def _baseline(robot, traj, result, spec: RunSpec, limits, row: dict) -> None:
    seconds, (tau, _) = best_of(lambda: naive_inverse_dynamics(
        robot, traj, spec.distribution, result.actuation, limits=limits,
        working_mode=spec.working_mode), 1)
    n = len(result.t)
    row["baseline_us_per_sample"] = 1e6 * seconds / n
    row["baseline_agreement"] = float(np.abs(tau - result.tau).max() /
                                      max(np.abs(result.tau).max(), 1e-300))
    row["speedup"] = row["baseline_us_per_sample"] / row["total_us_per_sample"]


def _fail(row: dict, state: dict, exc: BaseException) -> dict:
    row.update(status="error", error_stage=state.get("stage", ""), error_type=type(exc).__name__,
               error=str(exc))
    if not isinstance(exc, ParallelDynError):  # a defect, not a user's problem: keep the trace
        row["traceback"] = traceback.format_exc(limit=12)
    return row


@functools.lru_cache(maxsize=1)
def warm_up() -> None:
    """Once per process, before the first timed run: a tiny inverse dynamics of every
    registered objective on the 3-RRR, so that no run's timing pays for first calls (imports of
    SciPy's sparse matrices and of ProxSuite's solvers, caches)."""
    robot = load_robot("3rrr")
    traj = reference_spiral(8)
    for objective in objective_names():
        staged_inverse_dynamics(robot, traj, objective)


def execute_run(spec: RunSpec) -> dict:
    """Run one suite run and return its row (see the module docstring)."""
    try:
        warm_up()
    except ParallelDynError:  # pragma: no cover - the built-in robot always loads
        pass
    t0 = time.perf_counter()
    row = identity_row(spec)
    row.update(started=_now(), worker_pid=os.getpid())
    state = {"stage": "load"}
    try:
        robot = spec.robot.load()
        row.update(model_sizes(robot, spec.actuation))
        state["stage"] = "trajectory"
        seconds, traj = build_trajectory(spec)
        timings: dict = {}
        _trajectory_fields(traj, seconds, row, timings)
        limits = _limits(robot, spec, traj, row, state)
        result, sec = staged_inverse_dynamics(robot, traj, spec.distribution,
                                              actuation=spec.actuation, limits=limits,
                                              working_mode=spec.working_mode,
                                              repeat=spec.repeats, state=state)
        timings.update({k: v for k, v in sec.items() if v is not None})
        state["stage"] = "figures"
        row.update(figures(result_stats(robot, result,
                                        task_trajectory=isinstance(traj, TaskTrajectory))))
        row.update(timing_fields(timings, len(traj.t)))
        if spec.round_trip:
            state["stage"] = "round_trip"
            rt = round_trip(robot, result.motion, result.actuated, result.tau, result.loop_forces)
            row.update(round_trip_acceleration=rt.acceleration, round_trip_loop_forces=rt.loop_forces)
        if spec.time_optimal:
            state["stage"] = "time_optimal"
            _time_optimal(robot, traj, spec, limits, row)
        if spec.engines:
            state["stage"] = "replay"
            _replay(robot, result, spec, row)
        if spec.baseline:
            state["stage"] = "baseline"
            _baseline(robot, traj, result, spec, limits, row)
        row.update(status="ok", error_stage="", error_type="", error="")
    except Exception as exc:  # noqa: BLE001 - a failing run is a row, by design
        _fail(row, state, exc)
    row.update(finished=_now(), wall_s=time.perf_counter() - t0)
    return row


# -- runs over several workers: chunks of samples --------------------------------------------

def slice_trajectory(traj, a: int, b: int):
    """Samples a..b-1 of a trajectory (a KinematicTrajectory loses its cached matrices)."""
    if isinstance(traj, KinematicTrajectory):
        return KinematicTrajectory(traj.t[a:b], traj.x[a:b], traj.x_dot[a:b], traj.x_ddot[a:b],
                                   traj.q[a:b], traj.v[a:b], traj.a[a:b], traj.det_A[a:b])
    return TaskTrajectory(traj.t[a:b], traj.x[a:b], traj.x_dot[a:b], traj.x_ddot[a:b],
                          traj.coordinates)


def chunk_bounds(n: int, chunks: int) -> list[tuple[int, int]]:
    """Contiguous [a, b) bounds of ``chunks`` nearly equal parts of n samples."""
    edges = np.linspace(0, n, chunks + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def execute_chunk(item) -> dict:
    """One chunk of a run: ``item = (spec, index, chunks)`` -> its statistics and timings."""
    spec, index, chunks = item
    warm_up()
    robot = spec.robot.load()
    seconds, traj = build_trajectory(spec)
    a, b = chunk_bounds(len(traj.t), chunks)[index]
    part = slice_trajectory(traj, a, b)
    limits = {} if spec.limits.kind == "none" else None
    result, sec = staged_inverse_dynamics(robot, part, spec.distribution, actuation=spec.actuation,
                                          limits=limits, working_mode=spec.working_mode,
                                          repeat=spec.repeats)
    stats = result_stats(robot, result, task_trajectory=isinstance(traj, TaskTrajectory))
    return {"index": index, "n": len(part.t), "n_total": len(traj.t), "stats": stats,
            "seconds": sec, "trajectory_seconds": seconds * (b - a) / len(traj.t),
            "kind": "joint" if isinstance(traj, KinematicTrajectory) else "task",
            "duration_s": float(traj.t[-1] - traj.t[0]), "pid": os.getpid()}


def merge_chunks(spec: RunSpec, parts: list[dict], wall_s: float) -> dict:
    """The row of a chunked run from its chunks' results (sorted by index) and the
    wall-clock time of the parallel section [s]."""
    robot = spec.robot.load()
    parts = sorted(parts, key=lambda p: p["index"])
    stats: Stats = parts[0]["stats"]
    for p in parts[1:]:
        stats = stats.merge(p["stats"])
    signs = set(stats.det_signs)
    row = identity_row(spec)
    row.update(model_sizes(robot, spec.actuation))
    n = parts[0]["n_total"]
    row.update(trajectory_kind=parts[0]["kind"], samples=n, duration_s=parts[0]["duration_s"])
    if len(signs) > 1:
        row.update(status="error", error_stage="kinematics", error_type="SingularityError",
                   error="the chunks of this run assembled on different sides of a type I "
                         "singularity (det [K; J] signs differ): run it with workers: 1")
        return row
    row.update(figures(stats))
    # per stage, the slowest chunk (the critical path); the total is the wall clock
    timings = {s: max((p["seconds"][s] or 0.0) for p in parts) for s in STAGES}
    timings["trajectory"] = max(p["trajectory_seconds"] for p in parts)
    if parts[0]["kind"] == "joint":  # the joint motion is the kinematics
        timings["kinematics"] = None
        timings["joint_motion"], timings["trajectory"] = timings["trajectory"], None
    row.update(timing_fields(timings, n))
    row["chunks_us_per_sample"] = row["total_us_per_sample"]
    row["total_us_per_sample"] = 1e6 * wall_s / n
    row.update(status="ok", error_stage="", error_type="", error="", wall_s=wall_s,
               worker_pid=",".join(str(p["pid"]) for p in parts))
    return row
