"""Parametric generator of the n-UPS Gough-Stewart platform (URDF open tree + robot.yaml).

``robots/6ups`` (six legs, the classical hexapod) and ``robots/8ups`` (eight legs:
actuation redundancy) are written by :func:`write_stewart`; a test checks that the
committed files are exactly what this module writes::

    from parallel_dyn.model.generators.stewart import StewartParameters, write_stewart
    write_stewart("myhexapod", StewartParameters(home_height=0.35))

The mechanism: ``n = 2 * pairs`` legs join the base to a moving platform. Leg i is
universal (U) - prismatic (P, actuated) - spherical (S):

- the universal joint at base point ``a_i``: ``U{i}a`` about the x axis of a frame
  whose z axis points along the leg at the home pose, then ``U{i}b`` about the y axis
  of the (massless) cross; the cylinder ``cylinder{i}`` hangs from the cross;
- the prismatic actuator ``P{i}`` slides the piston ``piston{i}`` along the cylinder's
  z axis; its coordinate *is the leg length* [m] (the distance from the universal
  joint's centre to the spherical joint's centre), so the closed-form inverse
  kinematics reads the actuated coordinates directly;
- the spherical joint where the piston meets the platform is the cut: a ``point``
  closure (3 rows) between the piston's frame ``piston{i}`` (its origin is the
  sphere's centre) and the platform's attachment frame ``S{i}``.

The platform is a free body (a floating joint in the tree): its pose is imposed by the
legs only. Rows 3 n; tree velocities 3 n + 6; mobility 6, the platform pose
``x, y, z, rx, ry, rz`` (position [m]; roll, pitch, yaw of the platform's world
orientation [rad], ``R = Rz(rz) Ry(ry) Rx(rx)``: see :mod:`parallel_dyn.model.tasks`) as
the task. A U-P-S leg has exactly six degrees of freedom, so
there is no idle spin (unlike an S-P-S leg, whose spin about its own axis nothing
drives).

Geometry: base points in ``pairs`` pairs at angles ``360 k / pairs +- base_half_angle``
on ``base_radius``; platform points in pairs at ``360 (k + 1/2) / pairs +-
platform_half_angle`` on ``platform_radius``; each leg joins a base point to the
nearest platform point of the *neighbouring* pair (the classical zig-zag), so each
platform pair is held by legs from two different base pairs.

All quantities are SI: lengths [m], masses [kg], inertia [kg*m^2], forces [N].
The cylinder and the piston are uniform solid cylinders along their z axis; the
platform a uniform disc.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .spatial import (dump_yaml, urdf_cylinder_visual, urdf_header, urdf_inertial, urdf_joint,
                      urdf_link, write_robot_folder)

GENERATOR = "parallel_dyn.model.generators.stewart"


@dataclass(frozen=True)
class StewartParameters:
    """Geometry and inertia of the n-UPS Gough-Stewart platform.

    Attributes:
        pairs: number of leg pairs (3: the 6-leg hexapod; 4: eight legs, redundant).
        base_radius, platform_radius: radius of the base / platform joint circles [m].
        base_half_angle, platform_half_angle: half the angular gap within a pair [rad].
        home_height: height of the platform centre above the base at home [m].
        cylinder_length, piston_length: [m]; leg_radius: [m] (inertia and visuals).
        cylinder_mass, piston_mass, platform_mass: [kg].
        platform_thickness: [m] (visual only).
        effort: actuator force limit [N] (URDF effort and robot.yaml limit).
        stroke: (min, max) leg length of the actuators [m] (URDF position limits).
        gravity: [m/s^2].
    """

    pairs: int = 3
    base_radius: float = 0.25
    platform_radius: float = 0.12
    base_half_angle: float = math.radians(12.0)
    platform_half_angle: float = math.radians(15.0)
    home_height: float = 0.3
    cylinder_length: float = 0.2
    piston_length: float = 0.2
    leg_radius: float = 0.015
    cylinder_mass: float = 0.4
    piston_mass: float = 0.2
    platform_mass: float = 1.5
    platform_thickness: float = 0.01
    effort: float = 1000.0
    stroke: tuple[float, float] = (0.2, 0.6)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)

    @property
    def legs(self) -> int:
        """Number of legs (2 * pairs)."""
        return 2 * self.pairs

    @property
    def home(self) -> tuple[float, ...]:
        """Platform pose of the working mode: (x, y, z [m], rx, ry, rz [rad])."""
        return (0.0, 0.0, self.home_height, 0.0, 0.0, 0.0)


def base_points(p: StewartParameters) -> np.ndarray:
    """Base joint centres a_i in the base frame [m], shape (n, 3)."""
    out = []
    for k in range(p.pairs):
        c = 2.0 * math.pi * k / p.pairs
        for s in (-1.0, 1.0):
            a = c + s * p.base_half_angle
            out.append((p.base_radius * math.cos(a), p.base_radius * math.sin(a), 0.0))
    return np.array(out)


def platform_points(p: StewartParameters) -> np.ndarray:
    """Platform joint centres b_i in the platform frame [m], shape (n, 3), in leg order.

    Leg 2k (base angle ``c_k - base_half_angle``) goes to the pair centred half a
    sector before, leg 2k + 1 to the pair half a sector after.
    """
    out = []
    half = math.pi / p.pairs
    for k in range(p.pairs):
        c = 2.0 * math.pi * k / p.pairs
        for s in (-1.0, 1.0):
            a = c + s * (half - p.platform_half_angle)
            out.append((p.platform_radius * math.cos(a), p.platform_radius * math.sin(a), 0.0))
    return np.array(out)


def rpy_matrix(rpy) -> np.ndarray:
    """The rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` of (roll, pitch, yaw) [rad], shape (3, 3)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def leg_vectors(p: StewartParameters, pose) -> np.ndarray:
    """Vectors from each base joint to its platform joint, world axes [m], shape (n, 3).

    Args:
        pose: (x, y, z [m], rx, ry, rz [rad]), the rotation as roll, pitch, yaw (the
            task coordinates: ``R = Rz(rz) Ry(ry) Rx(rx)``).
    """
    pose = np.asarray(pose, float)
    R = rpy_matrix(pose[3:])
    return pose[:3] + platform_points(p) @ R.T - base_points(p)


def leg_lengths(p: StewartParameters, pose) -> np.ndarray:
    """Closed-form inverse kinematics: ``L_i = |x + R b_i - a_i|`` [m], shape (n,)."""
    return np.linalg.norm(leg_vectors(p, pose), axis=1)


def home_frames(p: StewartParameters) -> np.ndarray:
    """Orientation of each universal joint's frame (z along the leg at home), (n, 3, 3)."""
    out = []
    for d in leg_vectors(p, p.home):
        z = d / np.linalg.norm(d)
        x = np.cross([0.0, 0.0, 1.0], z)
        x /= np.linalg.norm(x)
        out.append(np.column_stack([x, np.cross(z, x), z]))
    return np.array(out)


def rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw of a rotation, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` [rad]."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    return (math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0]))


