"""Parametric generator of the spatial delta robot (URDF open tree + robot.yaml).

``robots/delta`` is written by :func:`write_delta`; a test checks that the
committed files are exactly what this module writes::

    from parallel_dyn.model.generators.spatial import DeltaParameters, write_delta
    write_delta("mydelta", DeltaParameters(rod_length=0.5))

The mechanism (Clavel's delta): three legs at 0, 120 and 240 degrees around the
base z axis. Leg i has an actuated revolute ``A{i}`` about the tangential axis at
radius ``base_radius``, an arm of length ``arm_length`` and a parallelogram of two
parallel rods of length ``rod_length``, ``width`` apart, whose lower ends hold the
moving platform. The platform is a free body (a floating joint in the tree): its
orientation is not imposed by the tree but kept constant by the six rods, as in the
real machine.

How the parallelograms are modelled: each rod hangs from the arm's tip by a
universal joint (``U{i}{j}a`` about the arm's tangential axis, then ``U{i}{j}b``
about the rod's own x axis) and meets the platform at a spherical joint, which is
the cut: a ``point`` closure (3 rows) between the rod tip and the platform's
attachment point. The ball-and-socket at both ends of the real rods leaves a spin
of each rod about its own axis that no force drives and no actuator controls; the
universal joint at the top removes exactly that idle spin and nothing else. Rows:
6 rods x 3 = 18; tree velocities: 3 arms + 6 rods x 2 + platform 6 = 21; mobility
21 - 18 = 3 (x, y, z of the platform).

All quantities are SI: lengths [m], masses [kg], inertia [kg*m^2].
Links: the arm is a uniform bar along its x axis; each rod a uniform slender
cylinder along its -z axis; the platform a uniform disc.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ...fileio import atomic_write_text

#: Angular positions of the three legs around the base z axis [rad].
DELTA_LEG_ANGLES: tuple[float, ...] = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)


@dataclass(frozen=True)
class DeltaParameters:
    """Geometry and inertia of the delta robot.

    Attributes:
        base_radius: distance from the base centre to each actuated axis [m].
        platform_radius: distance from the platform centre to each parallelogram's
            lower bar [m].
        arm_length: actuated arm length [m]; rod_length: parallelogram rod length [m].
        width: distance between the two rods of a parallelogram [m].
        arm_mass, rod_mass, platform_mass: [kg]; rod_radius, arm_radius: [m] (inertia only).
        home: platform position of the working mode [m], shape (3,).
        gravity: [m/s^2]; the base is horizontal and gravity points down (-z).
        effort: actuator torque limit [N*m].
    """

    base_radius: float = 0.16
    platform_radius: float = 0.04
    arm_length: float = 0.2
    rod_length: float = 0.45
    width: float = 0.05
    arm_mass: float = 0.2
    rod_mass: float = 0.03
    platform_mass: float = 0.1
    arm_radius: float = 0.01
    rod_radius: float = 0.004
    home: tuple[float, float, float] = (0.0, 0.0, -0.44)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    effort: float = 20.0


def _f(x: float) -> str:
    return repr(float(x)) if x != 0 else "0"


def _v(values) -> str:
    return " ".join(_f(c) for c in values)


def urdf_inertial(mass: float, com, inertia_diag) -> str:
    """A URDF <inertial> element with a diagonal inertia about the centre of mass."""
    ixx, iyy, izz = inertia_diag
    return (f"    <inertial>\n      <origin xyz=\"{_v(com)}\" rpy=\"0 0 0\"/>\n"
            f"      <mass value=\"{_f(mass)}\"/>\n"
            f"      <inertia ixx=\"{_f(ixx)}\" ixy=\"0\" ixz=\"0\" iyy=\"{_f(iyy)}\" iyz=\"0\" "
            f"izz=\"{_f(izz)}\"/>\n    </inertial>\n")


def urdf_link(name: str, inertial: str = "", visual: str = "") -> str:
    """A URDF <link> (massless when ``inertial`` is empty)."""
    if not inertial and not visual:
        return f'  <link name="{name}"/>\n'
    return f'  <link name="{name}">\n{inertial}{visual}  </link>\n'


def urdf_cylinder_visual(name: str, length: float, radius: float, xyz, rpy, rgba: str) -> str:
    """A cylinder <visual> element (the cylinder's axis is the visual frame's z)."""
    return (f"    <visual>\n      <origin xyz=\"{_v(xyz)}\" rpy=\"{_v(rpy)}\"/>\n"
            f"      <geometry><cylinder radius=\"{_f(radius)}\" length=\"{_f(length)}\"/></geometry>\n"
            f"      <material name=\"{name}_color\"><color rgba=\"{rgba}\"/></material>\n"
            f"    </visual>\n")


def urdf_joint(name: str, jtype: str, parent: str, child: str, xyz=(0.0, 0.0, 0.0),
               rpy=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), limit: float = 1000.0,
               effort: float = 1000.0) -> str:
    """A URDF <joint>; ``limit`` is the symmetric position limit [rad or m]."""
    out = f'  <joint name="{name}" type="{jtype}">\n'
    out += f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    out += f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>\n'
    if jtype in ("revolute", "prismatic", "continuous"):
        out += f'    <axis xyz="{_v(axis)}"/>\n'
        out += (f'    <limit lower="{_f(-limit)}" upper="{_f(limit)}" effort="{_f(effort)}" '
                f'velocity="1000"/>\n')
    out += "  </joint>\n"
    return out


def urdf_header(name: str, doc: str) -> str:
    """XML header, a generated-file comment and the root link ``base``."""
    return (f'<?xml version="1.0"?>\n<!-- Generated by parallel_dyn: {doc} -->\n'
            f'<robot name="{name}">\n  <link name="base"/>\n')


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def delta_arm_angles(p: DeltaParameters, point) -> np.ndarray:
    """Closed-form inverse kinematics: actuated angles for a platform position.

    In leg i's frame (x radial, y tangential, z up), the elbow is at
    ``(R + L cos t, 0, -L sin t)`` and the centre of the parallelogram's lower bar
    at ``(x' + r, y', z)``; the rod length gives ``A cos t + B sin t = C``. The
    elbow-out branch is taken (arms below the base for the default home).

    Args:
        point: platform position (x, y, z) [m].
    Returns:
        the three arm angles [rad], shape (3,) (positive = arm below the base plane).
    Raises:
        ValueError: the point is out of reach.
    """
    x, y, z = (float(c) for c in point)
    out = np.zeros(3)
    for i, phi in enumerate(DELTA_LEG_ANGLES):
        xl = math.cos(phi) * x + math.sin(phi) * y
        yl = -math.sin(phi) * x + math.cos(phi) * y
        a = p.base_radius - p.platform_radius - xl
        A, B = 2.0 * a * p.arm_length, 2.0 * z * p.arm_length
        C = p.rod_length**2 - yl**2 - a**2 - p.arm_length**2 - z**2
        r = math.hypot(A, B)
        if r == 0.0 or abs(C / r) > 1.0:
            raise ValueError(f"point {tuple(point)} is out of reach of leg {i + 1}")
        out[i] = math.atan2(B, A) + math.acos(C / r)
    return out


def delta_configuration(p: DeltaParameters, point) -> dict:
    """Every joint value of the assembled delta with the platform at ``point`` [m].

    Returns:
        {joint name: value} ([rad], the platform joint as [x, y, z, qx, qy, qz, qw]).
    """
    theta = delta_arm_angles(p, point)
    cfg: dict = {}
    for i, phi in enumerate(DELTA_LEG_ANGLES, start=1):
        th = theta[i - 1]
        Rz = _rot_z(phi)
        R_arm = Rz @ _rot_y(th)
        base_pt = Rz @ np.array([p.base_radius, 0.0, 0.0])
        cfg[f"A{i}"] = float(th)
        for j, side in ((1, 1.0), (2, -1.0)):
            top = base_pt + R_arm @ np.array([p.arm_length, side * p.width / 2, 0.0])
            bottom = np.asarray(point, float) + Rz @ np.array([p.platform_radius,
                                                                side * p.width / 2, 0.0])
            d = R_arm.T @ (bottom - top) / p.rod_length  # rod direction in arm axes
            b = math.asin(max(-1.0, min(1.0, d[1])))
            a = math.atan2(-d[0], -d[2])
            cfg[f"U{i}{j}a"] = float(a)
            cfg[f"U{i}{j}b"] = float(b)
    cfg["platform_joint"] = [float(c) for c in point] + [0.0, 0.0, 0.0, 1.0]
    return cfg


def delta_urdf(p: DeltaParameters) -> str:
    """URDF text of the delta's open tree (see the module docstring)."""
    colors = ("0.85 0.25 0.2 1", "0.2 0.55 0.85 1", "0.25 0.7 0.3 1")
    out = urdf_header("delta", "spatial delta robot, parallelograms as U-S rods")
    L, l = p.arm_length, p.rod_length
    arm_i = (p.arm_mass * p.arm_radius**2 / 2, p.arm_mass * L**2 / 12, p.arm_mass * L**2 / 12)
    for i, phi in enumerate(DELTA_LEG_ANGLES, start=1):
        c = colors[i - 1]
        arm_vis = urdf_cylinder_visual(f"arm{i}", L, p.arm_radius, (L / 2, 0, 0),
                                       (0, math.pi / 2, 0), c)
        out += urdf_link(f"arm{i}", urdf_inertial(p.arm_mass, (L / 2, 0, 0), arm_i), arm_vis)
        out += urdf_joint(f"A{i}", "revolute", "base", f"arm{i}",
                          xyz=(p.base_radius * math.cos(phi), p.base_radius * math.sin(phi), 0),
                          rpy=(0, 0, phi), axis=(0, 1, 0), limit=math.pi, effort=p.effort)
        out += delta_rods_urdf(i, f"arm{i}", L, l=l, width=p.width, rod_radius=p.rod_radius,
                               rod_mass=p.rod_mass, rgba=c)
    return out + delta_platform_urdf(p.platform_radius, p.width, p.platform_mass) + "</robot>\n"


