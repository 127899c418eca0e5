"""What is drawn of a robot: its chains, their colours, and its visual model.

A chain is a branch of the kinematic tree below its first fork (for the built-in
robots, each branch that starts at the world); the joints above the fork form the
trunk. Robots whose description has meshes keep them; the others are drawn from
their kinematics by :func:`primitive_visual_model`: links as bars between joints,
revolute joints as cylinders on their axes (actuated ones dark, passive ones a light
tint of the chain colour), the fixed pivots as grey discs joined by a grey base
outline, the end effector as a dark sphere. Lengths in [m].
"""
from __future__ import annotations

import io
import math
import warnings
from collections.abc import Sequence
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import coal
import pinocchio as pin
import yaml

from ..errors import ViewerError
from ..model.robot import ParallelRobot
from .colors import (ACTUATED_JOINT_RGB, BASE_RGB, CHAIN_PALETTE, END_EFFECTOR_RGB, TRUNK_RGB,
                     tint)
from .options import GEOMETRY_STYLES
from .transforms import rotation_z_to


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


def chain_of_joint(robot: ParallelRobot) -> dict[int, int]:
    """{joint id: index of its chain in :func:`chains`}; the world and the trunk map to -1."""
    model = robot.model
    out = {j: -1 for j in range(model.njoints)}
    for k, names in enumerate(chains(robot)):
        for n in names:
            out[model.getJointId(n)] = k
    return out


def joint_list(names: Sequence[str], most: int = 4) -> str:
    """Joint names for a legend line, shortened after ``most`` names."""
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
        with redirect_stderr(err):
            return pin.buildGeomFromUrdf(robot.model, str(urdf), pin.GeometryType.VISUAL,
                                         package_dirs=dirs)
    except (ValueError, RuntimeError) as exc:
        warnings.warn(f"robot '{robot.name}': cannot load the URDF visuals ({exc}); "
                      "drawing primitives", stacklevel=2)
        return None


def has_mesh(gm: pin.GeometryModel | None) -> bool:
    """Whether a visual model holds mesh files (.dae, .stl, .obj)."""
    if gm is None:
        return False
    return any(Path(g.meshPath).suffix.lower() in (".dae", ".stl", ".obj") for g in gm.geometryObjects)


def visual_colors(robot: ParallelRobot, gm: pin.GeometryModel) -> dict[int, tuple]:
    """{chain index: RGB of the chain's first visual} for the chains that have visuals."""
    of = chain_of_joint(robot)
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
    found = visual_colors(robot, description)
    colored = list(found.values())
    saturated = all(max(c) - min(c) > 0.2 for c in colored)
    if not colored or len(set(colored)) != len(colored) or not saturated:
        return palette
    return [found.get(k, palette[k]) for k in range(n)]


def joint_kinds(robot: ParallelRobot) -> dict[int, tuple[str, np.ndarray]]:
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


def joint_points(robot: ParallelRobot, qs: np.ndarray) -> np.ndarray:
    """World positions of every joint and frame origin over configurations, shape (k, 3) [m]."""
    model = robot.model
    data = model.createData()
    pts = []
    for q in np.atleast_2d(qs):
        pin.framesForwardKinematics(model, data, q)
        pts.extend(data.oMi[j].translation.copy() for j in range(1, model.njoints))
        pts.extend(f.translation.copy() for f in data.oMf)
    return np.array(pts)


def bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre [m], shape (3,); radius [m], at least 1 mm) of a sphere around points (k, 3)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = float(np.linalg.norm(points - center, axis=1).max())
    return center, max(radius, 1e-3)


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
    model = robot.model
    q0 = robot.working_mode().q_guess
    _, R = bounding_sphere(joint_points(robot, q0))
    r = 0.02 * R if radius is None else float(radius)
    colors = list(colors) if colors is not None else chain_colors(robot, description_visual_model(robot))
    actuated = set(robot.actuation() if actuated is None else actuated)
    of = chain_of_joint(robot)
    kinds = joint_kinds(robot)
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
        add(name, joint, pin.SE3(rotation_z_to(d), 0.5 * (a + b)), coal.Cylinder(rad, length), rgb)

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
        light = tint(colors[of[j]] if of[j] >= 0 else TRUNK_RGB)
        if kind == "revolute":
            act = name in actuated
            rad, length = (2.4 * r, 3.2 * r) if act else (1.8 * r, 2.8 * r)
            add(f"joint_{name}", j, pin.SE3(rotation_z_to(axis), np.zeros(3)),
                coal.Cylinder(rad, length), ACTUATED_JOINT_RGB if act else light)
        elif kind == "other":
            add(f"joint_{name}", j, pin.SE3.Identity(), coal.Sphere(1.8 * r), light)

    # base: pivots of the chains on the world, and the outline joining them
    pivots = []
    for j in range(1, model.njoints):
        if model.parents[j] == 0 and kinds[j][0] == "revolute":
            M = model.jointPlacements[j]
            axis_w = M.rotation @ kinds[j][1]
            disc = pin.SE3(rotation_z_to(axis_w), M.translation - 2.6 * r * axis_w)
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
        return with_end_effector(robot, desc), "description"
    if geometry == "auto" and has_mesh(desc):
        return with_end_effector(robot, desc), "description"
    return primitive_visual_model(robot), "primitives"


def with_end_effector(robot: ParallelRobot, gm: pin.GeometryModel) -> pin.GeometryModel:
    """A copy of the visuals with the end-effector sphere of the primitive style added."""
    out = gm.copy()
    _, R = bounding_sphere(joint_points(robot, robot.working_mode().q_guess))
    f = robot.model.frames[robot.task.frame_id]
    go = pin.GeometryObject("end_effector", f.parentJoint, robot.task.frame_id, f.placement,
                            coal.Sphere(0.052 * R))
    go.meshColor = np.array([*END_EFFECTOR_RGB, 1.0])
    out.addGeometryObject(go)
    return out

