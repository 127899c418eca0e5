"""Meshcat views of any robot of the library: live in a browser, or one HTML file.

- :func:`export_html` writes one self-contained HTML file: Meshcat's JavaScript, the
  scene and, with a motion, an animation that plays (and loops) when the file is
  opened, offline. No server is started: the scene is recorded in memory. Append
  ``#t=0.25`` to the file's URL to freeze the motion at t = 0.25 s (motion time).
- :class:`LiveViewer` runs a Meshcat server in a child process that never outlives
  this one: it is terminated by :meth:`LiveViewer.close` (also on exit, Ctrl-C and
  SIGTERM), and on Linux the kernel sends it SIGTERM if this process dies anyway.

What is drawn (style ``"auto"``): robots whose description has mesh visuals keep
them; the others (the built-in robots) are drawn from their kinematics: links as
bars between joints, revolute joints as cylinders on their axes (actuated ones dark,
passive ones light), the fixed pivots as grey discs joined by a grey base outline,
the end effector as a dark sphere, and each chain -- each branch of the tree that
starts at the world -- in its own colour (taken from the URDF materials when they
tell the chains apart). With a motion that carries internal forces, arrows show the
reaction force at each passive joint [N] (the force the joint transmits to its child
body, a straight arrow) and each actuator torque [N*m] (a curved arrow about the joint
axis: its sense is the turning sense, its swept angle proportional to the torque),
each kind with one scale for the whole motion, listed in a legend.

Units: SI everywhere (positions [m], times [s], forces [N], torques [N*m]); arrow
scales in [m/N] (straight arrows) and [deg/(N*m)] (curved torque arrows).
"""
from __future__ import annotations

import atexit
import base64
import csv
import html
import io
import json
import math
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from contextlib import redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ViewerError
from ..model.robot import ParallelRobot

#: Geometry styles: "auto" (description meshes if any, else primitives),
#: "primitives" (always drawn from the kinematics), "description" (the URDF's own visuals).
GEOMETRY_STYLES = ("auto", "primitives", "description")

#: Colours, RGB in [0, 1].
CHAIN_PALETTE = ((0.85, 0.25, 0.2), (0.2, 0.55, 0.85), (0.25, 0.7, 0.3), (0.8, 0.6, 0.1),
                 (0.55, 0.3, 0.75), (0.1, 0.65, 0.65))
FORCE_RGB = (0.85, 0.1, 0.7)
TORQUE_RGB = (0.12, 0.12, 0.12)
BASE_RGB = (0.55, 0.55, 0.55)
TRUNK_RGB = (0.42, 0.45, 0.55)
END_EFFECTOR_RGB = (0.25, 0.25, 0.25)
ACTUATED_JOINT_RGB = (0.15, 0.15, 0.15)
#: Background gradient (top, bottom): neutral, so that no chain colour is lost in it.
BACKGROUND_RGB = ((0.98, 0.98, 0.98), (0.80, 0.81, 0.83))

#: Default playback speed of animations (motion seconds per playback second).
DEFAULT_SPEED = 0.1
#: Default maximum number of animation key frames.
DEFAULT_MAX_FRAMES = 200
#: Longest straight arrow, as a fraction of the radius of the sphere that bounds the robot.
ARROW_FRACTION = 0.5
#: Angle swept by the curved arrow of the largest torque [deg].
TORQUE_SWEEP_DEG = 270.0
_MAX_SWEEP_DEG = 345.0  # curved arrows never close the circle
_ARC_SEGMENTS = 24

_ROOT = "parallel_dyn"  # scene node of everything drawn, under /meshcat
_FOV = 50.0  # vertical field of view of the camera [deg]


# --------------------------------------------------------------------------------------
# Motions to replay
# --------------------------------------------------------------------------------------
@dataclass
class ViewerMotion:
    """A joint motion to replay, optionally with the internal forces along it.

    Attributes:
        t: times [s], shape (n,); q: configurations, shape (n, nq);
        actuated: names of the actuated joints, length n_act;
        tau: actuator efforts [N*m for revolute, N for prismatic], shape (n, n_act), or None;
        joint_forces: {joint: reaction force the joint transmits to its child body,
            world axes [N], shape (n, 3)}; empty when unknown;
        label: a short description for the legend (e.g. the distribution objective).
    """

    t: np.ndarray
    q: np.ndarray
    actuated: tuple[str, ...] = ()
    tau: np.ndarray | None = None
    joint_forces: dict[str, np.ndarray] = field(default_factory=dict)
    label: str = ""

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


def _read_table(path: Path) -> tuple[list[str], np.ndarray]:
    """(header, table) of a numeric CSV with one header line; errors name file and line."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r]
    except OSError as exc:
        raise ViewerError(f"cannot read {path}: {exc}") from None
    if len(rows) < 2:
        raise ViewerError(f"{path} has no data rows (a header line and at least one sample are needed)")
    header = [h.strip() for h in rows[0]]
    table = np.empty((len(rows) - 1, len(header)))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ViewerError(f"{path}, line {r}: {len(row)} values for {len(header)} columns")
        try:
            table[r - 2] = [float(v) for v in row]
        except ValueError:
            raise ViewerError(f"{path}, line {r}: a value is not a number") from None
    if not np.all(np.isfinite(table)):
        r = int(np.nonzero(~np.all(np.isfinite(table), axis=1))[0][0]) + 2
        raise ViewerError(f"{path}, line {r}: every value must be finite")
    if "t" not in header:
        raise ViewerError(f"{path} has no 't' column; columns: {header}")
    t = table[:, header.index("t")]
    if np.any(np.diff(t) <= 0):
        k = int(np.nonzero(np.diff(t) <= 0)[0][0])
        raise ViewerError(f"{path}: time is not strictly increasing at line {k + 3}")
    return header, table


def read_joints_csv(robot: ParallelRobot, path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Times and configurations from a ``joints.csv`` (as :func:`parallel_dyn.report.tables.joints_table`
    writes it).

    Every joint of the robot needs its configuration columns: ``<joint>_q`` [rad or m]
    for a one-coordinate joint, ``<joint>_q0 .. <joint>_q{nq-1}`` for a joint with
    several (Pinocchio's order: a spherical joint's quaternion x, y, z, w; a free
    flyer's position [m] then quaternion); other columns are ignored.

    Returns:
        (t [s], shape (n,); q, shape (n, nq)).
    Raises:
        ViewerError: unreadable file or missing columns (named).
    """
    path = Path(path)
    header, table = _read_table(path)
    model = robot.model
    q = np.tile(pin.neutral(model), (len(table), 1))
    missing = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1:
            cols = [f"{model.names[j]}_q{i}" for i in range(jm.nq)]
            absent = [c for c in cols if c not in header]
            if absent:  # a neutral value instead would show a wrong pose
                missing += absent
                continue
            q[:, jm.idx_q:jm.idx_q + jm.nq] = table[:, [header.index(c) for c in cols]]
            continue
        col = f"{model.names[j]}_q"
        if col not in header:
            missing.append(col)
            continue
        q[:, jm.idx_q] = table[:, header.index(col)]
    if missing:
        raise ViewerError(f"{path} lacks column(s) {missing} for robot '{robot.name}'; it has {header}")
    return table[:, header.index("t")], q


def _read_torques(robot: ParallelRobot, path: Path) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    header, table = _read_table(path)
    joints = tuple(h for h in header if h != "t")
    unknown = [j for j in joints if not robot.model.existJointName(j)]
    if unknown:
        raise ViewerError(f"{path}: column(s) {unknown} are not joints of robot '{robot.name}'; "
                          f"joints: {', '.join(robot.joint_names)}")
    cols = [header.index(j) for j in joints]
    return table[:, header.index("t")], joints, table[:, cols]