def delta_rods_urdf(i: int, parent: str, x: float, *, l: float, width: float,
                    rod_radius: float, rod_mass: float, rgba: str) -> str:
    """URDF of leg i's two parallel rods (links cross<i><j>, rod<i><j>, rod<i><j>_tip),
    hung from ``parent`` by universal joints U<i><j>a/b at (x, +-width/2, 0).

    Args:
        i: leg number; parent: the link the rods hang from; x: the joints' offset along
        the parent's x axis [m]; l: rod length [m]; width: rod spacing [m];
        rod_radius [m], rod_mass [kg]; rgba: colour.
    """
    rod_i = (rod_mass * l**2 / 12, rod_mass * l**2 / 12, rod_mass * rod_radius**2 / 2)
    out = ""
    for j, side in ((1, 1.0), (2, -1.0)):
        out += urdf_link(f"cross{i}{j}")
        rod_vis = urdf_cylinder_visual(f"rod{i}{j}", l, rod_radius * 1.5, (0, 0, -l / 2),
                                       (0, 0, 0), rgba)
        out += urdf_link(f"rod{i}{j}", urdf_inertial(rod_mass, (0, 0, -l / 2), rod_i), rod_vis)
        out += urdf_link(f"rod{i}{j}_tip")
        out += urdf_joint(f"U{i}{j}a", "revolute", parent, f"cross{i}{j}",
                          xyz=(x, side * width / 2, 0), axis=(0, 1, 0), limit=math.pi)
        out += urdf_joint(f"U{i}{j}b", "revolute", f"cross{i}{j}", f"rod{i}{j}",
                          axis=(1, 0, 0), limit=math.pi)
        out += urdf_joint(f"rod{i}{j}_tip_fixed", "fixed", f"rod{i}{j}", f"rod{i}{j}_tip",
                          xyz=(0, 0, -l))
    return out


