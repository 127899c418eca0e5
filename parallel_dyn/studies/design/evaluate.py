"""Evaluate designs: build the robot from the generator, run the pipeline, measure.

:func:`evaluate_batch` is the task a worker runs: a :class:`Batch` carries the study
(small, picklable data) and a list of ``(design id, origin, values)``; the worker
builds each robot from the family's generator parameters (in memory: URDF text and
robot.yaml dict, no files, when the family gives them; else in a per-process temporary
folder, removed when the process exits) and returns one JSON-ready record per design.
What every design shares (the family, the base parameters, the trajectory) is prepared
once per process and study (:func:`prepared`).

A design that cannot be evaluated is a record with its reason, never an exception:
``unassemblable`` (the generator or the loader refuses the parameters), ``unreachable``
(a trajectory sample outside the workspace of the working mode), ``singular`` (a type I
crossing, or a type II singularity of the actuation set), ``limit exceeded`` (the
robot's own limits infeasible), or a violated constraint; an unexpected error is
status ``failed`` with its text.
"""
from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ... import kernels
from ...dynamics.pipeline import dynamics_along, prepare, resolve_actuation
from ...errors import (InfeasibleLimitsError, InfeasiblePathError, ParallelDynError,
                       SingularityError, UnreachableError)
from ...importers.native import load_robot, robot_from_spec
from ...kinematics.motions import resolve_trajectory
from ...kinematics.solvers import track
from ...kinematics.workspace import workspace_map
from ...trajectories.base import TaskTrajectory, reference_spiral
from .objectives import (OBJECTIVE_INFO, conditioning_along, cycle_time, dynamic_objectives,
                         min_type_II_along, moving_mass)
from .study import Study

#: Test-only hook: ``PATH`` or ``PATH@N``. The Dask worker that starts the N-th batch
#: of the study (N = 1 by default; batches counted in ``PATH.batches``) creates PATH and
#: exits at once (os._exit), as a killed worker would; once PATH exists nothing happens.
#: Never set outside tests; never acts outside a Dask worker.
CRASH_ONCE_ENV = "PARALLEL_DYN_DESIGN_TEST_CRASH_ONCE"


@dataclass(frozen=True)
class Batch:
    """One task: the study and its designs ``((id, origin, {name: value}), ...)``."""

    study: Study
    designs: tuple


class _Stop(Exception):
    """The evaluation of one design cannot go on (the reason is recorded)."""


# -- building a robot ------------------------------------------------------------------
def robot_from_description(urdf_text: str, spec: dict, *, source: str = "design"):
    """A validated ParallelRobot from URDF text and a robot.yaml dict, without files:
    :func:`parallel_dyn.importers.native.robot_from_spec`, the steps of every schema-1
    robot, on the tree Pinocchio builds from the generator's URDF text (trusted: the
    written-file checks of a user's URDF are skipped). The tests check that a design
    built here and the folder the generator writes give the same numbers to 1e-12.
    """
    return robot_from_spec(spec, pin.buildModelFromXML(urdf_text), source=source)


_TMP: dict = {}


def _process_tmp() -> Path:
    """This process's temporary folder for families without an in-memory generator."""
    if "dir" not in _TMP:
        _TMP["dir"] = Path(tempfile.mkdtemp(prefix="parallel_dyn-design-"))
        atexit.register(shutil.rmtree, _TMP["dir"], True)
    return _TMP["dir"]


def build_robot(family, params, *, source: str = "design"):
    """The robot of a parameters instance (in memory when the family allows it)."""
    if family.urdf is not None and family.spec is not None:
        return robot_from_description(family.urdf(params), family.spec(params), source=source)
    folder = _process_tmp() / "robot"
    shutil.rmtree(folder, ignore_errors=True)
    family.writer(folder, params)
    return load_robot(folder)


# -- what designs share, per process -----------------------------------------------------
@dataclass
class Prepared:
    """A study made ready for evaluation in this process."""

    study: Study
    family: object
    base: object
    trajectory: object | None  # TaskTrajectory (spiral: from the origin, offset per design;
    #                            a builder: None, built per design)


_PREPARED: dict[str, Prepared] = {}


