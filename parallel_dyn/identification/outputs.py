"""The files of an identification (``parallel-dyn identify -o DIR``):

- ``parameters.csv``: one row per base parameter: ``name, unit, value, std,
  rel_std_percent, nominal, combination`` (the nominal robot's value; the combination
  of standard parameters it stands for);
- ``friction.csv``: one row per one-dof joint: ``joint, actuated, viscous,
  viscous_std, coulomb, coulomb_std, offset, offset_std`` (empty where the value
  regroups with others: it is then a base parameter's combination in parameters.csv);
- ``summary.json``: condition number, residuals, noise estimate, the log's processing,
  the prediction error on the validation log;
- ``torques_fit.png`` (and ``torques_validation.png``): measured against predicted
  torques, one panel per actuator;
- ``robot/``: the identified robot folder (URDF inertias, robot.yaml ``friction``),
  loadable by every command, whose inverse dynamics and simulation use the identified
  friction; absent (with the reason in summary.json) for a
  robot without a URDF folder or whose corrected parameters are not a rigid body.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ..errors import IdentificationError
from ..fileio import atomic_write_text
from ..report.plots import panel_letter, power_of_ten, pyplot, save, scaled_unit
from ..report.tables import write_json
from .identify import IdentificationResult
from .robot_folder import write_robot_folder


def _text_csv(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow(["" if v is None else (repr(float(v)) if isinstance(v, (float, np.floating))
                                          else v) for v in row])
    return buf.getvalue()


def parameters_rows(result: IdentificationResult) -> list[list]:
    est, bp = result.estimate, result.base
    rel = est.rel_std
    return [[name, bp.units[i], float(est.beta[k]), float(est.std[k]),
             float(100 * rel[k]) if np.isfinite(rel[k]) else None, float(result.nominal[k]), expr]
            for k, (name, i, expr) in enumerate(zip(bp.base_names, bp.independent,
                                                    bp.expressions()))]


def plot_fit(t, measured, predicted, joints, path: Path, title: str) -> None:
    """Measured and predicted torques, one panel per actuator (report/plots style)."""
    plt = pyplot()
    n = len(joints)
    fig, axes = plt.subplots(n, 1, figsize=(6.4, 1.9 * n + 0.6), squeeze=False, sharex=True,
                             layout="constrained")
    for k, (ax, j) in enumerate(zip(axes[:, 0], joints)):
        e = power_of_ten(np.concatenate([measured[:, k], predicted[:, k]]))
        ax.plot(t, measured[:, k] / 10.0 ** e, label="measured", lw=1.0)
        ax.plot(t, predicted[:, k] / 10.0 ** e, "--", label="identified model", lw=1.0)
        ax.plot(t, (measured[:, k] - predicted[:, k]) / 10.0 ** e, label="difference", lw=0.8)
        ax.set_ylabel(f"τ {j} [{scaled_unit(e, 'N·m')}]")
        panel_letter(ax, k)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title(title, fontsize=9)
    axes[-1, 0].set_xlabel("t [s]")
    save(fig, path)


def write_identification(result: IdentificationResult, robot, folder: Path, *,
                         plots: bool = True) -> dict:
    """Write the files of the module docstring into ``folder``; returns the summary."""
    folder = Path(folder)
    atomic_write_text(folder / "parameters.csv", _text_csv(
        ["name", "unit", "value", "std", "rel_std_percent", "nominal", "combination"],
        parameters_rows(result)))
    fr = result.friction()
    keys = ["joint", "actuated", "viscous", "viscous_std", "coulomb", "coulomb_std",
            "offset", "offset_std"]
    atomic_write_text(folder / "friction.csv", _text_csv(
        keys, [[r[k] if k != "actuated" else int(r[k]) for k in keys] for r in fr]))
    summary = result.summary()
    nb = robot.model.njoints - 1
    if result.validation.get("inconsistent_bodies"):
        summary["robot_folder"] = None
        summary["robot_folder_note"] = ("not written: the corrected standard parameters are "
                                        "not a rigid body for " +
                                        ", ".join(result.validation["inconsistent_bodies"]) +
                                        " (use --consistent, which needs cvxpy)")
    else:
        friction, clipped = result.friction_section()
        try:
            write_robot_folder(robot, result.theta[:10 * nb], folder / "robot",
                               name=f"{robot.name}_identified",
                               description=f"{robot.name} with identified inertias and "
                                           "friction (parallel-dyn identify)",
                               friction=friction)
            summary["robot_folder"] = "robot"
            summary["robot_folder_note"] = (
                "URDF inertias and robot.yaml friction reproducing the identified base "
                "parameters" + ("" if not clipped else
                                "; negative friction set to 0 (so the folder differs from "
                                "the identified model there): " + ", ".join(clipped)))
        except IdentificationError as exc:
            summary["robot_folder"] = None
            summary["robot_folder_note"] = str(exc)
    write_json(folder / "summary.json", summary)
    if plots:
        log, reg = result.log, result.regressor
        plot_fit(log.t, log.tau, result.predict(reg, log.tau), result.actuated,
                 folder / "torques_fit.png", f"{result.robot_name}: identification log")
        if result.validation_log is not None:
            vlog, vreg, tau_v = result.validation_log
            plot_fit(vlog.t, tau_v, result.predict(vreg, tau_v), result.actuated,
                     folder / "torques_validation.png",
                     f"{result.robot_name}: validation log")
    return summary
