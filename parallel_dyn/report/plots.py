"""Figures for papers: matplotlib, labelled axes with units, PNG (and SVG).

Matplotlib is imported inside the functions (the compute path never pays for it).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .tables import NM_TO_UNMM, N_TO_UN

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


def mode_title(mode: str, result) -> str:
    """'<objective label> (<actuated joints>)' for a plot title."""
    return f"{MODE_LABELS.get(mode, mode)} ({', '.join(result.actuated)})"


def _mode_panels(results: dict, path: Path, series, ylabel: str, svg: bool) -> None:
    """One panel per mode; ``series(result)`` yields (label, values over t)."""
    plt = pyplot()
    n = len(results)
    fig, axes = plt.subplots(1, n, figsize=(4.4 * n, 3.4), squeeze=False, sharey=True,
                             layout="constrained")
    for ax, (mode, res) in zip(axes[0], results.items()):
        for label, y in series(res):
            ax.plot(res.t, y, label=label)
        ax.set_title(mode_title(mode, res), fontsize=9)
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8)
    axes[0][0].set_ylabel(ylabel)
    save(fig, path, svg)


def plot_torques(results: dict, path: Path, *, paper_units: bool = False, svg: bool = False) -> None:
    """Actuator torques vs time, one panel per mode (paper Fig 7)."""
    scale, unit = (NM_TO_UNMM, "µN·mm") if paper_units else (1.0, "N·m")
    _mode_panels(results, path, lambda res: ((f"τ {j}", res.tau[:, k] * scale)
                                             for k, j in enumerate(res.actuated)),
                 f"driving torque [{unit}]", svg)


def plot_passive_forces(results: dict, path: Path, *, paper_units: bool = False,
                        svg: bool = False) -> None:
    """Reaction-force magnitude at each passive joint vs time, one panel per mode (Figs 8-9)."""
    scale, unit = (N_TO_UN, "µN") if paper_units else (1.0, "N")
    _mode_panels(results, path, lambda res: ((f"|F| at {j}",
                                              np.linalg.norm(res.joint_force(j), axis=1) * scale)
                                             for j in res.passive_joints),
                 f"passive-joint force [{unit}]", svg)


def plot_trajectory(traj, path: Path, *, svg: bool = False) -> None:
    """End-effector path in the plane (Fig 3) and its velocity and acceleration (Fig 4)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12.5, 3.6), layout="constrained")
    axes[0].plot(traj.x[:, 0] * 1e3, traj.x[:, 1] * 1e3)
    axes[0].plot(traj.x[[0, -1], 0] * 1e3, traj.x[[0, -1], 1] * 1e3, "o")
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
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8, ncol=2)
    save(fig, path, svg)
