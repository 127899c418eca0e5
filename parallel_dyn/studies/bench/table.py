"""The tidy tables of a suite: results.csv (one row per run), results_joints.csv, results.json.

Units are in the column names (``_N``, ``_W``, ``_s``, ``_us_per_sample``), except
the actuators' efforts (``effort_peak``, ``effort_rms``, ``effort_limit``), whose unit
is the row's ``effort_unit``: N*m for revolute actuators (torques), N for prismatic ones
(forces), 'N*m or N' for a set that mixes them;
``loop_residual_max``, ``task_residual_max`` and the replay errors are in metres for
position rows and radians for rotation rows. An empty cell is a figure that does
not apply (a replay not asked for, a failed run).
"""
from __future__ import annotations

import csv
import io
import json

from ...fileio import atomic_write_text
from .journal import clean

IDENTITY = ("run_id", "suite", "robot", "robot_source", "trajectory", "trajectory_kind",
            "requested_samples", "samples", "duration_s", "distribution", "actuation", "limits",
            "effort_limit", "effort_unit", "working_mode", "engines", "baseline", "round_trip",
            "workers", "repeats", "time_optimal")
SIZES = ("dof", "nq", "nv", "joints", "loops", "constraint_rows", "n_act", "redundancy")
QUALITY = ("effort_peak", "effort_rms", "passive_force_peak_N", "passive_force_rss_peak_N",
           "power_peak_W", "power_abs_peak_W", "loop_residual_max", "task_residual_max",
           "min_singular_value_N", "replay_pinocchio_error_max", "replay_pinocchio_loop_max",
           "replay_mujoco_error_max", "replay_mujoco_loop_max", "mujoco_id_residual",
           "round_trip_acceleration", "round_trip_loop_forces", "baseline_agreement",
           "time_optimal_duration_s")
TIMINGS = ("trajectory_us_per_sample", "kinematics_us_per_sample",
           "inverse_dynamics_us_per_sample", "distribution_us_per_sample",
           "joint_forces_us_per_sample", "total_us_per_sample", "chunks_us_per_sample",
           "replay_pinocchio_us_per_sample", "replay_mujoco_us_per_sample",
           "baseline_us_per_sample", "speedup", "time_optimal_us_per_sample")
#: Verdicts on the quality figures: the replay figures beyond verify's targets (task.quality_flags).
FLAGS = ("quality_flags",)
STATUS = ("status", "error_stage", "error_type", "error", "started", "finished", "wall_s",
          "worker_pid")
COLUMNS = IDENTITY + SIZES + QUALITY + FLAGS + TIMINGS + STATUS
JOINT_COLUMNS = ("run_id", "robot", "distribution", "actuation", "joint", "role",
                 "effort_peak", "effort_rms", "effort_unit", "passive_force_peak_N")


def _cell(v) -> str:
    v = clean(v)
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def csv_text(rows, columns=COLUMNS) -> str:
    """The CSV text of rows (dicts) on the given columns."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def joint_rows(rows) -> list[dict]:
    """One row per (run, joint) of the per-joint figures of successful runs."""
    out = []
    for r in rows:
        pj = r.get("per_joint")
        if r.get("status") != "ok" or not pj:
            continue
        base = {k: r.get(k) for k in ("run_id", "robot", "distribution", "actuation")}
        for j, peak in pj["effort_peak"].items():
            out.append({**base, "joint": j, "role": "actuated", "effort_peak": peak,
                        "effort_rms": pj["effort_rms"][j], "effort_unit": pj["effort_units"][j]})
        for j, f in pj["passive_force_peak_N"].items():
            out.append({**base, "joint": j, "role": "passive", "passive_force_peak_N": f})
    return out


def counts(rows) -> dict:
    """Runs per status."""
    out = {"ok": 0, "error": 0, "unsupported": 0, "skipped": 0}
    for r in rows:
        out[r.get("status", "error")] = out.get(r.get("status", "error"), 0) + 1
    return out


def write_tables(folder, rows, *, suite, complete: bool) -> None:
    """results.csv, results_joints.csv and results.json into ``folder``."""
    atomic_write_text(folder / "results.csv", csv_text(rows))
    atomic_write_text(folder / "results_joints.csv", csv_text(joint_rows(rows), JOINT_COLUMNS))
    doc = {"suite": suite.name, "description": suite.description, "complete": complete,
           "counts": counts(rows), "columns": list(COLUMNS),
           "units": "SI; effort_peak, effort_rms and effort_limit in each row's effort_unit (N*m "
                    "for revolute actuators, N for prismatic ones); *_us_per_sample in "
                    "microseconds per trajectory sample; residuals and replay errors in m "
                    "(rad for rotation rows)",
           "runs": rows}
    atomic_write_text(folder / "results.json", json.dumps(clean(doc), indent=1) + "\n")
