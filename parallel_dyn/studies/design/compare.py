"""The report's compared designs: each reloaded from its robot folder and measured.

For every compared design (the start and the chosen ones) :func:`compare_one` reloads
the robot from the folder the family's writer made, tracks the study's motion, runs
``inverse_dynamics`` in every distribution mode, and writes its figures: torques and
passive-joint forces by mode, the workspace map (:mod:`parallel_dyn.report.plots`). It
returns the numbers of the report and of summary.json's ``compared``, and the type II
measures along the motion (:mod:`parallel_dyn.kinematics.singularity`) for the figure
that puts every design in one panel.

The designs are independent tasks: :func:`compare_designs` runs them on the study's
embedded Dask cluster when it has one (its workers share this machine's files), all
submitted at once so that the caller draws its own figures meanwhile, else one by one
in this process. The numbers are the same either way (each task computes alone).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ... import kernels
from ...dynamics.pipeline import inverse_dynamics, resolve_actuation
from ...errors import ParallelDynError
from ...importers.native import load_robot
from ...kinematics import singularity
from ...kinematics.solvers import track
from ...kinematics.workspace import workspace_map
from ...report import plots
from ...report.tables import peaks
from ..executor import TaskFailure, started_tasks
from .evaluate import design_trajectory, prepared
from .study import Study


@dataclass(frozen=True)
class CompareTask:
    """One compared design: its label, id, robot folder and the figures' folder."""

    study: Study
    label: str
    design_id: int
    folder: str
    figdir: str
    one_thread: bool = False  # on a worker: one per core, so its kernels on one thread


def compare_modes(study: Study) -> list[str]:
    """The distribution modes the report computes (the study's, or the family's)."""
    return list(study.report.modes or
                study.family_entry().supported_modes(study.base_parameters()))


def compare_one(task: CompareTask) -> dict:
    """Reload one design from its folder, compute its numbers and write its figures
    (the kernels on one thread with ``task.one_thread``: the same numbers).

    Returns:
        {'entry': the design's numbers (JSON-ready), 'figures': {key: file name},
        'type_II': (t (n,), {set: measure (n,)}) or None, 'bound_set': the actuation set
        of the study's type II constraint, or None}.
    """
    if task.one_thread:
        with kernels.single_thread():
            return compare_one(dataclasses.replace(task, one_thread=False))
    study, label, figdir = task.study, task.label, Path(task.figdir)
    out = {"entry": {"id": int(task.design_id)}, "figures": {}, "type_II": None,
           "bound_set": None}
    entry = out["entry"]
    try:
        robot = load_robot(Path(task.folder))
    except ParallelDynError as exc:
        entry["error"] = str(exc)
        return out
    entry["moving_mass_kg"] = float(sum(robot.model.inertias[i].mass
                                        for i in range(1, robot.model.njoints)))
    motion = None
    if study.trajectory is not None:
        try:
            motion = track(robot, design_trajectory(prepared(study), robot),
                           working_mode=study.working_mode)
        except ParallelDynError as exc:
            entry["error"] = str(exc)
    if motion is not None:
        results, peak = {}, {}
        for mode in compare_modes(study):
            try:
                results[mode] = inverse_dynamics(robot, motion, mode,
                                                 working_mode=study.working_mode)
                p = peaks(results[mode])
                peak[mode] = {"effort": p["max_effort_peak"],
                              "effort_unit": p["max_effort_peak_unit"],
                              "passive_force_N": p["max_passive_force_peak_N"]}
            except ParallelDynError as exc:
                peak[mode] = {"error": str(exc)}
        entry["peaks"] = peak
        if results:
            plots.plot_torques(results, figdir / f"torques_{label}.png")
            plots.plot_passive_forces(results, figdir / f"passive_forces_{label}.png")
            out["figures"][f"torques_{label}"] = f"torques_{label}.png"
            out["figures"][f"passive_forces_{label}"] = f"passive_forces_{label}.png"
        meas = singularity.along(robot, motion.q)
        for c in study.constraints:
            if c.name == "type_II":
                out["bound_set"] = resolve_actuation(robot, study.distribution, c.actuation)
                break
        out["type_II"] = (motion.t, meas["type_II"])
        entry["min_type_II"] = {s: float(v.min()) for s, v in meas["type_II"].items()}
    if study.report.workspace and robot.task.size >= 2:
        kw = {}
        if study.region is not None:
            kw = {"axes": study.region.axes, "u_range": study.region.ranges[0],
                  "v_range": study.region.ranges[1], "fixed": dict(study.region.fixed)}
        try:
            wmap = workspace_map(robot, resolution=study.report.workspace_resolution,
                                 working_mode=study.working_mode, **kw)
            path_xy = motion.x[:, :2] if motion is not None and "axes" not in kw else None
            plots.plot_workspace(wmap, figdir / f"workspace_{label}.png", path_xy=path_xy)
            out["figures"][f"workspace_{label}"] = f"workspace_{label}.png"
            du, dv = np.ptp(wmap.u) / (len(wmap.u) - 1), np.ptp(wmap.v) / (len(wmap.v) - 1)
            entry["workspace_area"] = float(wmap.reachable.sum() * du * dv)
            entry["workspace_axes"] = list(wmap.axes)
        except ParallelDynError as exc:
            entry["workspace_error"] = str(exc)
    return out


def compare_designs(study: Study, robots: dict, ids: dict, figdir: Path, *, client=None):
    """Start the compared designs' tasks (on ``client``'s cluster, or in this process
    as the result is iterated); returns an iterator of ``(label, compare_one's dict)``
    in completion order, to be gathered with :func:`gather_compared`.

    Args:
        robots: {label: robot folder}; ids: {label: design id}; figdir: the figures'
        folder (on this machine: pass a client only of a local cluster).
    """
    labels = list(robots)
    items = [CompareTask(study, label, int(ids[label]), str(robots[label]), str(figdir),
                         one_thread=client is not None) for label in labels]
    running = started_tasks(compare_one, items, client=client)
    return ((labels[i], result) for i, result in running)


def gather_compared(study: Study, robots: dict, running) -> dict:
    """The compared designs' results, in the order of ``robots``: {'modes', 'designs':
    {label: entry}, 'figures': {key: file}, 'type_II': {label: (t, {set: measure})},
    'bound_set'}.

    Raises:
        ParallelDynError: a task failed (its error text).
    """
    done = {}
    for label, result in running:
        if isinstance(result, TaskFailure):
            raise ParallelDynError(f"the report's design '{label}' could not be computed: "
                                   f"{result}")
        done[label] = result
    out = {"modes": compare_modes(study), "designs": {}, "figures": {}, "type_II": {},
           "bound_set": None}
    for label in robots:
        r = done[label]
        out["designs"][label] = r["entry"]
        out["figures"].update(r["figures"])
        if r["type_II"] is not None:
            out["type_II"][label] = r["type_II"]
            if out["bound_set"] is None:
                out["bound_set"] = r["bound_set"]
    return out
