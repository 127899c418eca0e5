"""Motions to replay: :class:`ViewerMotion`, and reading one from a results folder.

Every CSV goes through the library's one reader, :func:`parallel_dyn.fileio.read_time_table`
(UTF-8, blank lines skipped, every value read a finite number, at least two samples,
time strictly increasing, the line named in every error), with :class:`ViewerError`
as its error; this module only chooses the columns.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import TrajectoryError, ViewerError
from ..fileio import read_time_table
from ..model.robot import ParallelRobot
from ..kinematics.solvers import KinematicTrajectory, track
from ..trajectories.base import load_trajectory_csv, reference_spiral
from ..kinematics.motions import resolve_trajectory


@dataclass
class ViewerMotion:
    """A joint motion to replay, optionally with the internal forces along it.

    Attributes:
        t: times [s], shape (n,); q: configurations, shape (n, nq);
        actuated: names of the actuated joints, length n_act;
        tau: actuator efforts [N*m for revolute, N for prismatic], shape (n, n_act), or None;
        joint_forces: {joint: reaction force the joint transmits to its child body,
            world axes [N], shape (n, 3)}; empty when unknown;
        label: a short description for the legend (e.g. the distribution objective);
        sources: the files the motion was read from (an HTML export never writes
            over them, see :func:`parallel_dyn.viewer.export.check_html_path`).
    """

    t: np.ndarray
    q: np.ndarray
    actuated: tuple[str, ...] = ()
    tau: np.ndarray | None = None
    joint_forces: dict[str, np.ndarray] = field(default_factory=dict)
    label: str = ""
    sources: tuple[Path, ...] = ()

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, float)
        self.q = np.atleast_2d(np.asarray(self.q, float))
        if self.q.shape[0] != self.t.shape[0]:
            raise ViewerError(f"motion: {self.t.shape[0]} times but {self.q.shape[0]} configurations")
        if self.tau is not None:
            self.tau = np.asarray(self.tau, float).reshape(len(self.t), -1)
            if self.tau.shape[1] != len(self.actuated):
                raise ViewerError(f"motion: tau has {self.tau.shape[1]} columns but "
                                  f"{len(self.actuated)} actuated joints are named")

    @classmethod
    def from_result(cls, result) -> ViewerMotion:
        """The motion of an :class:`~parallel_dyn.dynamics.pipeline.InverseDynamicsResult`,
        with its torques and the reaction forces at its passive joints."""
        forces = {j: np.asarray(result.joint_force(j)) for j in result.passive_joints}
        return cls(result.t, result.motion.q, tuple(result.actuated), np.asarray(result.tau),
                   forces, label=str(result.objective))

    @classmethod
    def from_kinematics(cls, motion, label: str = "") -> ViewerMotion:
        """A motion without forces from a :class:`~parallel_dyn.kinematics.KinematicTrajectory`."""
        return cls(motion.t, motion.q, label=label)


# --------------------------------------------------------------------------------------
# Reading CSV files (columns chosen here, read by fileio.read_time_table)
# --------------------------------------------------------------------------------------
def _check_header(path: Path, header: list[str]) -> None:
    """The header has a 't' column and no name twice (the reader would keep the first)."""
    if "t" not in header:
        raise ViewerError(f"{path} has no 't' column; columns: {header}")
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        raise ViewerError(f"{path}: column(s) {twice} appear more than once; each column "
                          "must be named once")


def read_joints_csv(robot: ParallelRobot, path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Times and configurations from a ``joints.csv`` (as :func:`parallel_dyn.report.tables.joints_table`
    writes it).

    Every joint of the robot needs its configuration columns: ``<joint>_q`` [rad or m]
    for a one-coordinate joint, ``<joint>_q0 .. <joint>_q{nq-1}`` for a joint with
    several (Pinocchio's order: a spherical joint's quaternion x, y, z, w; a free
    flyer's position [m] then quaternion); other columns are ignored (and not read).

    Returns:
        (t [s], shape (n,); q, shape (n, nq)).
    Raises:
        ViewerError: unreadable file, missing columns (named), a value that is not a
        finite number, fewer than two samples, time not increasing (line named).
    """
    path = Path(path)
    model = robot.model
    slots: list[tuple[int, int]] = []  # (idx_q, nq) of each joint, in column order

    def select(header: list[str]) -> list[str]:
        _check_header(path, header)
        columns, missing = ["t"], []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            names = ([f"{model.names[j]}_q{i}" for i in range(jm.nq)] if jm.nq != 1
                     else [f"{model.names[j]}_q"])
            absent = [c for c in names if c not in header]
            if absent:  # a neutral value instead would show a wrong pose
                missing += absent
                continue
            columns += names
            slots.append((jm.idx_q, jm.nq))
        if missing:
            raise ViewerError(f"{path} lacks column(s) {missing} for robot '{robot.name}'; it has {header}")
        return columns

    _, table = read_time_table(path, "joint motion", ViewerError, select)
    q = np.tile(pin.neutral(model), (len(table), 1))
    col = 1
    for idx_q, nq in slots:
        q[:, idx_q:idx_q + nq] = table[:, col:col + nq]
        col += nq
    return table[:, 0], q


