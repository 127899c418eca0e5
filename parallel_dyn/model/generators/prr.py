"""Parametric generator of the planar 3-PRR (prismatic actuators on the base).

``robots/3prr`` is written by :func:`write_prr`; a test checks that the committed
files are exactly what this module writes::

    from parallel_dyn.model.generators.prr import PRRParameters, write_prr
    write_prr("my3prr", PRRParameters(rod_length=0.32))

The mechanism: three straight guides on the base, tangent to a circle of radius
``guide_distance``, at angles ``theta_i = 90 + 120 (i - 1)`` degrees (so they form an
equilateral triangle, the first guide at the top). Guide i passes through
``s_i = guide_distance (cos theta_i, sin theta_i)`` with direction
``u_i = (-sin theta_i, cos theta_i)``. Chain i is
``base -P_i-> slider_i -R_i-> rod_i -fixed-> tip_i``: the actuated prismatic ``P_i``
(coordinate rho_i [m], the slider's position along u_i from s_i), the passive
revolute ``R_i`` on the slider, a rod of length ``rod_length``. The platform moves in
the plane on ``Px``, ``Py`` (prismatic) and ``Pr`` (revolute about z); its
attachment ``C_i`` at ``platform_radius`` in the direction theta_i is the cut: a
``planar_point`` closure (2 rows) between ``tip_i`` and ``C_i`` (the rotation about z
is free: the platform's revolute). Rows 6; tree velocities 9; mobility 3; task
``x, y, rz``.

Closed-form inverse kinematics (:func:`slider_positions`): with ``C_i`` the
attachment point of the platform pose and ``d = C_i - s_i``,
``rho_i = u_i . d + sigma_i sqrt(l^2 - (n_i . d)^2)``, n_i the guide's normal; the
branch sigma_i = +1 puts the slider ahead of the attachment along u_i.

All quantities are SI: lengths [m], masses [kg], forces [N]. The rods are uniform
bars along their x axis; the sliders small uniform cylinders; the platform a disc.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analytic import wrap_angle
from .spatial import (dump_yaml, urdf_cylinder_visual, urdf_header, urdf_inertial, urdf_joint,
                      urdf_link, write_robot_folder)

GENERATOR = "parallel_dyn.model.generators.prr"


@dataclass(frozen=True)
class PRRParameters:
    """Parameters of the planar 3-PRR.

    Attributes:
        guide_distance: distance from the base centre to each guide line [m].
        platform_radius: distance from the platform centre to each attachment C_i [m].
        rod_length: [m]; rod_mass: [kg]; slider_mass: [kg]; platform_mass: [kg].
        guide_length: length of the drawn guides [m] (visual only).
        working_mode: branch sigma_i of each chain (+1 or -1).
        home: platform pose (x [m], y [m], rz [rad]) of the working mode.
        effort: actuator force limit [N].
        gravity: [m/s^2] (a horizontal plane by default, like the other planar robots).
    """

    guide_distance: float = 0.3
    platform_radius: float = 0.08
    rod_length: float = 0.3
    rod_mass: float = 0.08
    slider_mass: float = 0.3
    platform_mass: float = 0.2
    guide_length: float = 0.6
    working_mode: tuple[int, int, int] = (1, 1, 1)
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)
    effort: float = 200.0
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def guide_angle(self, i: int) -> float:
        """theta_i of chain i (0-based) [rad]: the guide's outward normal direction."""
        return math.pi / 2 + 2.0 * math.pi * i / 3.0

    def guide(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s_i, u_i, n_i) of chain i: guide origin [m], direction and outward normal."""
        th = self.guide_angle(i)
        n = np.array([math.cos(th), math.sin(th)])
        return self.guide_distance * n, np.array([-n[1], n[0]]), n

    def attachment(self, i: int) -> np.ndarray:
        """Attachment point C_i in platform coordinates [m], shape (2,)."""
        th = self.guide_angle(i)
        return self.platform_radius * np.array([math.cos(th), math.sin(th)])


def attachment_points(p: PRRParameters, pose) -> np.ndarray:
    """World attachment points C_i of the platform at pose (x, y, rz) [m], shape (3, 2)."""
    x, y, phi = (float(c) for c in pose)
    c, s = math.cos(phi), math.sin(phi)
    R = np.array([[c, -s], [s, c]])
    return np.array([(x, y) + R @ p.attachment(i) for i in range(3)])


def slider_positions(p: PRRParameters, pose) -> np.ndarray:
    """Closed-form inverse kinematics: rho_i of the three sliders [m], shape (3,).

    Raises:
        ValueError: the pose is out of reach of a chain.
    """
    out = np.zeros(3)
    for i, C in enumerate(attachment_points(p, pose)):
        s, u, n = p.guide(i)
        d = C - s
        h = p.rod_length**2 - float(n @ d) ** 2
        if h < 0.0:
            raise ValueError(f"pose {tuple(pose)} is out of reach of chain {i + 1}")
        out[i] = float(u @ d) + p.working_mode[i] * math.sqrt(h)
    return out


def prr_configuration(p: PRRParameters, pose) -> dict:
    """Joint values {name: value} [m, rad] of the assembled 3-PRR at pose (x, y, rz)."""
    rho = slider_positions(p, pose)
    cfg = {}
    for i, C in enumerate(attachment_points(p, pose)):
        s, u, _ = p.guide(i)
        d = C - (s + rho[i] * u)  # from the slider to the attachment
        cfg[f"P{i + 1}"] = float(rho[i])
        cfg[f"R{i + 1}"] = wrap_angle(math.atan2(d[1], d[0]) - math.atan2(u[1], u[0]))
    cfg.update({"Px": float(pose[0]), "Py": float(pose[1]), "Pr": float(pose[2])})
    return cfg


def prr_urdf(p: PRRParameters) -> str:
    """URDF text of the planar 3-PRR (see the module docstring)."""
    colors = ("0.85 0.25 0.2 1", "0.2 0.55 0.85 1", "0.25 0.7 0.3 1")
    out = urdf_header("3prr", "planar 3-PRR, prismatic actuators on the base")
    l, rr = p.rod_length, 0.006
    ms, rs, hs = p.slider_mass, 0.02, 0.02
    slider_i = (ms * (3 * rs**2 + hs**2) / 12, ms * (3 * rs**2 + hs**2) / 12, ms * rs**2 / 2)
    rod_i = (p.rod_mass * rr**2 / 2, p.rod_mass * l**2 / 12, p.rod_mass * l**2 / 12)
    for i in range(3):
        k, c = i + 1, colors[i]
        s, u, _ = p.guide(i)
        # the guide, a rail fixed to the base (visual only), centred on s_i
        out += urdf_link(f"guide{k}", visual=urdf_cylinder_visual(
            f"guide{k}", p.guide_length, 0.004, (0, 0, -0.012), (0, math.pi / 2, 0), "0.5 0.5 0.5 1"))
        out += urdf_joint(f"guide{k}_fixed", "fixed", "base", f"guide{k}", xyz=(s[0], s[1], 0),
                          rpy=(0, 0, math.atan2(u[1], u[0])))
        out += urdf_link(f"slider{k}", urdf_inertial(ms, (0, 0, 0), slider_i),
                         urdf_cylinder_visual(f"slider{k}", hs, rs, (0, 0, 0), (0, 0, 0), c))
        out += urdf_link(f"rod{k}", urdf_inertial(p.rod_mass, (l / 2, 0, 0), rod_i),
                         urdf_cylinder_visual(f"rod{k}", l, rr, (l / 2, 0, 0), (0, math.pi / 2, 0), c))
        out += urdf_link(f"tip{k}")
        out += urdf_joint(f"P{k}", "prismatic", "base", f"slider{k}", xyz=(s[0], s[1], 0),
                          rpy=(0, 0, math.atan2(u[1], u[0])), axis=(1, 0, 0), limit=1.0,
                          effort=p.effort)
        out += urdf_joint(f"R{k}", "revolute", f"slider{k}", f"rod{k}", axis=(0, 0, 1))
        out += urdf_joint(f"tip{k}_fixed", "fixed", f"rod{k}", f"tip{k}", xyz=(l, 0, 0))
    out += urdf_link("slider_x")
    out += urdf_link("slider_y")
    r, m = p.platform_radius, p.platform_mass
    out += urdf_link("platform", urdf_inertial(m, (0, 0, 0), (m * r**2 / 4, m * r**2 / 4, m * r**2 / 2)),
                     urdf_cylinder_visual("platform", 0.004, r, (0, 0, 0), (0, 0, 0), "0.3 0.3 0.3 1"))
    out += urdf_joint("Px", "prismatic", "base", "slider_x", axis=(1, 0, 0), limit=3.0)
    out += urdf_joint("Py", "prismatic", "slider_x", "slider_y", axis=(0, 1, 0), limit=3.0)
    out += urdf_joint("Pr", "revolute", "slider_y", "platform", axis=(0, 0, 1))
    for i in range(3):
        cx, cy = p.attachment(i)
        out += urdf_link(f"C{i + 1}")
        out += urdf_joint(f"C{i + 1}_fixed", "fixed", "platform", f"C{i + 1}", xyz=(cx, cy, 0))
    return out + "</robot>\n"


def prr_yaml(p: PRRParameters) -> dict:
    """robot.yaml content (as a dict) of the planar 3-PRR."""
    cfg = {k: round(v, 12) + 0.0 for k, v in prr_configuration(p, p.home).items()}
    return {
        "schema": 1,
        "name": "3prr",
        "description": "Planar 3-PRR: three prismatic actuators on the base, rods to a rigid "
                       "platform (x, y and rotation)",
        "source": f"{GENERATOR}.prr",
        "license": "BSD-3-Clause",
        "urdf": "robot.urdf",
        "gravity": list(p.gravity),
        "loops": [{"name": f"C{i}", "frame_a": f"tip{i}", "frame_b": f"C{i}",
                   "type": "planar_point", "normal": [0, 0, 1]} for i in (1, 2, 3)],
        "actuation": {"non_redundant": ["P1", "P2", "P3"]},
        "passive_joints": ["R1", "R2", "R3"],
        "end_effector": {"frame": "platform", "coordinates": ["x", "y", "rz"]},
        "working_modes": {"default": {"configuration": cfg, "task": list(p.home)}},
        "limits": {f"P{i}": {"effort": p.effort} for i in (1, 2, 3)},
    }


def write_prr(folder: str | Path, p: PRRParameters | None = None) -> Path:
    """Write robot.urdf and robot.yaml of a planar 3-PRR into ``folder``."""
    p = PRRParameters() if p is None else p
    return write_robot_folder(folder, prr_urdf(p), dump_yaml(prr_yaml(p), GENERATOR))