def delta_platform_urdf(platform_radius: float, width: float, mass: float) -> str:
    """URDF of a delta's free platform and its six rod-end frames P<i><j>.

    Args:
        platform_radius: distance of each leg's pair centre from the axis [m];
        width: spacing of a leg's two parallel rods [m]; mass: platform mass [kg].
    """
    rp = platform_radius + width / 2
    inertia = (mass * rp**2 / 4, mass * rp**2 / 4, mass * rp**2 / 2)
    visual = urdf_cylinder_visual("platform", 0.01, rp, (0, 0, 0), (0, 0, 0), "0.3 0.3 0.3 1")
    out = urdf_link("platform", urdf_inertial(mass, (0, 0, 0), inertia), visual)
    out += urdf_joint("platform_joint", "floating", "base", "platform")
    for i, phi in enumerate(DELTA_LEG_ANGLES, start=1):
        for j, side in ((1, 1.0), (2, -1.0)):
            xyz = _rot_z(phi) @ np.array([platform_radius, side * width / 2, 0.0])
            out += urdf_link(f"P{i}{j}")
            out += urdf_joint(f"P{i}{j}_fixed", "fixed", "platform", f"P{i}{j}", xyz=tuple(xyz))
    return out


def delta_yaml(p: DeltaParameters) -> dict:
    """robot.yaml content (as a dict) of the delta robot."""
    cfg = delta_configuration(p, p.home)
    cfg = {k: (round(v, 10) if isinstance(v, float) else [round(c, 10) for c in v])
           for k, v in cfg.items()}
    loops = [{"name": f"S{i}{j}", "frame_a": f"rod{i}{j}_tip", "frame_b": f"P{i}{j}",
              "type": "point"} for i in (1, 2, 3) for j in (1, 2)]
    return {
        "schema": 1,
        "name": "delta",
        "description": "Spatial delta robot (Clavel): three actuated arms, parallelograms "
                       "modelled as universal-spherical rods, translating platform",
        "source": "parallel_dyn.model.generators.spatial.delta",
        "license": "BSD-3-Clause",
        "urdf": "robot.urdf",
        "gravity": list(p.gravity),
        "loops": loops,
        "actuation": {"non_redundant": ["A1", "A2", "A3"]},
        "passive_joints": [f"U{i}{j}{s}" for i in (1, 2, 3) for j in (1, 2) for s in "ab"],
        "end_effector": {"frame": "platform", "coordinates": ["x", "y", "z"]},
        "working_modes": {"elbow_out": {"configuration": cfg, "task": list(p.home)}},
        "limits": {f"A{i}": {"effort": p.effort} for i in (1, 2, 3)},
    }