def prepared(study: Study) -> Prepared:
    """The per-process preparation of a study (cached by its fingerprint)."""
    key = study.fingerprint()
    hit = _PREPARED.get(key)
    if hit is not None:
        return hit
    traj = None
    t = study.trajectory
    if t is not None and t.kind == "spiral":
        traj = reference_spiral(t.samples, end=t.end, duration=t.duration)
    elif t is not None and t.kind == "csv":
        nt = (t.table.shape[1] - 1) // 3
        traj = TaskTrajectory(t.table[:, 0], t.table[:, 1:1 + nt], t.table[:, 1 + nt:1 + 2 * nt],
                              t.table[:, 1 + 2 * nt:], tuple(f"c{i}" for i in range(nt)))
    if len(_PREPARED) > 8:
        _PREPARED.clear()
    fam = study.family_entry()
    out = Prepared(study, fam, study.base_parameters(), traj)
    _PREPARED[key] = out
    return out


def design_trajectory(prep: Prepared, robot):
    """The study's trajectory in this robot's task coordinates.

    The spiral (planar, from the origin) is moved to start at the working mode's task
    point; the robot's other task coordinates stay there. A CSV is used as written; a
    builder builds for this robot (``resolve_trajectory``: a builder with a size
    relative to the reach gives each design its own motion; give absolute sizes to
    compare designs on one motion).
    """
    if prep.study.trajectory.kind == "builder":
        return resolve_trajectory(robot, prep.study.trajectory.spec,
                                  working_mode=prep.study.working_mode)
    traj = prep.trajectory
    coords = tuple(robot.task.coordinates)
    if prep.study.trajectory.kind == "csv":
        return TaskTrajectory(traj.t, traj.x, traj.x_dot, traj.x_ddot, coords)
    n, nt = len(traj.t), len(coords)
    task = robot.working_mode(prep.study.working_mode).task
    start = np.zeros(nt) if task is None else np.asarray(task, float)
    if nt == 2 and not np.any(start):
        return TaskTrajectory(traj.t, traj.x, traj.x_dot, traj.x_ddot, coords)
    x, xd, xdd = np.tile(start, (n, 1)), np.zeros((n, nt)), np.zeros((n, nt))
    x[:, :2] += traj.x
    xd[:, :2], xdd[:, :2] = traj.x_dot, traj.x_ddot
    return TaskTrajectory(traj.t, x, xd, xdd, coords)


# -- one design ----------------------------------------------------------------------------
def new_record(study: Study, values: dict, *, design_id: int, origin: str) -> dict:
    """An empty record: every objective and margin None (not computed)."""
    return {"id": int(design_id), "origin": origin,
            "parameters": {k: float(values[k]) for k in study.variables},
            "objectives": {o.label: None for o in study.objectives},
            "margins": dict.fromkeys(margin_names(study)),
            "status": "feasible", "reason": "", "eval_s": 0.0}


def margin_names(study: Study) -> list[str]:
    """Margin columns of a study: reachable, region (with a region), then the constraints."""
    names = ["reachable"] if study.trajectory is not None else []
    if study.region is not None:
        names.append("region")
    return names + [c.label for c in study.constraints]


def evaluate_design(study: Study, values: dict, *, design_id: int = 0, origin: str = "",
                    keep: bool = False):
    """Evaluate one design; returns its record (and, with ``keep``, the computed objects).

    Returns:
        the record dict; with ``keep``, ``(record, details)`` where details holds
        'robot', 'motion', 'results' {mode: InverseDynamicsResult}, 'workspace'.
    """
    t0 = time.perf_counter()
    rec = new_record(study, values, design_id=design_id, origin=origin)
    details: dict = {}
    try:
        _evaluate(prepared(study), values, rec, details)
    except _Stop as stop:
        rec["status"], rec["reason"] = "infeasible", str(stop)
    except Exception as exc:  # noqa: BLE001 - an unexpected error is a recorded result
        rec["status"], rec["reason"] = "failed", f"{type(exc).__name__}: {exc}"
    rec["eval_s"] = time.perf_counter() - t0
    return (rec, details) if keep else rec


