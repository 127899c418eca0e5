"""The paper's numerical study (sections 3-5) on the library's generic pipeline.

``run_paper_study(folder)`` tracks the reference spiral on the 3-RRR, computes the
three distribution modes of section 5 (plus minimum norm), and writes:

- ``trajectory.csv``: t, x, y, vx, vy, ax, ay (Figs 3-4);
- ``joints.csv``: t and q, v, a of every joint (Figs 5-6);
- ``singularity.csv``: the type I and type II measures along the path;
- ``modes/<mode>/{torques.csv, joint_forces.csv, summary.json}``: each mode in the
  inverse-dynamics output contract (Figs 7-9);
- ``summary.json``: peak efforts per mode and joint (the 3-RRR's actuators are
  revolute: torques in N*m and micro-N*mm, ``effort_units``), ratios between modes,
  and the paper's reported values for comparison;
- ``fig*.png`` (and .svg): the figures, and the workspace/singularity map;
- ``tracking.csv``, ``tracking_<mode>.csv``, ``verify.json``, ``fig10_tracking.png``:
  section 6, the torques replayed open loop in our simulator and in MuJoCo
  (:mod:`parallel_dyn.studies.verify`).
Nothing here is specific to the 3-RRR except the choice of robot and trajectory.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from ..report import plots
from ..kinematics import singularity
from ..importers import load_robot
from ..kinematics.solvers import track
from ..dynamics.pipeline import InverseDynamicsResult, inverse_dynamics
from ..report.tables import (joints_table, peaks, result_summary, write_csv, write_inverse_dynamics,
                     write_json)
from ..trajectories.base import reference_spiral
from .verify import verify, write_verification
from ..kinematics.workspace import workspace_map
from ..report.plots import plot_workspace

#: Section 5 of the paper: (mode, objective); actuation follows the objective.
PAPER_MODES = ("non-redundant", "min-force", "min-power", "min-norm")
#: The stages of :func:`run_paper_study`, in order; ``progress(k)`` follows stage k.
PAPER_STAGES = ("tracking", *PAPER_MODES, "figures", "workspace map", "replay in both engines")
#: The paper's Adams tracking errors [m] (section 6), drawn on Fig 10 for comparison.
PAPER_ADAMS_ERROR = {"x": 0.4e-3, "y": 0.9e-3}
#: Values the paper reports (read off its figures and text), in its units.
PAPER_REPORTED = {
    "max_effort_peak_paper": {"non-redundant": 6e8, "min-force": 3e8},  # torques [uN*mm]
    "passive_force_peak_uN": {"min-force": 1e6, "min-power": 2e6},
    "note": "min-power torques lie between the two; Adams tracked P within 0.4 mm (x), 0.9 mm (y)",
}


def absolute_link_rates(robot, motion) -> tuple[dict, dict]:
    """World angular rate and acceleration about z of each joint's child body [rad/s, rad/s^2].

    For the 3-RRR these are the paper's alpha_dot (A_i) and beta_dot (B_i).
    """
    model, data = robot.model, robot.data
    names = [n for n in robot.joint_names if robot.joint_kind(n) == "revolute"]
    rate = {n: np.zeros(len(motion.t)) for n in names}
    acc = {n: np.zeros(len(motion.t)) for n in names}
    for k in range(len(motion.t)):
        pin.forwardKinematics(model, data, motion.q[k], motion.v[k], motion.a[k])
        for n in names:
            j = model.getJointId(n)
            R = data.oMi[j].rotation
            rate[n][k] = (R @ data.v[j].angular)[2]
            acc[n][k] = (R @ data.a[j].angular)[2]
    return rate, acc


def run_paper_study(folder: Path, *, robot_name: str = "3rrr", samples: int = 1000,
                    svg: bool = True, workspace_resolution: int = 81,
                    progress=None, verification: bool = True) -> dict:
    """Run the study and write its files into ``folder``. Returns summary.json's content.

    With ``verification`` (section 6), every mode's torques are also replayed open loop
    in our simulator and MuJoCo: tracking.csv, verify.json, fig10_tracking.png.

    Args:
        progress: optional callable(k), called when stage k of :data:`PAPER_STAGES`
            is done (a skipped stage is reported done too).
    """
    def done(stage: str) -> None:
        if progress is not None:
            progress(PAPER_STAGES.index(stage))

    folder = Path(folder)
    robot = load_robot(robot_name)
    traj = reference_spiral(samples)
    motion = track(robot, traj)
    header, table = traj.to_csv_rows()
    write_csv(folder / "trajectory.csv", header, table)
    write_csv(folder / "joints.csv", *joints_table(robot, motion))
    sing = singularity.along(robot, motion.q)
    sh, scols = ["t", "type_I"], [motion.t, sing["type_I"]]
    for s, vals in sing["type_II"].items():
        sh.append(f"type_II_{s}")
        scols.append(vals)
    write_csv(folder / "singularity.csv", sh, np.column_stack(scols))
    done("tracking")

    results: dict[str, InverseDynamicsResult] = {}
    for mode in PAPER_MODES:
        results[mode] = inverse_dynamics(robot, motion, mode)
        write_inverse_dynamics(results[mode], folder / "modes" / mode, plots=False)
        done(mode)

    all_act = sorted({j for r in results.values() for j in r.actuated})
    modes_summary = {}
    for mode, res in results.items():
        s = result_summary(res)
        tau_all = res.tau_for(all_act)
        s["effort_peak_all_joints"] = dict(zip(all_act, map(float, np.abs(tau_all).max(axis=0))))
        s["effort_units_all_joints"] = robot.effort_units(all_act)
        s["power_objective_max_W2"] = float(res.power_objective().max())
        s["passive_force_sum_max_N2"] = float(res.passive_force_sum().max())
        modes_summary[mode] = s
    pk = {m: peaks(r) for m, r in results.items()}
    nr, mf, mp = pk["non-redundant"], pk["min-force"], pk["min-power"]
    summary = {
        "robot": robot.name,
        "trajectory": {"kind": "reference spiral (docs/paper-study.md)", "samples": samples,
                       "duration_s": float(traj.t[-1]), "end_m": traj.x[-1].tolist()},
        "modes": modes_summary,
        "ratios": {
            "effort_peak_min_force_over_non_redundant":
                mf["max_effort_peak"] / nr["max_effort_peak"],
            "effort_peak_min_power_over_non_redundant":
                mp["max_effort_peak"] / nr["max_effort_peak"],
            "passive_force_peak_min_power_over_min_force":
                mp["max_passive_force_peak_N"] / mf["max_passive_force_peak_N"],
        },
        "singularity": {
            "min_type_I": float(sing["type_I"].min()),
            "min_type_II": {s: float(v.min()) for s, v in sing["type_II"].items()},
        },
        "paper_reported": PAPER_REPORTED,
        "units": {"effort": "per joint in modes.<mode>.effort_units: N*m for a revolute "
                            "actuator (x 1e9 = micro-N*mm), N for a prismatic one (x 1e6 = "
                            "micro-N)",
                  "force": "N (x 1e6 = micro-N)"},
    }

    plots.plot_trajectory(traj, folder / "fig3_4_trajectory.png", svg=svg)
    rate, acc = absolute_link_rates(robot, motion)
    plots.plot_link_rates(motion.t, rate, acc, folder / "fig5_6_joint_rates.png", svg=svg)
    plots.plot_torques({m: results[m] for m in PAPER_MODES[:3]}, folder / "fig7_torques.png",
                       paper_units=True, svg=svg)
    plots.plot_passive_forces({m: results[m] for m in PAPER_MODES[1:3]},
                              folder / "fig8_9_passive_forces.png", paper_units=True, svg=svg)
    done("figures")
    if workspace_resolution:
        wmap = workspace_map(robot, resolution=workspace_resolution)
        write_csv(folder / "workspace.csv", *wmap.table())
        plot_workspace(wmap, folder / "fig1_workspace_singularity.png", svg=svg, path_xy=traj.x)
        summary["workspace"] = {
            "reachable_points": int(wmap.reachable.sum()), "grid": list(wmap.reachable.shape),
            "type_II_sign_change_inside": {
                s: bool(np.nanmin(d) < 0 < np.nanmax(d)) for s, d in wmap.det_II.items()
                if np.any(np.isfinite(d))},
            "min_type_II": {s: float(np.nanmin(v)) for s, v in wmap.type_II.items()},
            # sides of the sampled range the reachable set touches (the map is cut there)
            "cut_by_range": wmap.cut_sides(),
        }
    done("workspace map")
    if verification:
        summary["verification"] = _verification_step(robot, motion, results, folder, svg=svg)
    done("replay in both engines")
    write_json(folder / "summary.json", summary)
    return summary


# -- section 6: the Adams check, replayed in our simulator and MuJoCo (issue 3) -------------------
#: Why the MuJoCo replay is missing when it is (summary.json's verification.engines_missing).
MUJOCO_MISSING = ("the replay in MuJoCo was skipped: mujoco is not installed "
                  "(pip install 'parallel-dyn[mujoco]')")


def _verification_step(robot, motion, results: dict, folder: Path, *, svg: bool) -> dict:
    """Replay every mode's torques open loop in both engines (MuJoCo if installed).

    Writes tracking.csv (min-force, the paper's check), tracking_<mode>.csv,
    verify.json and fig10_tracking.png; returns the maxima for summary.json.
    Our step is the sample interval, at most 1 ms (coarse samplings are sub-stepped).
    """
    missing = {}
    try:
        import mujoco  # noqa: F401 - deferred: mujoco is optional, only checked here
        engines = ("pinocchio", "mujoco")
    except ImportError:
        engines = ("pinocchio",)
        missing["mujoco"] = MUJOCO_MISSING
    dt = min(float(np.min(np.diff(motion.t))), 1e-3)
    report = verify(robot, motion, PAPER_MODES, engines=engines, dt=dt, results=results)
    ver = write_verification(report, folder, primary="min-force", svg=svg,
                             figure="fig10_tracking.png",
                             reference={c: (v, "paper (Adams)") for c, v in PAPER_ADAMS_ERROR.items()})
    out = {"engines": list(engines), "engines_missing": missing,
           "all_targets_met": ver["all_targets_met"],
           "missed_targets": ver["missed_targets"], "targets": ver["targets"],
           "paper_adams_error_m": dict(PAPER_ADAMS_ERROR)}
    for mode, s in ver["modes"].items():
        out[mode] = {e: {"max_error_mm": r["max_error_mm"], "max_loop_residual": r["max_loop_residual"]}
                     for e, r in s["engines"].items()}
    return out
