"""Figures for papers: matplotlib, labelled axes with units, PNG (and SVG).

Matplotlib is imported inside the functions (the compute path never pays for it).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ..units import (M_TO_MM, N_TO_UN, common_unit, effort_quantity, is_rotation,
                     paper_effort_unit, pretty)
from ..fileio import publish

#: Titles of the distribution objectives (the actuated joints are added per plot).
MODE_LABELS = {
    "non-redundant": "non-redundant",
    "min-force": "redundant, min passive-joint force",
    "min-power": "redundant, min power",
    "min-norm": "redundant, min torque norm",
}


def pyplot():
    """matplotlib.pyplot with the Agg backend and the project's figure style."""
    import matplotlib  # deferred (here and below): matplotlib is slow to import, figures only
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"figure.dpi": 120, "savefig.dpi": 150, "font.size": 10,
                         "axes.grid": True, "grid.alpha": 0.3})
    return plt


def save(fig, path: Path, svg: bool = False) -> None:
    """Save a figure as PNG (and SVG beside it), atomically, then close it."""
    path = Path(path)
    for p, fmt in [(path, "png")] + ([(path.with_suffix(".svg"), "svg")] if svg else []):
        fd, tmp = tempfile.mkstemp(dir=p.parent, suffix=f".{fmt}")
        os.close(fd)
        try:
            fig.savefig(tmp, format=fmt, bbox_inches="tight")
            publish(tmp, p)
        finally:
            Path(tmp).unlink(missing_ok=True)
    fig.clear()
    import matplotlib.pyplot as plt
    plt.close(fig)


def panel_letter(ax, k: int) -> None:
    """Mark panel ``k`` with its letter, (a), (b), ..., at the top left, as in the paper."""
    ax.text(-0.02, 1.02, f"({chr(ord('a') + k)})", transform=ax.transAxes, ha="right",
            va="bottom", fontsize=10, fontweight="bold")


def power_of_ten(values) -> int:
    """The exponent e of 10 that brings the largest |value| into [1, 10) (0 for all-zero)."""
    m = float(np.nanmax(np.abs(values))) if np.size(values) else 0.0
    return int(np.floor(np.log10(m))) if m > 0 and np.isfinite(m) else 0


def scaled_unit(exponent: int, unit: str) -> str:
    """'10⁸ µN·mm' for exponent 8 (the unit alone for 0): axis labels without a bare offset."""
    if exponent == 0:
        return unit
    sup = str(exponent).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))
    return f"10{sup} {unit}"


def series_colors(labels) -> dict:
    """One colour per series label, the same in every panel of a figure."""
    import matplotlib
    cycle = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    return {label: cycle[k % len(cycle)] for k, label in enumerate(dict.fromkeys(labels))}


def mode_title(mode: str, result) -> str:
    """'<objective label> (<actuated joints>)' for a plot title."""
    return f"{MODE_LABELS.get(mode, mode)} ({', '.join(result.actuated)})"


def _mode_panels(results: dict, path: Path, series, quantity: str, unit: str, scale: float,
                 svg: bool) -> None:
    """One panel per mode, lettered; ``series(result)`` yields (label, values over t [SI]).

    The values are multiplied by ``scale`` (a unit conversion) and shown in a power of
    ten written into the axis label, with one colour per series label across panels.
    """
    plt = pyplot()
    n = len(results)
    data = {mode: [(label, np.asarray(y) * scale) for label, y in series(res)]
            for mode, res in results.items()}
    all_values = [y for rows in data.values() for _, y in rows]
    exponent = power_of_ten(np.concatenate(all_values)) if all_values else 0
    colors = series_colors(label for rows in data.values() for label, _ in rows)
    fig, axes = plt.subplots(1, n, figsize=(4.4 * n, 3.4), squeeze=False, sharey=True,
                             layout="constrained")
    for k, (ax, (mode, res)) in enumerate(zip(axes[0], results.items())):
        for label, y in data[mode]:
            ax.plot(res.t, y / 10.0 ** exponent, label=label, color=colors[label])
        ax.set_title(mode_title(mode, res), fontsize=9)
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8)
        panel_letter(ax, k)
    axes[0][0].set_ylabel(f"{quantity} [{scaled_unit(exponent, unit)}]")
    save(fig, path, svg)


#: The symbol of an actuator's effort in a legend, per unit.
EFFORT_SYMBOLS = {"N*m": "τ", "N": "f"}


def effort_axis(units, *, paper_units: bool = False) -> tuple[str, str, float]:
    """(quantity, unit as printed, scale from SI) of an axis of actuator efforts.

    'driving torque' [N·m] when every actuator is revolute, 'driving force' [N] when
    every one is prismatic, 'driving effort' [N·m or N] when they mix (legend symbols
    τ and f tell them apart); ``paper_units``: µN·mm or µN (mixed efforts stay in SI).
    """
    units = list(units)
    unit = common_unit(units)
    scale = 1.0
    if paper_units:
        scale, unit = paper_effort_unit(unit) if len(set(units)) == 1 else (1.0, unit)
    return f"driving {effort_quantity(units)}", pretty(unit), scale