def _evaluate(prep: Prepared, values: dict, rec: dict, details: dict) -> None:
    study, fam = prep.study, prep.family
    try:
        params = fam.apply(prep.base, values)
        robot = build_robot(fam, params, source=f"{study.family} design {rec['id']}")
    except (ValueError, ZeroDivisionError, IndexError, ParallelDynError) as exc:
        raise _Stop(f"unassemblable: {_one_line(exc)}") from None
    details["robot"], details["parameters"] = robot, params
    for o in study.objectives:
        if o.name == "moving_mass":
            rec["objectives"][o.label] = moving_mass(robot)
    reasons = []
    if study.region is not None:
        reasons += _region(study, robot, rec, details)
    if study.trajectory is not None:
        reasons += _along_motion(prep, robot, rec, details)
    if reasons:
        raise _Stop("; ".join(reasons))


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def _set_for(robot, mode: str | None, actuation: str | None, study: Study) -> str:
    return resolve_actuation(robot, mode or study.distribution, actuation)


def _along_motion(prep: Prepared, robot, rec: dict, details: dict) -> list[str]:
    study = prep.study
    try:
        motion = track(robot, design_trajectory(prep, robot), working_mode=study.working_mode)
    except UnreachableError as exc:
        rec["margins"]["reachable"] = -float(exc.distance)
        raise _Stop(f"unreachable: {_one_line(exc)}") from None
    except SingularityError as exc:
        raise _Stop(f"singular: {exc.kind or 'type I'}: {_one_line(exc)}") from None
    rec["margins"]["reachable"] = 0.0
    details["motion"] = motion
    reasons = []
    for c in study.constraints:
        if c.name == "type_II" and c.over == "motion":
            joints = robot.actuation(_set_for(robot, None, c.actuation, study))
            worst = min_type_II_along(robot, motion, joints)
            rec["margins"][c.label] = worst - c.bound
            if worst < c.bound:
                reasons.append(f"type II below bound: measure {worst:.4g} < {c.bound:.4g} "
                               f"along the motion ({', '.join(joints)})")
    for o in study.objectives:
        if o.name == "conditioning" and o.over == "motion":
            joints = robot.actuation(_set_for(robot, None, o.actuation, study))
            rec["objectives"][o.label] = float(conditioning_along(robot, motion, joints).min())
    modes = list(dict.fromkeys([o.mode for o in study.objectives
                                if OBJECTIVE_INFO[o.name][3] and o.name != "cycle_time"]
                               + [c.mode for c in study.constraints if c.name == "torque_limit"]))
    results = {}
    for mode in modes:
        try:
            plan = prepare(robot, motion, mode)
            # the motion was tracked here: no check of its loops (inverse_dynamics
            # checks a motion given to it), its det_A is the path check's det A_I
            results[mode] = dynamics_along(robot, motion, mode, plan, tracked=True)
        except SingularityError as exc:
            reasons.append(f"singular: type II of the {mode} actuation set: {_one_line(exc)}")
            raise _Stop("; ".join(reasons)) from None
        except InfeasibleLimitsError as exc:
            reasons.append(f"limit exceeded: robot limits infeasible ({mode}): {_one_line(exc)}")
            raise _Stop("; ".join(reasons)) from None
    details["results"] = results
    wanted: dict = {}  # {mode: the torque objectives of that mode's result}, each once
    for o in study.objectives:
        if o.mode is not None and o.name != "cycle_time":
            wanted.setdefault(o.mode, {})[o.name] = None
    for c in study.constraints:
        if c.name == "torque_limit":
            wanted.setdefault(c.mode, {})["peak_torque"] = None
    values = {mode: dynamic_objectives(tuple(names), results[mode])
              for mode, names in wanted.items()}
    for o in study.objectives:
        if o.name == "cycle_time":
            reasons += _cycle_time(robot, motion, o, study, rec)
        elif o.mode is not None:
            rec["objectives"][o.label] = values[o.mode][o.name]
    for c in study.constraints:
        if c.name == "torque_limit":
            peak = values[c.mode]["peak_torque"]
            rec["margins"][c.label] = c.bound - peak
            if peak > c.bound:
                reasons.append(f"torque limit exceeded: peak {peak:.4g} N*m > {c.bound:.4g} N*m "
                               f"({c.mode})")
    return reasons