def _read_joint_forces(robot: ParallelRobot, path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    header, table = _read_table(path)
    forces: dict[str, np.ndarray] = {}
    for h in header:
        if h.endswith("_fx"):
            j = h[:-3]
            need = [f"{j}_fx", f"{j}_fy", f"{j}_fz"]
            if not all(c in header for c in need):
                raise ViewerError(f"{path}: joint '{j}' needs the columns {need}")
            if not robot.model.existJointName(j):
                raise ViewerError(f"{path}: '{j}' is not a joint of robot '{robot.name}'; "
                                  f"joints: {', '.join(robot.joint_names)}")
            forces[j] = table[:, [header.index(c) for c in need]]
    return table[:, header.index("t")], forces


def _find_upwards(folder: Path, name: str, levels: int = 2) -> Path | None:
    for d in [folder, *list(folder.parents)[:levels]]:
        if (d / name).is_file():
            return d / name
    return None


def load_motion(robot: ParallelRobot, folder: str | Path, *, trajectory: str | Path | None = None,
                progress=None) -> ViewerMotion:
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
    Raises:
        ViewerError: no motion can be found, a file is malformed, the files disagree
        in time, or ``summary.json`` names another robot.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ViewerError(f"motion folder {folder} does not exist")
    summary = folder / "summary.json"
    if summary.is_file():
        try:
            name = json.loads(summary.read_text(encoding="utf-8")).get("robot")
        except (OSError, ValueError, AttributeError):
            name = None
        if isinstance(name, str) and name != robot.name:
            raise ViewerError(f"{folder} holds a motion of robot '{name}', not of '{robot.name}'")

    tau = t_tau = None
    actuated: tuple[str, ...] = ()
    if (folder / "torques.csv").is_file():
        t_tau, actuated, tau = _read_torques(robot, folder / "torques.csv")
    forces: dict[str, np.ndarray] = {}
    t_f = None
    if (folder / "joint_forces.csv").is_file():
        t_f, forces = _read_joint_forces(robot, folder / "joint_forces.csv")

    joints_csv = None if trajectory is not None else _find_upwards(folder, "joints.csv")
    if joints_csv is not None:
        t, q = read_joints_csv(robot, joints_csv)
    else:
        from ..kinematics.solvers import track
        from ..trajectories.base import load_trajectory_csv, reference_spiral
        if trajectory == "spiral":
            if t_tau is None:
                raise ViewerError(f"--trajectory spiral needs torques.csv in {folder} for its "
                                  "times (or give a trajectory CSV)")
            traj = reference_spiral(t=t_tau)
        else:
            path = Path(trajectory) if trajectory is not None else _find_upwards(folder, "trajectory.csv")
            if path is None:
                what = "torques.csv but no" if t_tau is not None else "no"
                raise ViewerError(
                    f"{folder} has {what} joints.csv (t, <joint>_q, ...) here or above, and no "
                    "trajectory.csv: give the task trajectory that produced it with "
                    "--trajectory FILE.csv, or --trajectory spiral for the reference spiral")
            from ..errors import TrajectoryError
            try:
                traj = load_trajectory_csv(path, robot.task.coordinates)
            except TrajectoryError as exc:
                raise ViewerError(str(exc)) from None
        t = traj.t
        if progress is None:
            q = track(robot, traj).q
        else:
            with progress("tracking the trajectory", len(t)) as advance:
                q = track(robot, traj, progress=advance).q

    for what, tt in (("torques.csv", t_tau), ("joint_forces.csv", t_f)):
        if tt is not None and (len(tt) != len(t) or not np.allclose(tt, t, rtol=0, atol=1e-9)):
            raise ViewerError(f"{folder / what} has {len(tt)} samples on [{tt[0]:.6g}, {tt[-1]:.6g}] s "
                              f"but the motion has {len(t)} on [{t[0]:.6g}, {t[-1]:.6g}] s: "
                              "they must share the time column")
    label = folder.name
    if summary.is_file():
        try:
            label = str(json.loads(summary.read_text(encoding="utf-8")).get("objective") or label)
        except (OSError, ValueError, AttributeError):
            pass
    return ViewerMotion(t, q, actuated, tau, forces, label=label)


# --------------------------------------------------------------------------------------
# Geometry: chains, colours, primitive visuals
# --------------------------------------------------------------------------------------
def _children(model: pin.Model, j: int) -> list[int]:
    return [c for c in range(j + 1, model.njoints) if model.parents[c] == j]


def trunk(robot: ParallelRobot) -> tuple[str, ...]:
    """Joints from the world down to the tree's first fork (empty when the world forks).

    A parallel robot whose chains all start at the world (3-RRR, 5-bar) has no trunk;
    a leg whose loops hang below a serial hip has the hip joints as its trunk.
    """
    model = robot.model
    out, j = [], 0
    while len(_children(model, j)) == 1:
        j = _children(model, j)[0]
        out.append(model.names[j])
    return tuple(out)


def chains(robot: ParallelRobot) -> list[tuple[str, ...]]:
    """The joints of each chain, in model order.

    A chain is a branch of the tree below its first fork: for the built-in robots,
    each branch that starts at the world. The joints above the fork form the
    :func:`trunk`, which belongs to no chain.
    """
    model = robot.model
    fork = model.getJointId(trunk(robot)[-1]) if trunk(robot) else 0
    out: dict[int, list[str]] = {}
    for j in range(1, model.njoints):
        root = j
        while root != 0 and model.parents[root] != fork:
            root = model.parents[root]
        if root != 0 and model.parents[root] == fork and root != fork:
            out.setdefault(root, []).append(model.names[j])
    return [tuple(v) for _, v in sorted(out.items())]


def _chain_of_joint(robot: ParallelRobot) -> dict[int, int]:
    """{joint id: index of its chain in :func:`chains`}; the world and the trunk map to -1."""
    model = robot.model
    out = {j: -1 for j in range(model.njoints)}
    for k, names in enumerate(chains(robot)):
        for n in names:
            out[model.getJointId(n)] = k
    return out


def _joint_list(names: Sequence[str], most: int = 4) -> str:
    if len(names) <= most:
        return ", ".join(names)
    return ", ".join(names[:most - 1]) + f", ... ({len(names)} joints)"


def description_visual_model(robot: ParallelRobot) -> pin.GeometryModel | None:
    """The visuals of the robot's description (URDF ``<visual>`` or loader-provided), or None."""
    if isinstance(robot.visual_model, pin.GeometryModel):
        return robot.visual_model
    if robot.folder is None:
        return None
    urdf = Path(robot.folder) / "robot.urdf"
    yaml_path = Path(robot.folder) / "robot.yaml"
    if yaml_path.is_file():
        import yaml
        try:
            spec = yaml.safe_load(yaml_path.read_text(encoding="utf-8")) or {}
            urdf = Path(robot.folder) / str(spec.get("urdf", "robot.urdf"))
        except (OSError, yaml.YAMLError):
            pass
    if not urdf.is_file():
        return None
    dirs = [str(Path(robot.folder)), str(Path(robot.folder).parent)]
    err = io.StringIO()
    try:
        from contextlib import redirect_stderr
        with redirect_stderr(err):
            return pin.buildGeomFromUrdf(robot.model, str(urdf), pin.GeometryType.VISUAL,
                                         package_dirs=dirs)
    except (ValueError, RuntimeError) as exc:
        warnings.warn(f"robot '{robot.name}': cannot load the URDF visuals ({exc}); "
                      "drawing primitives", stacklevel=2)
        return None


def _has_mesh(gm: pin.GeometryModel | None) -> bool:
    if gm is None:
        return False
    return any(Path(g.meshPath).suffix.lower() in (".dae", ".stl", ".obj") for g in gm.geometryObjects)


def _visual_colors(robot: ParallelRobot, gm: pin.GeometryModel) -> dict[int, tuple]:
    """{chain index: RGB of the chain's first visual} for the chains that have visuals."""
    of = _chain_of_joint(robot)
    found: dict[int, tuple] = {}
    for g in gm.geometryObjects:
        k = of.get(g.parentJoint, -1)
        if k >= 0 and k not in found:
            found[k] = tuple(float(c) for c in g.meshColor[:3])
    return found


def chain_colors(robot: ParallelRobot, description: pin.GeometryModel | None = None) -> list[tuple]:
    """One RGB colour per chain of :func:`chains`.

    The URDF material of the chain's first visual when every chain with visuals has
    one and they all differ; otherwise :data:`CHAIN_PALETTE`.
    """
    n = len(chains(robot))
    palette = [CHAIN_PALETTE[k % len(CHAIN_PALETTE)] for k in range(n)]
    if description is None:
        return palette
    found = _visual_colors(robot, description)
    colored = list(found.values())
    saturated = all(max(c) - min(c) > 0.2 for c in colored)
    if not colored or len(set(colored)) != len(colored) or not saturated:
        return palette
    return [found.get(k, palette[k]) for k in range(n)]


def _joint_kinds(robot: ParallelRobot) -> dict[int, tuple[str, np.ndarray]]:
    """{joint id: (kind, axis in the joint frame)}: 'revolute', 'prismatic' or 'other'."""
    model = robot.model
    data = model.createData()
    q = robot.working_mode().q_guess
    pin.computeJointJacobians(model, data, q)
    out = {}
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nv != 1:
            out[j] = ("other", np.array([0.0, 0.0, 1.0]))
            continue
        col = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL)[:, jm.idx_v]
        lin, ang = col[:3], col[3:]
        if np.linalg.norm(ang) > 0.5 and np.linalg.norm(lin) < 1e-9:
            out[j] = ("revolute", ang / np.linalg.norm(ang))
        elif np.linalg.norm(lin) > 0.5 and np.linalg.norm(ang) < 1e-9:
            out[j] = ("prismatic", lin / np.linalg.norm(lin))
        else:
            out[j] = ("other", ang / max(np.linalg.norm(ang), 1e-12))
    return out


