"""Figures for papers: matplotlib, labelled axes with units, PNG (and SVG).

Matplotlib is imported inside the functions (the compute path never pays for it).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..units import M_TO_MM, NM_TO_UNMM, N_TO_UN

#: Titles of the distribution objectives (the actuated joints are added per plot).
MODE_LABELS = {
    "non-redundant": "non-redundant",
    "min-force": "redundant, min passive-joint force",
    "min-power": "redundant, min power",
    "min-norm": "redundant, min torque norm",
}


def pyplot():
    """matplotlib.pyplot with the Agg backend and the project's figure style."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"figure.dpi": 120, "savefig.dpi": 150, "font.size": 10,
                         "axes.grid": True, "grid.alpha": 0.3})
    return plt


def save(fig, path: Path, svg: bool = False) -> None:
    """Save a figure as PNG (and SVG beside it), atomically, then close it."""
    import os
    import tempfile

    from ..fileio import publish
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


def plot_torques(results: dict, path: Path, *, paper_units: bool = False, svg: bool = False) -> None:
    """Actuator torques vs time, one panel per mode (paper Fig 7)."""
    scale, unit = (NM_TO_UNMM, "µN·mm") if paper_units else (1.0, "N·m")
    _mode_panels(results, path, lambda res: ((f"τ {j}", res.tau[:, k])
                                             for k, j in enumerate(res.actuated)),
                 "driving torque", unit, scale, svg)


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