def read_torques(robot: ParallelRobot, path: str | Path) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """(t [s], shape (n,); actuated joints; efforts [N*m or N], shape (n, n_act)) from a
    ``torques.csv``: ``t`` and one column per actuated joint, each a joint of the robot."""
    path = Path(path)

    def select(header: list[str]) -> list[str]:
        _check_header(path, header)
        joints = [h for h in header if h != "t"]
        unknown = [j for j in joints if not robot.model.existJointName(j)]
        if unknown:
            raise ViewerError(f"{path}: column(s) {unknown} are not joints of robot '{robot.name}'; "
                              f"joints: {', '.join(robot.joint_names)}")
        return ["t", *joints]

    columns, table = read_time_table(path, "torques", ViewerError, select)
    return table[:, 0], tuple(columns[1:]), table[:, 1:]


def read_joint_forces(robot: ParallelRobot, path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(t [s], shape (n,); {joint: reaction force, world axes [N], shape (n, 3)}) from a
    ``joint_forces.csv``: the ``<joint>_fx, _fy, _fz`` columns (others are ignored)."""
    path = Path(path)
    joints: list[str] = []

    def select(header: list[str]) -> list[str]:
        _check_header(path, header)
        columns = ["t"]
        for h in header:
            if h.endswith("_fx"):
                j = h[:-3]
                need = [f"{j}_fx", f"{j}_fy", f"{j}_fz"]
                if not all(c in header for c in need):
                    raise ViewerError(f"{path}: joint '{j}' needs the columns {need}")
                if not robot.model.existJointName(j):
                    raise ViewerError(f"{path}: '{j}' is not a joint of robot '{robot.name}'; "
                                      f"joints: {', '.join(robot.joint_names)}")
                joints.append(j)
                columns += need
        return columns

    _, table = read_time_table(path, "joint forces", ViewerError, select)
    forces = {j: table[:, 1 + 3 * k: 4 + 3 * k] for k, j in enumerate(joints)}
    return table[:, 0], forces


# --------------------------------------------------------------------------------------
# Results folders
# --------------------------------------------------------------------------------------
def _find_upwards(folder: Path, name: str, levels: int = 2) -> Path | None:
    for d in [folder, *list(folder.parents)[:levels]]:
        if (d / name).is_file():
            return d / name
    return None


@dataclass(frozen=True)
class MotionFiles:
    """The files :func:`load_motion` reads for a results folder (None: absent or unused).

    Attributes:
        summary, torques, joint_forces: in the folder itself;
        joints: ``joints.csv`` in the folder or up to two levels above (None when a
            trajectory is given);
        trajectory: the task trajectory to track when there is no joints.csv: a CSV
            path, or ``"spiral"``.
    """

    folder: Path
    summary: Path | None
    torques: Path | None
    joint_forces: Path | None
    joints: Path | None
    trajectory: Path | str | None

    def paths(self) -> tuple[Path, ...]:
        """The existing files among them (inputs an export must not write over)."""
        found = (self.summary, self.torques, self.joint_forces, self.joints, self.trajectory)
        return tuple(p for p in found if isinstance(p, Path) and p.is_file())


def motion_files(folder: str | Path, *, trajectory: str | Path | None = None) -> MotionFiles:
    """Which files of a results folder make its motion (see :func:`load_motion`); reads none.

    Raises:
        ViewerError: the folder does not exist.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ViewerError(f"motion folder {folder} does not exist")

    def here(name: str) -> Path | None:
        return folder / name if (folder / name).is_file() else None

    joints = None if trajectory is not None else _find_upwards(folder, "joints.csv")
    traj: Path | str | None = None
    if joints is None:
        if trajectory == "spiral":
            traj = "spiral"
        elif trajectory is not None:
            traj = Path(trajectory)
        else:
            traj = _find_upwards(folder, "trajectory.csv")
    return MotionFiles(folder, here("summary.json"), here("torques.csv"), here("joint_forces.csv"),
                       joints, traj)


def _summary_field(path: Path | None, key: str):
    if path is None:
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8")).get(key)
    except (OSError, ValueError, AttributeError):
        return None


def load_motion(robot: ParallelRobot, folder: str | Path, *, trajectory: str | Path | None = None,
                progress: Callable | None = None) -> ViewerMotion:
    """The motion stored in a results folder, with its torques and joint forces if present.

    The joint motion comes from: the task trajectory ``trajectory`` tracked again when
    it is given (a trajectory CSV path, or ``"spiral"`` for the reference spiral sampled
    at the times of torques.csv); else ``joints.csv`` in ``folder`` or up to two levels
    above it (``inverse-dynamics`` writes it in its folder, ``parallel-dyn paper`` at
    the top of its output, beside ``modes/<mode>/``; see :func:`read_joints_csv`); else
    a ``trajectory.csv`` found the same way, tracked again. Torques
    (``torques.csv``) and reaction forces (``joint_forces.csv``) are read from
    ``folder`` itself; their time column must match the motion's.

    Args:
        progress: optional ``progress(description, total)`` context manager factory
            yielding ``advance(k)`` (as ``parallel_dyn.cli._common.progress``), used
            while a trajectory is tracked.
    Returns:
        the motion, with ``sources`` the files read (:meth:`MotionFiles.paths`).
    Raises:
        ViewerError: no motion can be found, a file is malformed, the files disagree
        in time, or ``summary.json`` names another robot.
    """
    files = motion_files(folder, trajectory=trajectory)
    folder = files.folder
    name = _summary_field(files.summary, "robot")
    if isinstance(name, str) and name != robot.name:
        raise ViewerError(f"{folder} holds a motion of robot '{name}', not of '{robot.name}'")

    tau = t_tau = None
    actuated: tuple[str, ...] = ()
    if files.torques is not None:
        t_tau, actuated, tau = read_torques(robot, files.torques)
    forces: dict[str, np.ndarray] = {}
    t_f = None
    if files.joint_forces is not None:
        t_f, forces = read_joint_forces(robot, files.joint_forces)

    if files.joints is not None:
        t, q = read_joints_csv(robot, files.joints)
    else:
        if files.trajectory == "spiral":
            if t_tau is None:
                raise ViewerError(f"--trajectory spiral needs torques.csv in {folder} for its "
                                  "times (or give a trajectory CSV)")
            traj = reference_spiral(t=t_tau)
        else:
            if files.trajectory is None:
                what = "torques.csv but no" if t_tau is not None else "no"
                raise ViewerError(
                    f"{folder} has {what} joints.csv (t, <joint>_q, ...) here or above, and no "
                    "trajectory.csv: give the task trajectory that produced it with "
                    "--trajectory FILE.csv, or --trajectory spiral for the reference spiral")
            try:
                if Path(files.trajectory).is_file():
                    traj = load_trajectory_csv(files.trajectory, robot=robot)
                else:  # a trajectory builder, e.g. circle:size=0.2 (docs/trajectories.md)
                    traj = resolve_trajectory(robot, str(files.trajectory))
            except TrajectoryError as exc:
                raise ViewerError(str(exc)) from None
        t = traj.t
        if isinstance(traj, KinematicTrajectory):  # a joint-space builder: already solved
            q = traj.q
        elif progress is None:
            q = track(robot, traj).q
        else:
            with progress("tracking the trajectory", len(t)) as advance:
                q = track(robot, traj, progress=advance).q

    for what, tt in (("torques.csv", t_tau), ("joint_forces.csv", t_f)):
        if tt is not None and (len(tt) != len(t) or not np.allclose(tt, t, rtol=0, atol=1e-9)):
            raise ViewerError(f"{folder / what} has {len(tt)} samples on [{tt[0]:.6g}, {tt[-1]:.6g}] s "
                              f"but the motion has {len(t)} on [{t[0]:.6g}, {t[-1]:.6g}] s: "
                              "they must share the time column")
    label = str(_summary_field(files.summary, "objective") or folder.name)
    return ViewerMotion(t, q, actuated, tau, forces, label=label, sources=files.paths())