def _points(robot: ParallelRobot, qs: np.ndarray) -> np.ndarray:
    """World positions of every joint and frame origin over configurations, shape (k, 3) [m]."""
    model = robot.model
    data = model.createData()
    pts = []
    for q in np.atleast_2d(qs):
        pin.framesForwardKinematics(model, data, q)
        pts.extend(data.oMi[j].translation.copy() for j in range(1, model.njoints))
        pts.extend(f.translation.copy() for f in data.oMf)
    return np.array(pts)


def _bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = float(np.linalg.norm(points - center, axis=1).max())
    return center, max(radius, 1e-3)


def _rotation_z_to(d: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z axis is the unit vector d."""
    z = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def primitive_visual_model(robot: ParallelRobot, *, radius: float | None = None,
                           colors: Sequence[tuple] | None = None,
                           actuated: Sequence[str] | None = None) -> pin.GeometryModel:
    """Visuals drawn from the kinematics: bars, joint cylinders, base, end effector.

    Every body gets a bar from its joint to each child joint and each frame attached
    to it (a platform with three or more attachments also gets its outline); every
    revolute joint a cylinder on its axis (dark if actuated, a light tint of the chain
    colour if passive); joints
    with several degrees of freedom a sphere; fixed pivots on the world a grey disc,
    and two or more of them a grey base outline; the end-effector frame a dark sphere.
    Prismatic joints are not drawn (only the bodies they carry).

    Args:
        radius: bar radius [m]; default 2 % of the radius of the sphere bounding the
            robot at its working mode.
        colors: RGB per chain (see :func:`chain_colors`).
        actuated: joints drawn as actuated (default: the robot's default actuation set).
    Returns:
        a GeometryModel of coal primitives with one colour per object.
    """
    import coal

    model = robot.model
    q0 = robot.working_mode().q_guess
    _, R = _bounding_sphere(_points(robot, q0))
    r = 0.02 * R if radius is None else float(radius)
    colors = list(colors) if colors is not None else chain_colors(robot, description_visual_model(robot))
    actuated = set(robot.actuation() if actuated is None else actuated)
    of = _chain_of_joint(robot)
    kinds = _joint_kinds(robot)
    gm = pin.GeometryModel()
    eps = 1e-9

    def add(name, joint, placement, shape, rgb, alpha=1.0):
        frame = next((k for k, f in enumerate(model.frames) if f.parentJoint == joint
                      and f.type == pin.FrameType.BODY), 0)
        go = pin.GeometryObject(name, joint, frame, placement, shape)
        go.meshColor = np.array([*rgb, alpha])
        gm.addGeometryObject(go)

    def bar(name, joint, a, b, rgb, rad):
        d = b - a
        length = float(np.linalg.norm(d))
        if length < eps:
            return
        add(name, joint, pin.SE3(_rotation_z_to(d), 0.5 * (a + b)), coal.Cylinder(rad, length), rgb)

    # links as bars, per body (joint j)
    for j in range(1, model.njoints):
        rgb = colors[of[j]] if of[j] >= 0 else TRUNK_RGB
        targets: list[np.ndarray] = []
        for c in range(j + 1, model.njoints):
            if model.parents[c] == j:
                targets.append(model.jointPlacements[c].translation.copy())
        for f in model.frames:
            if f.parentJoint == j and f.type != pin.FrameType.JOINT:
                targets.append(f.placement.translation.copy())
        uniq: list[np.ndarray] = []
        for p in targets:
            if np.linalg.norm(p) > eps and all(np.linalg.norm(p - u) > eps for u in uniq):
                uniq.append(p)
        for k, p in enumerate(uniq):
            bar(f"link_{model.names[j]}_{k}", j, np.zeros(3), p, rgb, r)
        if len(uniq) >= 3:
            c = np.mean(uniq, axis=0)
            e1 = uniq[0] - c
            nrm = np.cross(uniq[0] - c, uniq[1] - c)
            nrm = nrm / np.linalg.norm(nrm) if np.linalg.norm(nrm) > eps else np.array([0, 0, 1.0])
            e2 = np.cross(nrm, e1)
            order = sorted(range(len(uniq)), key=lambda i: math.atan2((uniq[i] - c) @ e2, (uniq[i] - c) @ e1))
            for k in range(len(order)):
                bar(f"platform_{model.names[j]}_{k}", j, uniq[order[k]], uniq[order[(k + 1) % len(order)]],
                    rgb, r)

    # joints
    for j in range(1, model.njoints):
        kind, axis = kinds[j]
        name = model.names[j]
        light = _tint(colors[of[j]] if of[j] >= 0 else TRUNK_RGB)
        if kind == "revolute":
            act = name in actuated
            rad, length = (2.4 * r, 3.2 * r) if act else (1.8 * r, 2.8 * r)
            add(f"joint_{name}", j, pin.SE3(_rotation_z_to(axis), np.zeros(3)),
                coal.Cylinder(rad, length), ACTUATED_JOINT_RGB if act else light)
        elif kind == "other":
            add(f"joint_{name}", j, pin.SE3.Identity(), coal.Sphere(1.8 * r), light)

    # base: pivots of the chains on the world, and the outline joining them
    pivots = []
    for j in range(1, model.njoints):
        if model.parents[j] == 0 and kinds[j][0] == "revolute":
            M = model.jointPlacements[j]
            axis_w = M.rotation @ kinds[j][1]
            disc = pin.SE3(_rotation_z_to(axis_w), M.translation - 2.6 * r * axis_w)
            add(f"base_{model.names[j]}", 0, disc, coal.Cylinder(3.2 * r, 1.2 * r), BASE_RGB)
            pivots.append(M.translation - 2.6 * r * axis_w)
    if len(pivots) == 2:
        bar("base_outline_0", 0, pivots[0], pivots[1], BASE_RGB, 0.7 * r)
    elif len(pivots) >= 3:
        c = np.mean(pivots, axis=0)
        ang = [math.atan2(p[1] - c[1], p[0] - c[0]) for p in pivots]
        order = sorted(range(len(pivots)), key=lambda i: ang[i])
        for k in range(len(order)):
            bar(f"base_outline_{k}", 0, pivots[order[k]], pivots[order[(k + 1) % len(order)]],
                BASE_RGB, 0.7 * r)

    # end effector
    f = model.frames[robot.task.frame_id]
    add("end_effector", f.parentJoint, f.placement, coal.Sphere(2.6 * r), END_EFFECTOR_RGB)
    return gm


def _tint(rgb, white: float = 0.55) -> tuple:
    """The colour mixed with a fraction of white."""
    return tuple(white + (1.0 - white) * float(c) for c in rgb[:3])


def visual_model(robot: ParallelRobot, geometry: str = "auto") -> tuple[pin.GeometryModel, str]:
    """The visuals to draw and the style used ("primitives" or "description").

    Args:
        geometry: one of :data:`GEOMETRY_STYLES`.
    Raises:
        ViewerError: unknown style, or "description" for a robot without visuals.
    """
    if geometry not in GEOMETRY_STYLES:
        raise ViewerError(f"unknown geometry style '{geometry}'; valid styles: {', '.join(GEOMETRY_STYLES)}")
    desc = description_visual_model(robot) if geometry != "primitives" else None
    if geometry == "description":
        if desc is None or desc.ngeoms == 0:
            raise ViewerError(f"robot '{robot.name}' has no visuals in its description; "
                              "use geometry 'primitives' or 'auto'")
        return _with_end_effector(robot, desc), "description"
    if geometry == "auto" and _has_mesh(desc):
        return _with_end_effector(robot, desc), "description"
    return primitive_visual_model(robot), "primitives"


def _with_end_effector(robot: ParallelRobot, gm: pin.GeometryModel) -> pin.GeometryModel:
    """A copy of the visuals with the end-effector sphere of the primitive style added."""
    import coal
    out = gm.copy()
    _, R = _bounding_sphere(_points(robot, robot.working_mode().q_guess))
    f = robot.model.frames[robot.task.frame_id]
    go = pin.GeometryObject("end_effector", f.parentJoint, robot.task.frame_id, f.placement,
                            coal.Sphere(0.052 * R))
    go.meshColor = np.array([*END_EFFECTOR_RGB, 1.0])
    out.addGeometryObject(go)
    return out


# --------------------------------------------------------------------------------------
# Legend
# --------------------------------------------------------------------------------------
@dataclass
class ArrowScale:
    """One kind of arrow: colour, scale and range.

    Attributes:
        kind: 'force' (reaction force at passive joints, straight), 'torque' (revolute
            actuator torque, a curved arrow turning about the joint axis) or
            'actuator_force' (prismatic actuator force, straight along the axis);
        joints: the joints that carry one;
        scale: [m/N] for straight arrows (length per newton), [deg/(N*m)] for curved
            ones (swept angle per N*m); peak: largest magnitude along the motion [N or N*m];
        unit: 'N' or 'N*m'; rgb: colour.
    """

    kind: str
    joints: tuple[str, ...]
    scale: float
    peak: float
    unit: str
    rgb: tuple

    def describe(self) -> str:
        """One line: what the arrows show and their scale."""
        joints = ", ".join(self.joints)
        what = {"force": f"reaction force at {joints} (on the child link)",
                "torque": f"actuator torque at {joints} (curved arrow: turning sense, swept angle)",
                "actuator_force": f"actuator force at {joints} (along the joint axis)"}[self.kind]
        if self.scale <= 0:
            return f"{what}: zero along the motion"
        if self.kind == "torque":
            clip = (f" (arcs stop at {_MAX_SWEEP_DEG:g} deg = {_MAX_SWEEP_DEG / self.scale:.3g} "
                    f"{self.unit})") if self.clipped else ""
            return (f"{what}: 90 deg = {90.0 / self.scale:.3g} {self.unit}, "
                    f"peak {self.peak:.3g} {self.unit}{clip}")
        ref = _nice_length(self.peak * self.scale)
        return (f"{what}: {ref * 100:.3g} cm = {ref / self.scale:.3g} {self.unit}, "
                f"peak {self.peak:.3g} {self.unit}")

    @property
    def clipped(self) -> bool:
        """Whether the largest value exceeds what a curved arrow can sweep."""
        return self.kind == "torque" and self.peak * self.scale > _MAX_SWEEP_DEG


def _nice_length(x: float) -> float:
    """A round length near x (1, 2 or 5 times a power of ten) [m]."""
    if x <= 0:
        return 0.01
    e = math.floor(math.log10(x))
    for m in (5, 2, 1):
        if m * 10**e <= x:
            return m * 10**e
    return 10**e


@dataclass
class Legend:
    """What a view shows: chains and their colours, arrow scales, the motion.

    Attributes:
        robot: robot name; chains: (label, rgb) per drawn chain;
        arrows: the arrow kinds drawn; motion: a line about the motion (or '');
        t0, speed: motion start [s] and playback speed (motion s per playback s).
    """

    robot: str
    chains: list[tuple[str, tuple]]
    arrows: list[ArrowScale] = field(default_factory=list)
    motion: str = ""
    t0: float = 0.0
    speed: float = DEFAULT_SPEED

    @property
    def force_scale(self) -> float | None:
        """Force arrow scale [m/N], or None when no force arrows are drawn."""
        return next((a.scale for a in self.arrows if a.kind == "force"), None)

    @property
    def torque_scale(self) -> float | None:
        """Curved torque arrow scale [deg/(N*m)], or None when none are drawn."""
        return next((a.scale for a in self.arrows if a.kind == "torque"), None)

    def lines(self) -> list[str]:
        """The legend as text lines (for a terminal)."""
        out = [f"robot {self.robot}"]
        out += [f"  {_color_name(rgb)}: {label}" for label, rgb in self.chains]
        if self.motion:
            out.append(f"  {self.motion}")
        out += [f"  {_color_name(a.rgb)} arrows: {a.describe()}" for a in self.arrows]
        return out

    def html(self) -> str:
        """The legend as an HTML fragment (escaped)."""
        def swatch(rgb):
            r, g, b = (int(round(255 * c)) for c in rgb[:3])
            return f'<span class="pd-sw" style="background:rgb({r},{g},{b})"></span>'
        rows = [f"<b>{html.escape(self.robot)}</b>"]
        rows += [f"{swatch(rgb)}{html.escape(label)}" for label, rgb in self.chains]
        rows += [f"{swatch(a.rgb)}&#x2192; {html.escape(a.describe())}" for a in self.arrows]
        if self.motion:
            rows.append(html.escape(self.motion))
            rows.append('<span id="pd-time"></span>')
        return "<br>".join(rows)


def _color_name(rgb) -> str:
    names = {CHAIN_PALETTE[0]: "red", CHAIN_PALETTE[1]: "blue", CHAIN_PALETTE[2]: "green",
             CHAIN_PALETTE[3]: "amber", CHAIN_PALETTE[4]: "purple", CHAIN_PALETTE[5]: "teal",
             FORCE_RGB: "magenta", TORQUE_RGB: "black", END_EFFECTOR_RGB: "dark grey"}
    key = tuple(round(float(c), 2) for c in rgb[:3])
    for k, v in names.items():
        if tuple(round(c, 2) for c in k) == key:
            return v
    return "rgb(" + ", ".join(f"{c:.2f}" for c in rgb[:3]) + ")"


# --------------------------------------------------------------------------------------
# The scene, for any meshcat Visualizer (live or recorded)
# --------------------------------------------------------------------------------------
def _meshcat():
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports a deprecated zmq module
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
            import meshcat.animation
            import meshcat.geometry
    except ImportError as exc:
        raise ViewerError(f"the viewer needs meshcat ({exc}); install it with "
                          "pip install 'parallel-dyn[viewer]'") from None
    return meshcat


class _Scene:
    """Loads a robot into a meshcat Visualizer and poses it (live or into an animation)."""

    def __init__(self, vis, robot: ParallelRobot, geometry: str = "auto"):
        _meshcat()
        from pinocchio.visualize import MeshcatVisualizer

        self.vis = vis
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.visuals, self.style = visual_model(robot, geometry)
        self.gdata = pin.GeometryData(self.visuals)
        self.viz = MeshcatVisualizer(robot.model, None, self.visuals)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            self.viz.initViewer(viewer=vis)
            self.viz.loadViewerModel(rootNodeName=f"{_ROOT}/robot")
        self.kinds = _joint_kinds(robot)
        self.arrow_kinds: list[ArrowScale] = []
        self.q0 = robot.working_mode().q_guess
        self.center, self.radius = _bounding_sphere(_points(robot, self.q0))
        if self.style == "description":  # the meshes keep their colours: the legend says which
            seen = _visual_colors(robot, self.visuals)
            colors = [seen.get(k, BASE_RGB) for k in range(len(chains(robot)))]
        else:
            colors = chain_colors(robot, description_visual_model(robot))
        self.legend_chains = []
        if trunk(robot):
            rgb = TRUNK_RGB
            if self.style == "description":
                ids = {self.model.getJointId(n) for n in trunk(robot)}
                rgb = next((tuple(float(c) for c in g.meshColor[:3]) for g in self.visuals.geometryObjects
                            if g.parentJoint in ids), BASE_RGB)
            self.legend_chains.append((f"trunk: {_joint_list(trunk(robot))}", rgb))
        for k, names in enumerate(chains(robot)):
            ids = {self.model.getJointId(n) for n in names}
            if any(g.parentJoint in ids and (self.style == "description" or g.name.startswith("link_"))
                   for g in self.visuals.geometryObjects):
                self.legend_chains.append((f"chain {k + 1}: {_joint_list(names)}", colors[k]))
        self.legend_chains.append((f"end effector {robot.task.frame}", END_EFFECTOR_RGB))

    # -- framing ----------------------------------------------------------------------
    def frame(self, qs: np.ndarray | None = None) -> None:
        """Centre the scene on the robot (over ``qs``) and place the camera from its size."""
        qs = np.atleast_2d(self.q0 if qs is None else qs)
        pts = _points(self.robot, qs)
        self.center, self.radius = _bounding_sphere(np.vstack([pts, self._geometry_points(qs)]))
        self.vis[_ROOT].set_transform(_translation(-self.center))
        self.vis["/Grid"].set_property("visible", False)
        self.vis["/Axes"].set_property("visible", False)
        self.vis["/Background"].set_property("top_color", list(BACKGROUND_RGB[0]))
        self.vis["/Background"].set_property("bottom_color", list(BACKGROUND_RGB[1]))
        direction = _view_direction(pts - self.center)
        distance = 1.05 * self.radius / math.sin(math.radians(_FOV / 2))
        offset = direction * distance
        cam = self.vis["/Cameras/default/rotated/<object>"]
        cam.set_property("fov", _FOV)
        cam.set_property("near", max(distance / 100.0, 1e-4))
        cam.set_property("far", 100.0 * distance)
        # the camera node is rotated +90 deg about x: its (x, y, z) are world (x, z, -y)
        cam.set_property("position", [float(offset[0]), float(offset[2]), float(-offset[1])])

    def _geometry_points(self, qs: np.ndarray) -> np.ndarray:
        """World corners of every visual's bounding box over configurations, shape (k, 3) [m]."""
        if not hasattr(self, "_corners"):
            self._corners = []
            for i, g in enumerate(self.visuals.geometryObjects):
                try:
                    g.geometry.computeLocalAABB()
                    lo, hi = np.asarray(g.geometry.aabb_local.min_), np.asarray(g.geometry.aabb_local.max_)
                except (AttributeError, RuntimeError):
                    continue
                if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                    continue
                box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                for z in (lo[2], hi[2])]) * np.asarray(g.meshScale, float)
                self._corners.append((i, box))
        out = [np.zeros((0, 3))]
        for q in qs:
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateGeometryPlacements(self.model, self.data, self.visuals, self.gdata)
            for i, box in self._corners:
                M = self.gdata.oMg[i]
                out.append(box @ M.rotation.T + M.translation)
        return np.vstack(out)

    # -- arrows -------------------------------------------------------------------------
    def add_arrows(self, motion: ViewerMotion, *, force_scale: float | None = None,
                   torque_scale: float | None = None) -> list[ArrowScale]:
        """Create the arrow objects of a motion's forces and torques; return their scales.

        Straight arrows (reaction forces, prismatic actuator forces) share one scale
        [m/N]: by default the largest is drawn :data:`ARROW_FRACTION` of the robot's
        bounding radius long. Curved torque arrows sweep ``torque_scale`` [deg/(N*m)]:
        by default the largest torque sweeps :data:`TORQUE_SWEEP_DEG`.
        """
        mg = _meshcat().geometry
        self.arrow_kinds = []
        kind_of = {j: self.kinds.get(self.model.getJointId(j), ("other",))[0] for j in motion.actuated}
        tau = motion.tau
        forces = tuple(j for j in motion.joint_forces if self.model.existJointName(j))
        linear = tuple(j for j in motion.actuated if kind_of[j] == "prismatic") if tau is not None else ()
        rotary = tuple(j for j in motion.actuated if kind_of[j] == "revolute") if tau is not None else ()
        peaks = [float(np.linalg.norm(motion.joint_forces[j], axis=1).max()) for j in forces]
        peaks += [float(np.abs(tau[:, motion.actuated.index(j)]).max()) for j in linear]
        f_peak = max(peaks, default=0.0)
        f_scale = force_scale if force_scale is not None else \
            (ARROW_FRACTION * self.radius / f_peak if f_peak > 0 else 0.0)
        if forces:
            peak = max(peaks[:len(forces)])
            self.arrow_kinds.append(ArrowScale("force", forces, f_scale, peak, "N", FORCE_RGB))
        if linear:
            peak = max(peaks[len(forces):])
            self.arrow_kinds.append(ArrowScale("actuator_force", linear, f_scale, peak, "N", TORQUE_RGB))
        if rotary:
            peak = float(np.abs(tau[:, [motion.actuated.index(j) for j in rotary]]).max())
            t_scale = torque_scale if torque_scale is not None else \
                (TORQUE_SWEEP_DEG / peak if peak > 0 else 0.0)
            self.arrow_kinds.append(ArrowScale("torque", rotary, t_scale, peak, "N*m", TORQUE_RGB))

        self._rho = 0.012 * self.radius           # shaft radius [m]
        self._arc_radius = 0.1 * self.radius      # curved arrows' radius [m]
        self._arc_lift = 0.05 * self.radius       # curved arrows sit above the joint [m]
        self._arc_ref = {}
        for a in self.arrow_kinds:
            material = mg.MeshLambertMaterial(color=_rgb_int(a.rgb))
            for j in a.joints:
                base = f"{_ROOT}/arrows/{a.kind}_{j}"
                self.vis[f"{base}/head"].set_object(
                    mg.Cylinder(1.0, radiusTop=0.0, radiusBottom=2.4 * self._rho), material)
                if a.kind == "torque":
                    for i in range(_ARC_SEGMENTS):
                        self.vis[f"{base}/arc{i}"].set_object(mg.Cylinder(1.0, self._rho), material)
                    self._arc_ref[j] = self._arc_reference(self.model.getJointId(j))
                else:
                    self.vis[f"{base}/shaft"].set_object(mg.Cylinder(1.0, self._rho), material)
        return self.arrow_kinds

    def _arc_reference(self, jid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(axis, e1, e2) in the joint frame: e1 points along the child link when it can."""
        axis = self.kinds[jid][1]
        targets = [self.model.jointPlacements[c].translation for c in range(jid + 1, self.model.njoints)
                   if self.model.parents[c] == jid]
        targets += [f.placement.translation for f in self.model.frames if f.parentJoint == jid]
        e1 = None
        for p in targets:
            v = p - (p @ axis) * axis
            if np.linalg.norm(v) > 1e-9:
                e1 = v / np.linalg.norm(v)
                break
        if e1 is None:
            e1 = _rotation_z_to(axis)[:, 0]
        return axis, e1, np.cross(axis, e1)

    def _arrow_poses(self, motion: ViewerMotion, k: int):
        """(node, 4x4 rigid transform, scale (3,)) of every arrow part at sample k."""
        out = []
        tiny = np.full(3, 1e-6)
        for a in self.arrow_kinds:
            for j in a.joints:
                jid = self.model.getJointId(j)
                M = self.data.oMi[jid]
                base = f"{_ROOT}/arrows/{a.kind}_{j}"
                if a.kind == "torque":
                    out += self._arc_poses(base, M, self._arc_ref[j],
                                           motion.tau[k, motion.actuated.index(j)] * a.scale)
                    continue
                if a.kind == "force":
                    vec = motion.joint_forces[j][k]
                else:
                    vec = motion.tau[k, motion.actuated.index(j)] * (M.rotation @ self.kinds[jid][1])
                length = float(np.linalg.norm(vec)) * a.scale
                if length < 1e-6 * self.radius:
                    out += [(f"{base}/shaft", _translation(M.translation), tiny),
                            (f"{base}/head", _translation(M.translation), tiny)]
                    continue
                d = vec / np.linalg.norm(vec)
                R = _rotation_y_to(d)
                head_len = 6.0 * self._rho
                h = min(head_len, 0.4 * length)
                s = length - h
                w = h / head_len
                out += [(f"{base}/shaft", _rigid(R, M.translation + d * (0.5 * s)), np.array([1.0, s, 1.0])),
                        (f"{base}/head", _rigid(R, M.translation + d * (s + 0.5 * h)), np.array([w, h, w]))]
        return out

    def _arc_poses(self, base: str, M: pin.SE3, ref, sweep_deg: float):
        """Poses of a curved arrow that turns ``sweep_deg`` about the joint axis (sign: sense)."""
        axis, e1, e2 = (M.rotation @ v for v in ref)
        centre = M.translation + self._arc_lift * axis
        rho_a = self._arc_radius
        sense = 1.0 if sweep_deg >= 0 else -1.0
        phi = math.radians(min(abs(sweep_deg), _MAX_SWEEP_DEG))
        head_len = 4.0 * self._rho
        head_angle = head_len / rho_a
        body = max(phi - head_angle, 0.0)
        w = min(1.0, phi / head_angle) if head_angle > 0 else 1.0

        def point(psi):
            th = sense * psi
            return centre + rho_a * (math.cos(th) * e1 + math.sin(th) * e2)

        # Segment i always lies on its own stretch [i, i+1] * step of the circle and
        # grows from its start, so that the browser's interpolation between key frames
        # keeps every piece on the arc (a hidden piece is a dot at its start).
        out = []
        step = math.radians(_MAX_SWEEP_DEG) / _ARC_SEGMENTS
        tiny = np.full(3, 1e-6)
        for i in range(_ARC_SEGMENTS):
            lo = i * step
            hi = min(lo + step, body)
            pa = point(lo)
            nominal = point(lo + step) - pa
            if hi <= lo + 1e-9:
                out.append((f"{base}/arc{i}", _rigid(_rotation_y_to(nominal), pa), tiny))
                continue
            pb = point(hi)
            chord = pb - pa
            length = float(np.linalg.norm(chord)) + self._rho * math.tan(0.5 * (hi - lo))
            out.append((f"{base}/arc{i}", _rigid(_rotation_y_to(chord), 0.5 * (pa + pb)),
                        np.array([1.0, length, 1.0])))
        if phi < 1e-6:
            out.append((f"{base}/head", _translation(point(0.0)), tiny))
        else:
            th = sense * body
            tangent = sense * (-math.sin(th) * e1 + math.cos(th) * e2)
            h = head_len * w
            out.append((f"{base}/head", _rigid(_rotation_y_to(tangent), point(body) + 0.5 * h * tangent),
                        np.array([w, h, w])))
        return out

    # -- posing ----------------------------------------------------------------------
    def _visual_poses(self, q: np.ndarray):
        """(node, 4x4 rigid transform, scale (3,)) of every visual at configuration q."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visuals, self.gdata)
        out = []
        for i, g in enumerate(self.visuals.geometryObjects):
            node = self.viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
            out.append((node, self.gdata.oMg[i].homogeneous, np.asarray(g.meshScale, float)))
        return out

    def display(self, q: np.ndarray, motion: ViewerMotion | None = None, k: int = 0) -> None:
        """Pose the robot (and the arrows at sample k of ``motion``) in the viewer."""
        poses = self._visual_poses(np.asarray(q, float))
        if motion is not None and self.arrow_kinds:
            poses += self._arrow_poses(motion, k)
        for node, T, scale in poses:
            self.vis[node].set_transform(T @ np.diag([*scale, 1.0]))

    def animation(self, motion: ViewerMotion, *, speed: float = DEFAULT_SPEED,
                  max_frames: int = DEFAULT_MAX_FRAMES,
                  progress: Callable[[int], None] | None = None):
        """A meshcat Animation of the motion played at ``speed`` (motion s per playback s)."""
        meshcat = _meshcat()
        n = len(motion.t)
        idx = np.unique(np.linspace(0, n - 1, min(max(int(max_frames), 2), n)).round().astype(int))
        fps = 30.0
        anim = meshcat.animation.Animation(default_framerate=fps)
        t0 = float(motion.t[0])
        for count, k in enumerate(idx):
            frame_no = (float(motion.t[k]) - t0) / speed * fps
            frame = meshcat.animation.AnimationFrameVisualizer(anim, self.vis.path, frame_no)
            poses = self._visual_poses(motion.q[k])
            if self.arrow_kinds:
                poses += self._arrow_poses(motion, k)
            for node, T, scale in poses:
                frame[node].set_transform(T)
                if not np.allclose(scale, 1.0):
                    frame[node].set_property("scale", "vector3", [float(c) for c in scale])
            if progress is not None:
                progress(count)
        return anim


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _rigid(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _rotation_y_to(d: np.ndarray) -> np.ndarray:
    """A rotation whose y axis (three.js cylinders' axis) is the unit vector d, continuous in d."""
    y = d / np.linalg.norm(d)
    a = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(y, a)
    x /= np.linalg.norm(x)
    return np.column_stack([x, y, np.cross(x, y)])


def _rgb_int(rgb) -> int:
    r, g, b = (int(round(255 * float(c))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def _view_direction(points: np.ndarray) -> np.ndarray:
    """Unit vector from the robot towards the camera.

    A planar robot is seen from the side of its plane's normal closest to +z, tilted
    by about 40 deg towards -y (or +z for a vertical plane) so that arrows normal to
    the plane stay visible; other robots from (1, -1.2, 0.9).
    """
    if len(points) >= 3:
        _, s, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
        if s[0] > 0 and s[-1] < 1e-6 * s[0]:
            n = vt[-1]
            ref_up = np.array([0.0, -0.5, 1.0])
            if n @ ref_up < 0:
                n = -n
            ref = np.array([0.0, -1.0, 0.0]) if abs(n[2]) > 0.7 else np.array([0.0, 0.0, 1.0])
            w = ref - (ref @ n) * n
            w = w / np.linalg.norm(w) if np.linalg.norm(w) > 1e-9 else np.zeros(3)
            d = n + 0.85 * w
            return d / np.linalg.norm(d)
    d = np.array([1.0, -1.2, 0.9])
    return d / np.linalg.norm(d)


# --------------------------------------------------------------------------------------
# Self-contained HTML (no server)
# --------------------------------------------------------------------------------------
class _RecordingWindow:
    """Stands in for meshcat's ViewerWindow: keeps the scene tree in memory.

    It applies the commands the way meshcat's server does (set_object resets the
    node's properties, delete removes a subtree), so :meth:`commands` is the scene a
    browser would receive, in order, with the animation last.
    """

    def __init__(self):
        from meshcat.servers.tree import SceneTree
        self._tree_factory = SceneTree
        self.tree = SceneTree()
        self.animation: bytes | None = None

    def _node(self, path: list[str]):
        node = self.tree
        for p in path:
            node = node[p]
        return node

    def send(self, command) -> None:
        import umsgpack
        cmd = command.lower()
        data = umsgpack.packb(cmd)
        kind = cmd["type"]
        path = [p for p in str(cmd.get("path", "")).split("/") if p]
        if kind == "set_animation":
            self.animation = data
        elif kind == "set_object":
            node = self._node(path)
            node.object = data
            node.properties = []
        elif kind == "set_transform":
            self._node(path).transform = data
        elif kind == "set_property":
            self._node(path).properties.append(data)
        elif kind == "delete":
            if path:
                parent = self._node(path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = self._tree_factory()

    def commands(self) -> list[bytes]:
        from meshcat.servers.tree import walk
        out = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out


_STYLE = """<style>
body { margin: 0; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#pd-legend { position: absolute; left: 10px; top: 10px; max-width: 40vw; padding: 6px 9px;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px; font: 12px/1.5 sans-serif;
  color: #222; pointer-events: none; }
#pd-legend:empty { display: none; }
.pd-sw { display: inline-block; width: 11px; height: 11px; margin-right: 6px;
  vertical-align: -1px; border: 1px solid #555; }
</style>"""

# Shared by both pages: #t=T in the URL freezes the animation at motion time T [s];
# the legend's time line follows the animation. PD holds t0 [s] and the playback speed.
_TIMING_SCRIPT = """
var pdPending = true;  // a #t=... still to apply once the animation is there
var pdHold = null;     // the frozen playback time, re-applied after every later scene message
function pdSeek() {
  var m = /(?:^#|[#&?])t=([-+0-9.eE]+)/.exec(window.location.hash);
  if (!m) { pdPending = false; return; }
  if (PD === null || viewer.animator.actions.length === 0) return;
  var time = Math.max(0, (parseFloat(m[1]) - PD.t0) / PD.speed);
  viewer.animator.pause();
  viewer.animator.seek(0);
  viewer.animator.seek(time);
  viewer.animator.display_progress(time);
  pdPending = false;
  pdHold = time;
}
// three.js writes an animated value only when it changed since its last write, so a
// scene message that arrives after the seek (live page) would stay: seeking to the start
// (where the scene's own transforms come from) and back rewrites every moving part.
(function () {
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    handle(cmd);
    if (pdHold !== null && !viewer.animator.playing && cmd.type !== "set_animation") {
      viewer.animator.seek(0);
      viewer.animator.seek(pdHold);
    }
  };
})();
function pdTick() {
  if (pdPending) pdSeek();
  if (viewer.animator.playing) pdHold = null;
  var el = document.getElementById("pd-time");
  if (el && PD !== null && viewer.animator.actions.length > 0)
    el.textContent = "t = " + (PD.t0 + viewer.animator.time * PD.speed).toFixed(3) + " s";
  requestAnimationFrame(pdTick);
}
window.addEventListener("hashchange", function () { pdPending = true; pdSeek(); });
pdTick();
"""

_HTML = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
{style}
</head>
<body>
<div id="meshcat-pane"></div>
<div id="pd-legend">{legend}</div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var PD = {{t0: {t0}, speed: {speed}}};
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var bin = atob(commands[i]);
    var bytes = new Uint8Array(bin.length);
    for (var k = 0; k < bin.length; k++) bytes[k] = bin.charCodeAt(k);
    viewer.handle_command_bytearray(bytes);
  }}
}})();
{timing}
pdSeek();
</script>
</body>
</html>
"""

# The live page: Meshcat's own index.html plus the legend, which it polls from
# legend.json (rewritten by the viewer whenever the view changes).
_LIVE_INDEX = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
{style}
</head>
<body>
<div id="meshcat-pane"></div>
<div id="pd-legend"></div>
<script src="main.min.js"></script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
try {{ viewer.connect(); }} catch (e) {{ console.info("not connected to the Meshcat server: ", e); }}
var PD = null;  // {{html, t0 [s], speed}} from legend.json
function pdLegend() {{
  fetch("legend.json", {{cache: "no-store"}})
    .then(function (r) {{ return r.ok ? r.json() : null; }})
    .then(function (d) {{
      if (d && (PD === null || d.html !== PD.html)) {{
        PD = d;
        document.getElementById("pd-legend").innerHTML = d.html;
        pdPending = true;
      }}
    }})
    .catch(function () {{}});
}}
{timing}
pdLegend();
setInterval(pdLegend, 1000);
</script>
</body>
</html>
"""


