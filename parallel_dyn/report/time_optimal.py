"""Output files of a time-optimal run (``parallel-dyn time-optimal``).

In the output folder:

- ``trajectory.csv``: the timed motion in the trajectory format of docs/trajectories.md
  (``t`` [s], the task coordinates, then ``v<c>``, then ``a<c>``), one row per grid point, so
  that ``parallel-dyn inverse-dynamics ROBOT --trajectory DIR/trajectory.csv`` replays
  it (its accelerations jump at the grid points, each given just after its point: the
  CSV check accepts such jumps, see :func:`~parallel_dyn.trajectories.files.piecewise_residual`);
- ``torques.csv``, ``joint_forces.csv``, ``joints.csv``: the inverse-dynamics tables
  of the timed motion (:func:`~parallel_dyn.report.tables.write_inverse_dynamics`);
- ``open_loop_torques.csv``: torques.csv with the torques just before each grid point
  as a second row at the same time (a torques table with jumps, the input of
  ``parallel-dyn simulate``);
- ``time_law.csv``: ``s, t, sd, sdd, mvc`` per grid point [-, s, 1/s, 1/s^2, 1/s];
- ``summary.json``: ``duration_s``, the grid, the actuation set and limits, and which
  constraint is active on which stretch (``active_stretches``), beside the
  inverse-dynamics summary (``inverse_dynamics``);
- ``phase_plane.png`` (sd against s with the maximum velocity curve and the
  controllable sets) and ``torques_vs_limits.png``.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ..dynamics.time_optimal import TimeOptimalResult
from .plots import panel_letter, pyplot, save
from .tables import result_summary, write_csv, write_inverse_dynamics, write_json
from ..trajectories.base import TaskTrajectory
from ..fileio import atomic_write_text


def trajectory_table(result: TimeOptimalResult, coordinates) -> tuple[list[str], np.ndarray]:
    """(header, table) of trajectory.csv (TaskTrajectory.to_csv_rows: t, the coordinates,
    their v<c>, their a<c>); a joint path is written by its task motion."""
    tr = result.trajectory
    task = TaskTrajectory(tr.t, tr.x, tr.x_dot, tr.x_ddot, tuple(coordinates))
    return task.to_csv_rows()


def summary(result: TimeOptimalResult, robot_name: str) -> dict:
    """The summary.json content of a time-optimal run."""
    return {
        "robot": robot_name,
        "duration_s": result.duration,
        "grid": int(len(result.s)),
        "samples_per_interval": result.samples_per_interval,
        "samples": int(len(result.result.t)),
        "planned_limit_fraction_min": float(np.min(result.limit_scale)),
        "actuation_set": result.actuation,
        "actuated_joints": list(result.result.actuated),
        "distribution": result.objective,
        "effort_limits": {j: list(v) for j, v in result.limits.items()},
        "effort_units": result.result.units,
        "velocity_limits": result.velocity_limits,
        "passive_force_limits_N": result.force_limits,
        "peak_effort_over_limit": {
            j: float(np.max(np.maximum(np.r_[result.tau[:, k], result.tau_before[:, k]]
                                       / result.limits[j][1],
                                       np.r_[result.tau[:, k], result.tau_before[:, k]]
                                       / result.limits[j][0])))
            for k, j in enumerate(result.result.actuated)},
        "active_stretches": result.stretches(),
        "inverse_dynamics": result_summary(result.result),
    }


def write_time_optimal(result: TimeOptimalResult, folder: Path, robot, *,
                       plots: bool = True, extra: dict | None = None) -> dict:
    """Write the files of the module docstring into ``folder``; returns summary.json's
    content (``extra``: more entries for it, e.g. the CLI's options and replay command)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_inverse_dynamics(result.result, folder, plots=False, robot=robot)
    write_csv(folder / "trajectory.csv", *trajectory_table(result, robot.task.coordinates))
    t_ol, tau_ol = result.open_loop_torques()
    write_csv(folder / "open_loop_torques.csv", ["t", *result.result.actuated],
              np.column_stack([t_ol, tau_ol]))
    write_csv(folder / "time_law.csv", ["s", "t", "sd", "sdd", "mvc"],
              np.column_stack([result.s, result.t, result.sd, result.sdd, result.mvc]))
    content = {**summary(result, robot.name), **(extra or {})}
    write_json(folder / "summary.json", content)
    if plots:
        plot_phase_plane(result, folder / "phase_plane.png")
        plot_torques_vs_limits(result, folder / "torques_vs_limits.png")
    return content


def plot_phase_plane(result: TimeOptimalResult, path: Path) -> None:
    """Path speed sd against path position s: the MVC, the controllable sets, the law."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.6), layout="constrained")
    finite = np.isfinite(result.mvc)
    top = 1.3 * float(np.max(result.sd)) if np.any(result.sd > 0) else 1.0
    ax.plot(result.s[finite], np.minimum(result.mvc[finite], 10 * top), color="0.4", lw=1,
            label="maximum velocity curve")
    ax.fill_between(result.s, result.controllable[:, 0], result.controllable[:, 1],
                    color="C0", alpha=0.15, label="controllable sets")
    ax.plot(result.s, result.sd, color="C3", lw=1.5,
            label=f"time-optimal law ({result.duration:.4g} s)")
    ax.set_ylim(0, top)
    ax.set_xlabel("path position s [-]")
    ax.set_ylabel("path speed ṡ [1/s]")
    ax.set_title(f"phase plane, actuation '{result.actuation}'", fontsize=9)
    ax.legend(fontsize=8)
    save(fig, path)


def plot_torques_vs_limits(result: TimeOptimalResult, path: Path) -> None:
    """Every actuator's torque against time with its limits, one panel per actuator."""
    plt = pyplot()
    joints = result.result.actuated
    fig, axes = plt.subplots(len(joints), 1, figsize=(6.0, 1.8 * len(joints) + 0.6),
                             sharex=True, squeeze=False, layout="constrained")
    for k, (ax, j) in enumerate(zip(axes[:, 0], joints)):
        lo, hi = result.limits[j]
        unit = result.result.units[j]
        ax.plot(result.result.t, result.tau[:, k], color=f"C{k}",
                label=f"{'f' if unit == 'N' else 'τ'} {j}")
        ax.axhline(hi, color="k", ls="--", lw=0.8)
        ax.axhline(lo, color="k", ls="--", lw=0.8, label="limits")
        ax.set_ylabel("[N·m]" if unit == "N*m" else f"[{unit}]")
        ax.legend(fontsize=8, loc="upper right")
        panel_letter(ax, k)
    axes[-1, 0].set_xlabel("t [s]")
    save(fig, path)


def write_comparison(durations: dict, folder: Path, *, plots: bool = True) -> None:
    """compare_actuation.csv (set, duration [s]) and compare_actuation.png (bars)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["actuation_set", "duration_s"])
    for name, d in durations.items():
        w.writerow([name, repr(float(d))])
    atomic_write_text(Path(folder) / "compare_actuation.csv", buf.getvalue())
    if plots:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(1.6 * len(durations) + 2.0, 3.0), layout="constrained")
        names = list(durations)
        bars = ax.bar(names, [durations[n] for n in names], color=[f"C{k}" for k in range(len(names))])
        ax.bar_label(bars, fmt="%.4g s", fontsize=8)
        ax.set_ylabel("time-optimal duration [s]")
        ax.set_title("same path, same limits", fontsize=9)
        save(fig, Path(folder) / "compare_actuation.png")
