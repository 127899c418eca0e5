"""Parametric generator of the linear delta (three vertical prismatic actuators).

``robots/linear_delta`` is written by :func:`write_linear_delta`; a test checks that
the committed files are exactly what this module writes::

    from parallel_dyn.model.generators.linear_delta import LinearDeltaParameters, write_linear_delta
    write_linear_delta("mydelta", LinearDeltaParameters(rod_length=0.35))

The mechanism (the "linear" or "Kossel" delta): three vertical guides at angles
0, 120 and 240 degrees on a circle of radius ``tower_radius``; on guide i a carriage
slides on the actuated prismatic joint ``A{i}`` (coordinate: the carriage height h_i
[m] above the base plane). From each carriage a parallelogram of two rods of length
``rod_length``, ``width`` apart, holds the moving platform, which therefore only
translates (task x, y, z).

The parallelograms are modelled as in the rotary delta
(:mod:`parallel_dyn.model.generators.spatial`): each rod hangs from its carriage by a
universal joint (``U{i}{j}a`` about the carriage's tangential axis, then ``U{i}{j}b``
about the rod's own x axis) and meets the free-floating platform at a spherical joint,
the cut: a ``point`` closure (3 rows) between the rod tip and the platform's attachment
``P{i}{j}``. The universal joint removes the idle spin of each rod about its own axis.
Rows 6 x 3 = 18; tree velocities 3 carriages + 6 rods x 2 + platform 6 = 21; mobility 3.

Closed-form inverse kinematics (:func:`carriage_heights`): the horizontal distance
between carriage i's rod joints and the platform's is ``rho_i = |(R - r) e_i - (x, y)|``
(e_i the leg's radial direction; the ``+- width/2`` tangential offsets cancel), so
``h_i = z + sqrt(l^2 - rho_i^2)`` (carriages above the platform).

All quantities are SI: lengths [m], masses [kg], forces [N].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .spatial import (DELTA_LEG_ANGLES, delta_platform_urdf, delta_rods_urdf, dump_yaml,
                      urdf_cylinder_visual, urdf_header, urdf_inertial, urdf_joint, urdf_link,
                      write_robot_folder)

GENERATOR = "parallel_dyn.model.generators.linear_delta"


@dataclass(frozen=True)
class LinearDeltaParameters:
    """Geometry and inertia of the linear delta.

    Attributes:
        tower_radius: distance from the base's vertical axis to each guide [m].
        platform_radius: distance from the platform centre to each parallelogram's
            lower bar [m].
        tower_height: height of the drawn guides [m] (visual only).
        rod_length: parallelogram rod length [m]; width: distance between the two
            rods of a parallelogram [m].
        carriage_mass, rod_mass, platform_mass: [kg]; rod_radius: [m] (inertia only).
        home: platform position of the working mode [m], shape (3,).
        effort: actuator force limit [N].
        gravity: [m/s^2]; the guides are vertical, gravity points down (-z).
    """

    tower_radius: float = 0.2
    platform_radius: float = 0.04
    tower_height: float = 0.6
    rod_length: float = 0.3
    width: float = 0.05
    carriage_mass: float = 0.3
    rod_mass: float = 0.03
    platform_mass: float = 0.1
    rod_radius: float = 0.004
    home: tuple[float, float, float] = (0.0, 0.0, 0.1)
    effort: float = 100.0
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def carriage_heights(p: LinearDeltaParameters, point) -> np.ndarray:
    """Closed-form inverse kinematics: carriage heights h_i [m], shape (3,).

    Args:
        point: platform position (x, y, z) [m].
    Raises:
        ValueError: the point is out of reach of a leg.
    """
    x, y, z = (float(c) for c in point)
    out = np.zeros(3)
    for i, phi in enumerate(DELTA_LEG_ANGLES):
        dx = (p.tower_radius - p.platform_radius) * math.cos(phi) - x
        dy = (p.tower_radius - p.platform_radius) * math.sin(phi) - y
        h = p.rod_length**2 - dx * dx - dy * dy
        if h < 0.0:
            raise ValueError(f"point {tuple(point)} is out of reach of leg {i + 1}")
        out[i] = z + math.sqrt(h)
    return out


def linear_delta_configuration(p: LinearDeltaParameters, point) -> dict:
    """Every joint value of the assembled linear delta with the platform at ``point`` [m].

    Returns:
        {joint name: value} ([m] for A_i, [rad] for the universal joints, the platform
        joint as [x, y, z, qx, qy, qz, qw]).
    """
    h = carriage_heights(p, point)
    cfg: dict = {}
    for i, phi in enumerate(DELTA_LEG_ANGLES, start=1):
        Rz = _rot_z(phi)
        cfg[f"A{i}"] = float(h[i - 1])
        for j, side in ((1, 1.0), (2, -1.0)):
            top = Rz @ np.array([p.tower_radius, side * p.width / 2, 0.0]) + (0, 0, h[i - 1])
            bottom = np.asarray(point, float) + Rz @ np.array([p.platform_radius,
                                                                side * p.width / 2, 0.0])
            d = Rz.T @ (bottom - top) / p.rod_length  # rod direction in carriage axes
            # d = Ry(a) Rx(b) (0, 0, -1) = (-sin a cos b, sin b, -cos a cos b)
            cfg[f"U{i}{j}a"] = math.atan2(-d[0], -d[2])
            cfg[f"U{i}{j}b"] = math.asin(max(-1.0, min(1.0, d[1])))
    cfg["platform_joint"] = [float(c) for c in point] + [0.0, 0.0, 0.0, 1.0]
    return cfg


def linear_delta_urdf(p: LinearDeltaParameters) -> str:
    """URDF text of the linear delta's open tree (see the module docstring)."""
    colors = ("0.85 0.25 0.2 1", "0.2 0.55 0.85 1", "0.25 0.7 0.3 1")
    out = urdf_header("linear_delta", "linear delta, vertical prismatic actuators, "
                                      "parallelograms as U-S rods")
    l, mc = p.rod_length, p.carriage_mass
    bc = 0.03  # carriage: the inertia of a cube of this side [m], drawn as a cylinder
    car_i = (mc * bc**2 / 6,) * 3
    for i, phi in enumerate(DELTA_LEG_ANGLES, start=1):
        c = colors[i - 1]
        # the vertical guide, fixed to the base (visual only)
        out += urdf_link(f"tower{i}", visual=urdf_cylinder_visual(
            f"tower{i}", p.tower_height, 0.008, (-0.02, 0, p.tower_height / 2), (0, 0, 0),
            "0.5 0.5 0.5 1"))
        out += urdf_joint(f"tower{i}_fixed", "fixed", "base", f"tower{i}",
                          xyz=(p.tower_radius * math.cos(phi), p.tower_radius * math.sin(phi), 0),
                          rpy=(0, 0, phi))
        out += urdf_link(f"carriage{i}", urdf_inertial(mc, (0, 0, 0), car_i),
                         urdf_cylinder_visual(f"carriage{i}", bc, bc / 2, (0, 0, 0), (0, 0, 0), c))
        out += urdf_joint(f"A{i}", "prismatic", "base", f"carriage{i}",
                          xyz=(p.tower_radius * math.cos(phi), p.tower_radius * math.sin(phi), 0),
                          rpy=(0, 0, phi), axis=(0, 0, 1), limit=2.0, effort=p.effort)
        out += delta_rods_urdf(i, f"carriage{i}", 0.0, l=l, width=p.width,
                               rod_radius=p.rod_radius, rod_mass=p.rod_mass, rgba=c)
    return out + delta_platform_urdf(p.platform_radius, p.width, p.platform_mass) + "</robot>\n"