def _quaternion_xyzw(R: np.ndarray) -> list[float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix, w >= 0."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2.0, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2.0, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2.0, R[1, 0] - R[0, 1])
    return [x, y, z, w]


def stewart_configuration(p: StewartParameters, pose) -> dict:
    """Every joint value of the assembled platform at ``pose`` (see :func:`leg_vectors`).

    Returns:
        {joint: value}: ``U{i}a``, ``U{i}b`` [rad], ``P{i}`` the leg length [m],
        ``platform_joint`` as [x, y, z, qx, qy, qz, qw].
    """
    pose = np.asarray(pose, float)
    cfg: dict = {}
    for i, (d, R0) in enumerate(zip(leg_vectors(p, pose), home_frames(p)), start=1):
        L = float(np.linalg.norm(d))
        u = R0.T @ d / L  # leg direction in the universal joint's frame
        # u = Rx(a) Ry(b) e_z = (sin b, -sin a cos b, cos a cos b)
        cfg[f"U{i}a"] = math.atan2(-u[1], u[2])
        cfg[f"U{i}b"] = math.asin(max(-1.0, min(1.0, u[0])))
        cfg[f"P{i}"] = L
    cfg["platform_joint"] = [float(c) for c in pose[:3]] + _quaternion_xyzw(rpy_matrix(pose[3:]))
    return cfg


def _prismatic(name: str, parent: str, child: str, p: StewartParameters) -> str:
    lo, hi = p.stroke
    return (f'  <joint name="{name}" type="prismatic">\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    <origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{lo!r}" upper="{hi!r}" effort="{float(p.effort)!r}" '
            f'velocity="1000"/>\n  </joint>\n')


def stewart_urdf(p: StewartParameters) -> str:
    """URDF text of the n-UPS platform's open tree (see the module docstring)."""
    n = p.legs
    out = urdf_header(f"{n}ups", f"{n}-UPS Gough-Stewart platform, spherical joints as cuts")
    rl, lc, lp = p.leg_radius, p.cylinder_length, p.piston_length

    def rod_inertia(m, length):
        side = m * (3 * rl**2 + length**2) / 12
        return (side, side, m * rl**2 / 2)

    colors = ("0.85 0.25 0.2 1", "0.2 0.55 0.85 1", "0.25 0.7 0.3 1", "0.8 0.6 0.1 1")
    for i, (a, R0) in enumerate(zip(base_points(p), home_frames(p)), start=1):
        c = colors[((i - 1) // 2) % len(colors)]
        out += urdf_link(f"cross{i}")
        out += urdf_link(f"cylinder{i}",
                         urdf_inertial(p.cylinder_mass, (0, 0, lc / 2), rod_inertia(p.cylinder_mass, lc)),
                         urdf_cylinder_visual(f"cylinder{i}", lc, rl * 1.4, (0, 0, lc / 2), (0, 0, 0), c))
        out += urdf_link(f"piston{i}",
                         urdf_inertial(p.piston_mass, (0, 0, -lp / 2), rod_inertia(p.piston_mass, lp)),
                         urdf_cylinder_visual(f"piston{i}", lp, rl, (0, 0, -lp / 2), (0, 0, 0),
                                              "0.7 0.7 0.7 1"))
        out += urdf_joint(f"U{i}a", "revolute", "base", f"cross{i}", xyz=tuple(a), rpy=rpy(R0),
                          axis=(1, 0, 0), limit=math.pi / 2)
        out += urdf_joint(f"U{i}b", "revolute", f"cross{i}", f"cylinder{i}", axis=(0, 1, 0),
                          limit=math.pi / 2)
        out += _prismatic(f"P{i}", f"cylinder{i}", f"piston{i}", p)
        # the far ends of the cylinder and the piston (frames only: drawn by the viewer)
        out += urdf_link(f"cylinder{i}_end") + urdf_link(f"piston{i}_end")
        out += urdf_joint(f"cylinder{i}_end_fixed", "fixed", f"cylinder{i}", f"cylinder{i}_end",
                          xyz=(0, 0, lc))
        out += urdf_joint(f"piston{i}_end_fixed", "fixed", f"piston{i}", f"piston{i}_end",
                          xyz=(0, 0, -lp))
    r, m = p.platform_radius, p.platform_mass
    out += urdf_link("platform",
                     urdf_inertial(m, (0, 0, 0), (m * r**2 / 4, m * r**2 / 4, m * r**2 / 2)),
                     urdf_cylinder_visual("platform", p.platform_thickness, r * 1.1, (0, 0, 0),
                                          (0, 0, 0), "0.3 0.3 0.3 1"))
    out += urdf_joint("platform_joint", "floating", "base", "platform")
    for i, b in enumerate(platform_points(p), start=1):
        out += urdf_link(f"S{i}")
        out += urdf_joint(f"S{i}_fixed", "fixed", "platform", f"S{i}", xyz=tuple(b))
    return out + "</robot>\n"


def stewart_yaml(p: StewartParameters) -> dict:
    """robot.yaml content (as a dict) of the n-UPS platform."""
    n = p.legs
    cfg = stewart_configuration(p, p.home)
    cfg = {k: (round(v, 12) + 0.0 if isinstance(v, float) else [round(c, 12) + 0.0 for c in v])
           for k, v in cfg.items()}
    legs = [f"P{i}" for i in range(1, n + 1)]
    actuation = {"non_redundant": legs}
    if n > 6:
        # six of the legs; with eight, without P4 and P7 (the second leg of pair 2, the
        # first of pair 4): the best conditioned six at home of the built-in geometry
        # (the first six are singular there, by symmetry)
        drop = ("P4", "P7") if n == 8 else ()
        six = [j for j in legs if j not in drop][:6]
        actuation = {"redundant": legs, "non_redundant": six}
    kind = "hexapod" if n == 6 else f"{n} legs: actuation redundancy"
    return {
        "schema": 1,
        "name": f"{n}ups",
        "description": f"{n}-UPS Gough-Stewart platform ({kind}); prismatic actuators, "
                       "universal joints at the base, spherical joints at the platform",
        "source": f"{GENERATOR}.stewart",
        "license": "BSD-3-Clause",
        "urdf": "robot.urdf",
        "gravity": list(p.gravity),
        "loops": [{"name": f"S{i}", "frame_a": f"piston{i}", "frame_b": f"S{i}", "type": "point"}
                  for i in range(1, n + 1)],
        "actuation": actuation,
        "passive_joints": [f"U{i}a" for i in range(1, n + 1)],
        "end_effector": {"frame": "platform", "coordinates": ["x", "y", "z", "rx", "ry", "rz"]},
        "working_modes": {"home": {"configuration": cfg, "task": list(p.home)}},
        "limits": {j: {"effort": p.effort} for j in legs},
    }


def write_stewart(folder: str | Path, p: StewartParameters | None = None) -> Path:
    """Write robot.urdf and robot.yaml of an n-UPS Gough-Stewart platform into ``folder``."""
    p = StewartParameters() if p is None else p
    return write_robot_folder(folder, stewart_urdf(p), dump_yaml(stewart_yaml(p), GENERATOR))


#: The built-in variants: robots/<name> -> parameters.
BUILTIN_STEWART = {
    "6ups": StewartParameters(),
    "8ups": StewartParameters(pairs=4),
}