def plot_torques(results: dict, path: Path, *, paper_units: bool = False, svg: bool = False) -> None:
    """Actuator efforts vs time, one panel per mode (paper Fig 7): torques [N·m] of
    revolute actuators, forces [N] of prismatic ones (:func:`effort_axis`)."""
    units = [u for res in results.values() for u in res.effort_units]
    quantity, unit, scale = effort_axis(units, paper_units=paper_units)
    _mode_panels(results, path, lambda res: ((f"{EFFORT_SYMBOLS[u]} {j}", res.tau[:, k])
                                             for k, (j, u) in enumerate(res.units.items())),
                 quantity, unit, scale, svg)


def plot_passive_forces(results: dict, path: Path, *, paper_units: bool = False,
                        svg: bool = False) -> None:
    """Reaction-force magnitude at each passive joint vs time, one panel per mode (Figs 8-9)."""
    scale, unit = (N_TO_UN, "µN") if paper_units else (1.0, "N")
    _mode_panels(results, path, lambda res: ((f"|F| at {j}",
                                              np.linalg.norm(res.joint_force(j), axis=1))
                                             for j in res.passive_joints),
                 "passive-joint force", unit, scale, svg)


def plot_trajectory(traj, path: Path, *, svg: bool = False) -> None:
    """End-effector path in the plane (Fig 3) and its velocity and acceleration (Fig 4)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12.5, 3.6), layout="constrained")
    axes[0].plot(traj.x[:, 0] * M_TO_MM, traj.x[:, 1] * M_TO_MM)
    axes[0].plot(traj.x[[0, -1], 0] * M_TO_MM, traj.x[[0, -1], 1] * M_TO_MM, "o")
    axes[0].set_xlabel("x [mm]")
    axes[0].set_ylabel("y [mm]")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].set_title("end-effector path")
    for k, c in enumerate(traj.coordinates):
        axes[1].plot(traj.t, traj.x_dot[:, k], label=f"v{c}")
        axes[2].plot(traj.t, traj.x_ddot[:, k], label=f"a{c}")
    axes[1].set_ylabel("velocity [m/s]")
    axes[2].set_ylabel("acceleration [m/s²]")
    for ax in axes[1:]:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8)
    for k, ax in enumerate(axes):
        panel_letter(ax, k)
    save(fig, path, svg)


def plot_link_rates(t, rate: dict, acc: dict, path: Path, *, svg: bool = False) -> None:
    """Absolute link angular rates and accelerations (paper Figs 5-6)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.6), layout="constrained")
    for name in rate:
        axes[0].plot(t, rate[name], label=name)
        axes[1].plot(t, acc[name], label=name)
    axes[0].set_ylabel("link angular rate [rad/s]")
    axes[1].set_ylabel("link angular acceleration [rad/s²]")
    for k, ax in enumerate(axes):
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8, ncol=2)
        panel_letter(ax, k)
    save(fig, path, svg)


def plot_workspace(wmap, path, *, sets=None, svg: bool = False,
                   path_xy: np.ndarray | None = None) -> None:
    """Reachable workspace shaded by each set's type II measure, with singular curves.

    One panel per actuation set, lettered, sharing one colour scale.

    Args:
        wmap: a :class:`~parallel_dyn.kinematics.workspace.WorkspaceMap`.
        sets: actuation sets to show (one panel each); path_xy: optional path to overlay,
        shape (n, 2), in the map's axes units.
    """
    plt = pyplot()
    sets = list(wmap.type_II) if sets is None else list(sets)
    fig, axes = plt.subplots(1, len(sets), figsize=(5.4 * len(sets), 4.4), squeeze=False,
                             layout="constrained")
    (su, uu), (sv, uv) = [((1.0, "rad") if is_rotation(a) else (M_TO_MM, "mm")) for a in wmap.axes]
    U, V = np.meshgrid(wmap.u * su, wmap.v * sv)
    # one colour scale for every panel, so that the sets compare at a glance
    vmax = max([float(np.nanmax(wmap.type_II[s])) for s in sets
                if np.any(np.isfinite(wmap.type_II[s]))] + [1e-12])
    for k, (ax, s) in enumerate(zip(axes[0], sets)):
        panel_letter(ax, k)
        im = ax.pcolormesh(U, V, wmap.type_II[s], shading="auto", cmap="viridis", vmin=0,
                           vmax=vmax)
        det = wmap.det_II[s]
        if np.any(np.isfinite(det)) and np.nanmin(det) < 0 < np.nanmax(det):
            ax.contour(U, V, np.where(wmap.reachable, det, np.nan), levels=[0.0],
                       colors="red", linewidths=1.5)
            ax.plot([], [], "r-", label="type II singularity")
            ax.legend(loc="lower right", fontsize=8)
        ax.contour(U, V, wmap.reachable.astype(float), levels=[0.5], colors="black", linewidths=1)
        if path_xy is not None:
            ax.plot(path_xy[:, 0] * su, path_xy[:, 1] * sv, "w-", lw=1.5)
        ax.set_aspect("equal")
        ax.set_title(f"actuation set {s}: {', '.join(wmap.actuated.get(s, []))}"
                     if wmap.actuated else f"actuation set {s}", fontsize=9)
        ax.set_xlabel(f"{wmap.axes[0]} [{uu}]")
        ax.set_ylabel(f"{wmap.axes[1]} [{uv}]")
        fig.colorbar(im, ax=ax, shrink=0.85, label="type II measure σmin/σmax of [K; S]")
    save(fig, path, svg)
