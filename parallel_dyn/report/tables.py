"""Result files: CSV tables, summary.json, in the output contract of the CLI.

Output contract (scripts and benchmarks read it):
- ``torques.csv``: header; ``t`` [s], then one column per actuated joint, named by
  the joint: its effort, a torque [N*m] for a revolute actuator, a force [N] for a
  prismatic one (summary.json's ``effort_units`` names the unit of each);
- ``joint_forces.csv``: ``t`` [s], then ``<joint>_fx, <joint>_fy, <joint>_fz`` per
  passive joint: the reaction force the joint transmits to its child body, world
  axes [N];
- ``joints.csv``: ``t`` [s], then ``<joint>_q, <joint>_v, <joint>_a`` of every joint
  [rad or m, /s, /s^2] (``<joint>_q0, _q1, ...`` for joints with several coordinates);
- ``summary.json``: ``effort_units`` ({actuated joint: 'N*m' or 'N'}), peak efforts
  per joint in SI (``effort_peak``) and in the paper's units (``effort_peak_paper``,
  micro-N*mm or micro-N, ``effort_paper_units``), peak passive forces in N and
  micro-N, and the distribution's regularisation. A quantity whose unit depends on
  the joint is an ``effort`` beside a units table; a fixed unit is in the key's name
  (``_N``, ``_W``, ``_s``).
Unit conversions come from :mod:`parallel_dyn.units` (the only place that defines them).
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .. import kernels
from ..dynamics.pipeline import InverseDynamicsResult
from ..fileio import atomic_write_text, publish
from ..units import N_TO_UN, common_unit, paper_effort_unit
from . import plots as plots_mod


#: Rows formatted at a time by :func:`write_csv` (the text of one chunk is all the
#: memory writing needs beyond the table itself).
CSV_CHUNK_ROWS = 8192


def write_csv(path: Path, header: list[str], table: np.ndarray) -> None:
    """Atomically write a numeric table with a header line (full float precision).

    Every value is written so that it parses back to the same double: by the compiled
    kernels as its shortest such decimal, by the Python ones at ``%.17g``
    (:func:`parallel_dyn.kernels.python.csv_rows`; the same values, other digits);
    ``inf``, ``-inf``, and ``nan`` for any NaN either way. The rows are formatted and
    written in chunks of :data:`CSV_CHUNK_ROWS` into a temporary file, then renamed
    into place: memory does not grow with the file.

    Args:
        path: the CSV file; header: column names, shape (n_cols,);
        table: the values, shape (n_rows, n_cols).
    """
    table = np.asarray(table, float)
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write((",".join(header) + "\n").encode("utf-8"))
            for start in range(0, len(table), CSV_CHUNK_ROWS):
                fh.write(kernels.csv_rows(table[start:start + CSV_CHUNK_ROWS]))
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def strict_json(obj):
    """``obj`` with every non-finite float (an unbounded limit, a missing value) as None.

    JSON has no Infinity or NaN; Python writes them anyway, and other languages'
    parsers refuse the file. NumPy scalars and arrays become Python numbers and lists.
    """
    if isinstance(obj, dict):
        return {str(k): strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict_json(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return str(obj)  # a Path, an enum, ...: its text


def write_json(path: Path, obj) -> None:
    """Atomically write strict JSON (indented; non-finite numbers as null)."""
    atomic_write_text(path, json.dumps(strict_json(obj), indent=2, sort_keys=False,
                                       allow_nan=False) + "\n")


def joints_table(robot, motion) -> tuple[list[str], np.ndarray]:
    """(header, table) of joints.csv: q, v, a of every joint along a motion."""
    model = robot.model
    header, cols = ["t"], [motion.t]
    for j in range(1, model.njoints):
        jm, name = model.joints[j], model.names[j]
        if jm.nq == 1 and jm.nv == 1:
            header += [f"{name}_q", f"{name}_v", f"{name}_a"]
            cols += [motion.q[:, jm.idx_q], motion.v[:, jm.idx_v], motion.a[:, jm.idx_v]]
            continue
        header += [f"{name}_q{i}" for i in range(jm.nq)]
        cols.append(motion.q[:, jm.idx_q:jm.idx_q + jm.nq])
        for kind, arr in (("v", motion.v), ("a", motion.a)):
            header += [f"{name}_{kind}{i}" for i in range(jm.nv)]
            cols.append(arr[:, jm.idx_v:jm.idx_v + jm.nv])
    return header, np.column_stack(cols)


def torques_table(result: InverseDynamicsResult) -> tuple[list[str], np.ndarray]:
    """(header, table) of torques.csv: t [s], then each actuated joint's effort
    [``result.units[joint]``: N*m or N]."""
    return ["t"] + list(result.actuated), np.column_stack([result.t, result.tau])


def joint_forces_table(result: InverseDynamicsResult) -> tuple[list[str], np.ndarray]:
    """(header, table) of joint_forces.csv."""
    header = ["t"]
    cols = [result.t]
    for j in result.passive_joints:
        header += [f"{j}_fx", f"{j}_fy", f"{j}_fz"]
        cols.append(result.joint_force(j))
    return header, np.column_stack(cols)


def peaks(result: InverseDynamicsResult) -> dict:
    """Peak |effort| per actuated joint (a torque [N*m] or a force [N], ``effort_units``)
    and peak |F| per passive joint [N], in SI and paper units."""
    units = result.units
    tau_peak = np.abs(result.tau).max(axis=0)
    f_peak = {j: float(np.linalg.norm(result.joint_force(j), axis=1).max())
              for j in result.passive_joints}
    paper = {j: paper_effort_unit(u) for j, u in units.items()}
    return {
        "effort_units": units,
        "effort_peak": dict(zip(result.actuated, map(float, tau_peak))),
        "effort_paper_units": {j: p[1] for j, p in paper.items()},
        "effort_peak_paper": {j: float(v * paper[j][0]) for j, v in zip(result.actuated, tau_peak)},
        "max_effort_peak": float(tau_peak.max()),
        "max_effort_peak_unit": common_unit(units.values()),
        "passive_force_peak_N": f_peak,
        "passive_force_peak_uN": {j: v * N_TO_UN for j, v in f_peak.items()},
        "max_passive_force_peak_N": max(f_peak.values()) if f_peak else 0.0,
    }


def result_summary(result: InverseDynamicsResult) -> dict:
    """The summary.json content of one inverse-dynamics run."""
    return {
        "robot": result.robot_name,
        "objective": result.objective,
        "actuation_set": result.actuation,
        "actuated_joints": list(result.actuated),
        "passive_joints": list(result.passive_joints),
        "samples": int(len(result.t)),
        "duration_s": float(result.t[-1] - result.t[0]),
        "regularisation": result.problem.regularisation,
        # [effort_units]: N*m for revolute actuators, N for prismatic ones
        "limits": None if result.problem.lower is None else {
            j: [float(lo), float(hi)] for j, lo, hi in
            zip(result.actuated, result.problem.lower, result.problem.upper)},
        # smallest singular value of N over the trajectory [N*m per unit task force]:
        # zero at a type II singularity of the set (a different quantity from the
        # dimensionless measure of parallel_dyn.kinematics.singularity)
        "min_singular_value_N": float(result.dynamics.sigma_N.min()),
        # samples at or around a singularity, computed anyway (singular='warn' only)
        "singular_samples": [int(k) for k in getattr(result, "singular_samples", ())],
        **peaks(result),
    }


def write_inverse_dynamics(result: InverseDynamicsResult, folder: Path, *, plots: bool = True,
                           robot=None) -> dict:
    """Write torques.csv, joint_forces.csv, summary.json (and PNG plots) into ``folder``.

    With ``robot``, also joints.csv (the joint motion, which the viewer replays).
    Returns summary.json's content.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if robot is not None:
        write_csv(folder / "joints.csv", *joints_table(robot, result.motion))
    write_csv(folder / "torques.csv", *torques_table(result))
    write_csv(folder / "joint_forces.csv", *joint_forces_table(result))
    summary = result_summary(result)
    notes = (robot.meta.get("working_mode_notes") or {}) if robot is not None else {}
    if notes:  # what the assembly found at the working modes (importers/mode_checks.py)
        summary["working_mode_notes"] = {k: list(v) for k, v in notes.items()}
    write_json(folder / "summary.json", summary)
    if plots:
        plots_mod.plot_torques({result.objective: result}, folder / "torques.png")
        plots_mod.plot_passive_forces({result.objective: result}, folder / "joint_forces.png")
    return summary