def _cycle_time(robot, motion, o, study: Study, rec: dict) -> list[str]:
    """The cycle_time objective into rec; the reasons a design has none."""
    try:
        rec["objectives"][o.label] = cycle_time(robot, motion,
                                                _set_for(robot, o.mode, o.actuation, study), o)
    except InfeasiblePathError as exc:
        return [f"limit exceeded: no time law within the limits ({o.label}): {_one_line(exc)}"]
    except SingularityError as exc:
        return [f"singular: {exc.kind or 'type II'} ({o.label}): {_one_line(exc)}"]
    return []


def _region(study: Study, robot, rec: dict, details: dict) -> list[str]:
    r = study.region
    sets = {_set_for(robot, None, x.actuation, study)
            for x in list(study.objectives) + list(study.constraints)
            if getattr(x, "over", "motion") == "region"}
    try:
        wmap = workspace_map(robot, axes=r.axes, u_range=r.ranges[0], v_range=r.ranges[1],
                             resolution=r.resolution, fixed=dict(r.fixed),
                             working_mode=study.working_mode, sets=sorted(sets) or None)
    except (ParallelDynError, np.linalg.LinAlgError) as exc:
        raise _Stop(f"region not covered: {_one_line(exc)}") from None
    details["region"] = wmap
    covered = float(wmap.reachable.mean())
    rec["margins"]["region"] = covered - 1.0
    reasons = []
    if covered < 1.0:
        reasons.append(f"region not covered: {int((~wmap.reachable).sum())} of "
                       f"{wmap.reachable.size} region points outside the workspace of the "
                       "working mode")
    for o in study.objectives:
        if o.name == "conditioning" and o.over == "region":
            s = _set_for(robot, None, o.actuation, study)
            vals = wmap.conditioning[s][wmap.reachable]
            rec["objectives"][o.label] = float(vals.min()) if vals.size else None
    for c in study.constraints:
        if c.name == "type_II" and c.over == "region":
            s = _set_for(robot, None, c.actuation, study)
            vals = wmap.type_II[s][wmap.reachable]
            if vals.size:
                worst = float(vals.min())
                rec["margins"][c.label] = worst - c.bound
                if worst < c.bound:
                    reasons.append(f"type II below bound: measure {worst:.4g} < {c.bound:.4g} "
                                   f"over the region ({', '.join(robot.actuation(s))})")
    return reasons


# -- the task -------------------------------------------------------------------------------
_ALLOCATOR: dict = {}


def _in_dask_worker() -> bool:
    try:
        from distributed import get_worker  # deferred: optional (Dask workers)
        get_worker()
    except (ImportError, ValueError):
        return False
    return True


def _worker_allocator() -> None:
    """In a Dask worker process, once: glibc keeps freed memory and serves the kernels'
    arrays from its heap (:func:`parallel_dyn.kernels.retain_freed_memory`; the nanny's
    ``MALLOC_TRIM_THRESHOLD_`` otherwise makes each of them a fresh mmap)."""
    pid = os.getpid()
    if _ALLOCATOR.get("pid") != pid and _in_dask_worker():
        kernels.retain_freed_memory()
        _ALLOCATOR["pid"] = pid


def _maybe_crash_for_test() -> None:
    value = os.environ.get(CRASH_ONCE_ENV)
    if not value:
        return
    try:
        from distributed import get_worker  # deferred: optional (Dask workers)
        get_worker()
    except (ImportError, ValueError):
        return  # not in a Dask worker: never kill the caller's process
    path, _, nth = value.partition("@")
    if os.path.exists(path):
        return
    fd = os.open(path + ".batches", os.O_CREAT | os.O_APPEND | os.O_WRONLY)
    os.write(fd, b".")
    os.close(fd)
    if os.path.getsize(path + ".batches") < int(nth or 1):
        return
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    os._exit(17)


def evaluate_batch(batch: Batch) -> list[dict]:
    """Evaluate the designs of one task, in order; one record each (see module docstring)."""
    _maybe_crash_for_test()
    _worker_allocator()
    pid = os.getpid()
    out = []
    # the executor runs one task per worker process and core: kernels on one thread each
    # (their default, every core, would put several threads on each core)
    with kernels.single_thread():
        for design_id, origin, values in batch.designs:
            rec = evaluate_design(batch.study, values, design_id=design_id, origin=origin)
            rec["worker"] = pid
            out.append(rec)
    return out