def _plain_zeros(value):
    """``value`` with every -0.0 written 0.0 (nested dicts, lists and tuples): a rounded
    residual of either sign is the same zero, and the file must not depend on it."""
    if isinstance(value, float):
        return value + 0.0  # -0.0 + 0.0 == +0.0; every other float unchanged
    if isinstance(value, dict):
        return {k: _plain_zeros(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain_zeros(v) for v in value]
    return value


def dump_yaml(spec: dict, generator: str) -> str:
    """YAML text of a robot.yaml dict, with a generated-file header (no -0.0 in it)."""
    return (f"# Generated by {generator}; edit the parameters, not this file.\n"
            + yaml.safe_dump(_plain_zeros(spec), sort_keys=False, default_flow_style=None,
                             width=100))


def write_robot_folder(folder: str | Path, urdf: str, yaml_text: str) -> Path:
    """Write robot.urdf and robot.yaml into ``folder`` (atomically, file by file)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / "robot.urdf", urdf)
    atomic_write_text(folder / "robot.yaml", yaml_text)
    return folder


def write_delta(folder: str | Path, p: DeltaParameters | None = None) -> Path:
    """Write robot.urdf and robot.yaml of a delta robot into ``folder``."""
    p = DeltaParameters() if p is None else p
    return write_robot_folder(folder, delta_urdf(p),
                              dump_yaml(delta_yaml(p), "parallel_dyn.model.generators.spatial"))