def linear_delta_yaml(p: LinearDeltaParameters) -> dict:
    """robot.yaml content (as a dict) of the linear delta."""
    cfg = linear_delta_configuration(p, p.home)
    cfg = {k: (round(v, 12) + 0.0 if isinstance(v, float) else [round(c, 12) + 0.0 for c in v])
           for k, v in cfg.items()}
    return {
        "schema": 1,
        "name": "linear_delta",
        "description": "Linear delta: three vertical prismatic actuators, parallelograms "
                       "modelled as universal-spherical rods, translating platform",
        "source": f"{GENERATOR}.linear_delta",
        "license": "BSD-3-Clause",
        "urdf": "robot.urdf",
        "gravity": list(p.gravity),
        "loops": [{"name": f"S{i}{j}", "frame_a": f"rod{i}{j}_tip", "frame_b": f"P{i}{j}",
                   "type": "point"} for i in (1, 2, 3) for j in (1, 2)],
        "actuation": {"non_redundant": ["A1", "A2", "A3"]},
        "passive_joints": [f"U{i}{j}{s}" for i in (1, 2, 3) for j in (1, 2) for s in "ab"],
        "end_effector": {"frame": "platform", "coordinates": ["x", "y", "z"]},
        "working_modes": {"home": {"configuration": cfg, "task": list(p.home)}},
        "limits": {f"A{i}": {"effort": p.effort} for i in (1, 2, 3)},
    }


def write_linear_delta(folder: str | Path, p: LinearDeltaParameters | None = None) -> Path:
    """Write robot.urdf and robot.yaml of a linear delta into ``folder``."""
    p = LinearDeltaParameters() if p is None else p
    return write_robot_folder(folder, linear_delta_urdf(p),
                              dump_yaml(linear_delta_yaml(p), GENERATOR))