def _viewer_js() -> str:
    meshcat = _meshcat()
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ViewerError(f"meshcat's viewer script is missing ({exc}); reinstall meshcat") from None


def _prepare(scene: _Scene, robot: ParallelRobot, motion: ViewerMotion | None, *, q, arrows: bool,
             force_scale, torque_scale, speed: float) -> Legend:
    legend = Legend(robot.name, scene.legend_chains, speed=speed)
    if motion is not None:
        scene.frame(motion.q[:: max(1, len(motion.t) // 50)])
        if arrows:
            legend.arrows = scene.add_arrows(motion, force_scale=force_scale, torque_scale=torque_scale)
        duration = float(motion.t[-1] - motion.t[0])
        label = f" ({motion.label})" if motion.label else ""
        legend.motion = (f"motion{label}: {duration:.3g} s played at {speed:g}x "
                         f"({duration / speed:.3g} s, looping)")
        legend.t0 = float(motion.t[0])
        scene.display(motion.q[0], motion, 0)
    else:
        qq = scene.q0 if q is None else np.asarray(q, float)
        scene.frame(qq)
        scene.display(qq)
    return legend


def _check_playback(speed: float, max_frames: int) -> None:
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        raise ViewerError(f"playback speed must be a positive number, got {speed!r}")
    if int(max_frames) < 2:
        raise ViewerError(f"max_frames must be at least 2, got {max_frames!r}")


def scene_html(robot: ParallelRobot, *, motion: ViewerMotion | None = None, q: np.ndarray | None = None,
               arrows: bool = True, speed: float = DEFAULT_SPEED, max_frames: int = DEFAULT_MAX_FRAMES,
               force_scale: float | None = None, torque_scale: float | None = None,
               geometry: str = "auto", title: str | None = None,
               progress: Callable[[int], None] | None = None) -> tuple[str, Legend]:
    """The self-contained HTML page of a view, and its legend (see :func:`export_html`)."""
    _check_playback(speed, max_frames)
    meshcat = _meshcat()
    window = _RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene = _Scene(vis, robot, geometry)
    legend = _prepare(scene, robot, motion, q=q, arrows=arrows, force_scale=force_scale,
                      torque_scale=torque_scale, speed=speed)
    if motion is not None and len(motion.t) > 1:
        anim = scene.animation(motion, speed=speed, max_frames=max_frames, progress=progress)
        vis.set_animation(anim, play=True, repetitions=float("inf"))
    blobs = [base64.b64encode(b).decode("ascii") for b in window.commands()]
    page = _HTML.format(title=html.escape(title or f"parallel_dyn: {robot.name}"), style=_STYLE,
                        legend=legend.html(), viewer_js=_viewer_js(), commands=json.dumps(blobs),
                        t0=repr(legend.t0), speed=repr(float(speed)), timing=_TIMING_SCRIPT)
    return page, legend


def check_html_path(path: str | Path) -> Path:
    """Validate the target of :func:`export_html` before any work: a file path (absent,
    or an existing file to replace) in an existing, writable folder.

    Raises:
        ViewerError: naming the problem and what to give instead.
    """
    import os
    path = Path(path).expanduser()
    if path.is_dir():
        raise ViewerError(f"cannot write the HTML view to {path}: it is a folder; give a file "
                          f"path, e.g. {path / 'view.html'}")
    if path.exists() and not path.is_file():
        raise ViewerError(f"cannot write the HTML view to {path}: it is not a regular file")
    folder = path.parent
    if not folder.is_dir():
        raise ViewerError(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ViewerError(f"cannot write {path}: folder {folder} is not writable")
    return path


def export_html(robot: ParallelRobot, path: str | Path, *, motion: ViewerMotion | None = None,
                q: np.ndarray | None = None, arrows: bool = True, speed: float = DEFAULT_SPEED,
                max_frames: int = DEFAULT_MAX_FRAMES, force_scale: float | None = None,
                torque_scale: float | None = None, geometry: str = "auto", title: str | None = None,
                progress: Callable[[int], None] | None = None) -> Legend:
    """Write a self-contained HTML view of the robot (offline; no server is started).

    Args:
        path: the HTML file to write (atomically).
        motion: a motion to animate (plays and loops on open); ``#t=T`` appended to the
            URL freezes it at motion time T [s]. Without it the robot is shown at ``q``.
        q: configuration, shape (nq,), when there is no motion (default: the working mode).
        arrows: draw force and torque arrows when the motion carries them.
        speed: playback speed (motion seconds per playback second), > 0.
        max_frames: most key frames of the animation (samples are picked evenly; the
            browser interpolates between them).
        force_scale: straight arrow length per newton [m/N]; default: the largest force
            is drawn half as long as the robot's bounding radius.
        torque_scale: angle swept by curved torque arrows per N*m [deg/(N*m)]; default:
            the largest torque sweeps 270 deg. Give the scales of one export
            (``legend.force_scale``, ``legend.torque_scale``) to another to compare motions.
        geometry: one of :data:`GEOMETRY_STYLES`.
        progress: optional callable(k) after each animation frame.
    Returns:
        the :class:`Legend` (chains, arrow scales) of the page.
    Raises:
        ViewerError: ``path`` is a folder or is in a missing or read-only folder
        (:func:`check_html_path`, checked before the page is built).
    """
    from ..fileio import atomic_write_text
    path = check_html_path(path)
    page, legend = scene_html(robot, motion=motion, q=q, arrows=arrows, speed=speed,
                              max_frames=max_frames, force_scale=force_scale,
                              torque_scale=torque_scale, geometry=geometry, title=title,
                              progress=progress)
    atomic_write_text(path, page)
    return legend


# --------------------------------------------------------------------------------------
# Live viewer (a Meshcat server in a child process that never outlives this one)
# --------------------------------------------------------------------------------------
# The server boots through this stub: on Linux it asks the kernel for SIGTERM when its
# parent dies (prctl PR_SET_PDEATHSIG), then runs meshcat's own server module on the
# viewer's folder (the page with the legend), which it removes when it stops.
_SERVER_BOOT = """\
import os, sys
parent, ROOT = int(sys.argv[1]), sys.argv[2]
if sys.platform.startswith("linux"):
    import ctypes
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, 15, 0, 0, 0)
    except (OSError, AttributeError):
        pass
if os.getppid() != parent:
    sys.exit(0)
sys.argv = ["meshcat-server"]
import shutil, signal
signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
from meshcat.servers import zmqserver
zmqserver.VIEWER_ROOT = ROOT  # the page with the legend (a copy of meshcat's, see _LIVE_INDEX)
try:
    zmqserver.main()
finally:  # also when the parent died without cleaning up
    shutil.rmtree(ROOT, ignore_errors=True)
"""


class LiveViewer:
    """A live Meshcat view of a robot in the browser; use it as a context manager.

    The Meshcat server runs in a child process owned by this object. It is stopped by
    :meth:`close` -- called by ``with``, at interpreter exit, and on SIGTERM (while the
    viewer is open and no other SIGTERM handler is installed, SIGTERM is turned into
    ``SystemExit``) -- and, on Linux, killed by the kernel if this process dies.
    meshcat's own messages never reach stdout.

    Example::

        with LiveViewer(robot) as viewer:
            print(viewer.url, file=sys.stderr)
            viewer.play(ViewerMotion.from_result(result))
            viewer.wait()          # until Ctrl-C / SIGTERM

    Attributes:
        url: the page to open; server_pid: the server's process id; legend: the last
        legend shown (None before :meth:`display` or :meth:`play`).
    """

    def __init__(self, robot: ParallelRobot, *, geometry: str = "auto", open_browser: bool = False,
                 startup_timeout: float = 30.0):
        meshcat = _meshcat()
        self.robot = robot
        self.legend: Legend | None = None
        self._proc: subprocess.Popen | None = None
        self._log = tempfile.TemporaryFile()
        self._root: Path | None = None
        self._old_sigterm = None
        self._closed = False
        atexit.register(self.close)
        try:
            self._install_sigterm()
            self._start_server(startup_timeout)
            with redirect_stdout(io.StringIO()):
                self.vis = meshcat.Visualizer(zmq_url=self.zmq_url)
            self.scene = _Scene(self.vis, robot, geometry)
            self.display(self.scene.q0)
            if open_browser:
                import webbrowser
                webbrowser.open(self.url, new=2)
        except BaseException:
            self.close()
            raise

    # -- server process -------------------------------------------------------------
    def _start_server(self, timeout: float) -> None:
        import shutil
        meshcat = _meshcat()
        self._root = Path(tempfile.mkdtemp(prefix="parallel_dyn_view_"))
        shutil.copy(Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js", self._root)
        (self._root / "index.html").write_text(
            _LIVE_INDEX.format(title=html.escape(f"parallel_dyn: {self.robot.name}"), style=_STYLE,
                               timing=_TIMING_SCRIPT), encoding="utf-8")
        env = dict(os.environ)
        site = str(Path(meshcat.__file__).resolve().parent.parent)
        env["PYTHONPATH"] = site + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_BOOT, str(os.getpid()), str(self._root),
             "meshcat.servers.zmqserver"],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log, env=env,
            start_new_session=True)
        # a thread reads the server's stdout (the two URL lines, then drains it) so that
        # the wait below can time out; select() on a buffered pipe would miss lines
        lines: queue.Queue = queue.Queue()
        stream = self._proc.stdout

        def _reader():
            for raw in stream:
                lines.put(raw.decode("utf-8", "replace").strip())
            lines.put(None)

        threading.Thread(target=_reader, daemon=True).start()
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        while len(urls) < 2:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                line = lines.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            if line is None:
                break
            for key in ("zmq_url", "web_url"):
                if line.startswith(key + "="):
                    urls[key] = line[len(key) + 1:]
        if len(urls) < 2:
            self._log.seek(0)
            tail = self._log.read().decode("utf-8", "replace")[-800:]
            self._stop_server()
            raise ViewerError(f"the Meshcat server did not start within {timeout:g} s"
                              + (f": {tail.strip()}" if tail.strip() else ""))
        self.zmq_url, self.url = urls["zmq_url"], urls["web_url"]

    @property
    def server_pid(self) -> int | None:
        """Process id of the Meshcat server (None once closed)."""
        return None if self._proc is None else self._proc.pid

    def alive(self) -> bool:
        """Whether the Meshcat server is running."""
        return self._proc is not None and self._proc.poll() is None

    def _stop_server(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()

    def _install_sigterm(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
            def _exit(signum, frame):
                raise SystemExit(128 + signum)
            self._old_sigterm = signal.signal(signal.SIGTERM, _exit)

    def close(self) -> None:
        """Stop the Meshcat server and release everything (idempotent)."""
        if self._closed:
            return
        self._closed = True
        vis = getattr(self, "vis", None)
        if vis is not None:
            try:
                vis.window.zmq_socket.close(linger=0)
            except AttributeError:
                pass
        self._stop_server()
        self._log.close()
        if self._root is not None:
            import shutil
            shutil.rmtree(self._root, ignore_errors=True)
            self._root = None
        atexit.unregister(self.close)
        if self._old_sigterm is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._old_sigterm)
            self._old_sigterm = None

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- showing -----------------------------------------------------------------------
    def _require_open(self) -> None:
        if self._closed or not self.alive():
            raise ViewerError("the Meshcat server is not running (viewer closed or server exited)")

    def display(self, q: np.ndarray) -> Legend:
        """Show the robot at configuration q, shape (nq,), framed by the camera."""
        self._require_open()
        self.legend = _prepare(self.scene, self.robot, None, q=q, arrows=False, force_scale=None,
                               torque_scale=None, speed=DEFAULT_SPEED)
        self._publish_legend()
        return self.legend

    def play(self, motion: ViewerMotion, *, arrows: bool = True, speed: float = DEFAULT_SPEED,
             max_frames: int = DEFAULT_MAX_FRAMES, force_scale: float | None = None,
             torque_scale: float | None = None,
             progress: Callable[[int], None] | None = None) -> Legend:
        """Send the motion as an animation that the browser plays and loops.

        Arguments as in :func:`export_html`. Returns the legend (also on ``self.legend``).
        """
        self._require_open()
        _check_playback(speed, max_frames)
        self.legend = _prepare(self.scene, self.robot, motion, q=None, arrows=arrows,
                               force_scale=force_scale, torque_scale=torque_scale, speed=speed)
        if len(motion.t) > 1:
            anim = self.scene.animation(motion, speed=speed, max_frames=max_frames, progress=progress)
            self.vis.set_animation(anim, play=True, repetitions=float("inf"))
        self._publish_legend()
        return self.legend

    def _publish_legend(self) -> None:
        """Write legend.json, which the live page polls."""
        from ..fileio import atomic_write_text
        if self._root is not None and self.legend is not None:
            atomic_write_text(self._root / "legend.json", json.dumps(
                {"html": self.legend.html(), "t0": self.legend.t0, "speed": self.legend.speed}))

    def wait(self, timeout: float | None = None) -> None:
        """Block until the timeout [s] (None: forever), Ctrl-C, SIGTERM, or the server exits.

        Raises:
            ViewerError: the server exited on its own.
        """
        end = None if timeout is None else time.monotonic() + timeout
        while end is None or time.monotonic() < end:
            if not self.alive():
                raise ViewerError("the Meshcat server exited")
            time.sleep(0.2)
