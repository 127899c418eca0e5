"""Parametric generator of the planar n-RRR with a moving platform (x, y, rz).

``robots/3rrr_platform`` (three chains) and ``robots/4rrr_platform`` (four chains,
actuation redundancy) are written by :func:`write_platform_rrr`; a test checks
that the committed files are exactly what this module writes.

The mechanism: chain i is ``base -A_i-> proximal_i -B_i-> distal_i -fixed-> tip_i``
(actuated ``A_i`` at the base pivot, passive ``B_i`` at the elbow); the rigid
platform moves in the plane on the tree joints ``Px``, ``Py`` (prismatic) and
``Pr`` (revolute about z); the passive revolute ``C_i`` where distal link i meets
the platform is the cut: a ``planar_point`` closure (2 rows) between ``tip_i`` and
the platform's attachment point ``C_i`` (rotation about z stays free, which is the
revolute joint). Rows 2n; tree velocities 2n + 3; mobility 3.

All quantities are SI: lengths [m], section [m^2], density [kg/m^3], mass [kg].
Links are uniform bars along their x axis (centroidal inertia m*l^2/12 about z),
the platform a uniform disc of the attachment radius.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..analytic import rr_chain_point, wrap_angle
from .spatial import (dump_yaml, urdf_cylinder_visual, urdf_header, urdf_inertial,
                                 urdf_joint, urdf_link, write_robot_folder)

#: Base pivots of the 3-chain version: the paper's A1, A2, A3 [m].
PIVOTS_3: tuple[tuple[float, float], ...] = ((0.0, 0.289), (0.25, -0.144), (-0.25, -0.144))
#: Base pivots of the 4-chain version: a square of half-diagonal 0.289 m [m].
PIVOTS_4: tuple[tuple[float, float], ...] = tuple(
    (round(0.289 * math.cos(a), 10), round(0.289 * math.sin(a), 10))
    for a in (math.pi / 4, 3 * math.pi / 4, 5 * math.pi / 4, 7 * math.pi / 4))


@dataclass(frozen=True)
class PlatformRRRParameters:
    """Parameters of the planar n-RRR with a rigid moving platform.

    Attributes:
        pivots: base pivot A_i of each chain [m], shape (n, 2).
        platform_radius: distance from the platform centre to each attachment C_i [m];
            C_i lies in the direction of pivot A_i (a platform similar to the base).
        l1: proximal (driving) link length [m]; l2: distal link length [m].
        section: bar cross-section [m^2]; density: [kg/m^3].
        platform_mass: [kg].
        working_mode: elbow branch of each chain (+1 or -1; same meaning as the
            3-RRR generator's sign of eq (5)).
        home: platform pose (x [m], y [m], rz [rad]) of the working mode.
        gravity: [m/s^2] (horizontal plane by default).
    """

    pivots: tuple[tuple[float, float], ...] = PIVOTS_3
    platform_radius: float = 0.05
    l1: float = 0.2
    l2: float = 0.2
    section: float = 40e-6
    density: float = 2700.0
    platform_mass: float = 0.05
    working_mode: tuple[int, ...] | None = None
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def signs(self) -> tuple[int, ...]:
        """Elbow branch per chain (default +1 for every chain)."""
        return self.working_mode or tuple(1 for _ in self.pivots)

    def attachment(self, i: int) -> tuple[float, float]:
        """Attachment point C_i in platform coordinates [m]."""
        ax, ay = self.pivots[i]
        a = math.atan2(ay, ax)
        return (self.platform_radius * math.cos(a), self.platform_radius * math.sin(a))


def platform_configuration(p: PlatformRRRParameters, pose) -> dict:
    """Joint values {name: value} [rad, m] of the assembled mechanism at pose (x, y, rz)."""
    x, y, phi = (float(c) for c in pose)
    cfg = {}
    for i, pivot in enumerate(p.pivots):
        cx, cy = p.attachment(i)
        point = (x + math.cos(phi) * cx - math.sin(phi) * cy,
                 y + math.sin(phi) * cx + math.cos(phi) * cy)
        alpha, beta = rr_chain_point(pivot, p.l1, p.l2, point, p.signs[i])
        cfg[f"A{i + 1}"] = alpha
        cfg[f"B{i + 1}"] = wrap_angle(beta - alpha)
    cfg.update({"Px": x, "Py": y, "Pr": phi})
    return cfg


def platform_rrr_urdf(p: PlatformRRRParameters) -> str:
    """URDF text of the planar n-RRR with a platform (see the module docstring)."""
    colors = ("0.85 0.25 0.2 1", "0.2 0.55 0.85 1", "0.25 0.7 0.3 1", "0.8 0.6 0.1 1")
    n = len(p.pivots)
    out = urdf_header(f"{n}rrr_platform", f"planar {n}-RRR with a moving platform")
    radius = max(math.sqrt(p.section), 0.004)
    for i, pivot in enumerate(p.pivots, start=1):
        c = colors[(i - 1) % len(colors)]
        for name, length in ((f"proximal{i}", p.l1), (f"distal{i}", p.l2)):
            m = p.density * p.section * length
            izz = m * length**2 / 12
            ixx = m * p.section / 6
            vis = urdf_cylinder_visual(name, length, radius, (length / 2, 0, 0),
                                       (0, math.pi / 2, 0), c)
            out += urdf_link(name, urdf_inertial(m, (length / 2, 0, 0), (ixx, izz + ixx / 2, izz)),
                             vis)
        out += urdf_link(f"tip{i}")
        out += urdf_joint(f"A{i}", "revolute", "base", f"proximal{i}", xyz=(pivot[0], pivot[1], 0))
        out += urdf_joint(f"B{i}", "revolute", f"proximal{i}", f"distal{i}", xyz=(p.l1, 0, 0))
        out += urdf_joint(f"tip{i}_fixed", "fixed", f"distal{i}", f"tip{i}", xyz=(p.l2, 0, 0))
    out += urdf_link("slider_x")
    out += urdf_link("slider_y")
    r = p.platform_radius
    plat = urdf_inertial(p.platform_mass, (0, 0, 0), (p.platform_mass * r**2 / 4,
                                                      p.platform_mass * r**2 / 4,
                                                      p.platform_mass * r**2 / 2))
    out += urdf_link("platform", plat,
                     urdf_cylinder_visual("platform", 0.004, r, (0, 0, 0), (0, 0, 0), "0.3 0.3 0.3 1"))
    out += urdf_joint("Px", "prismatic", "base", "slider_x", axis=(1, 0, 0), limit=3.0)
    out += urdf_joint("Py", "prismatic", "slider_x", "slider_y", axis=(0, 1, 0), limit=3.0)
    out += urdf_joint("Pr", "revolute", "slider_y", "platform", axis=(0, 0, 1))
    for i in range(n):
        cx, cy = p.attachment(i)
        out += urdf_link(f"C{i + 1}")
        out += urdf_joint(f"C{i + 1}_fixed", "fixed", "platform", f"C{i + 1}", xyz=(cx, cy, 0))
    return out + "</robot>\n"


def platform_rrr_yaml(p: PlatformRRRParameters) -> dict:
    """robot.yaml content (as a dict) of the planar n-RRR with a platform."""
    n = len(p.pivots)
    cfg = {k: round(v, 10) for k, v in platform_configuration(p, p.home).items()}
    all_act = [f"A{i}" for i in range(1, n + 1)]
    actuation = {"non_redundant": all_act[:3]}
    if n > 3:
        actuation = {"redundant": all_act, "non_redundant": all_act[:3]}
    return {
        "schema": 1,
        "name": f"{n}rrr_platform",
        "description": f"Planar {n}-RRR with a rigid moving platform (x, y and rotation)",
        "source": "parallel_dyn.model.generators.platform.platform_rrr",
        "license": "BSD-3-Clause",
        "urdf": "robot.urdf",
        "gravity": list(p.gravity),
        "loops": [{"name": f"C{i}", "frame_a": f"tip{i}", "frame_b": f"C{i}",
                   "type": "planar_point", "normal": [0, 0, 1]} for i in range(1, n + 1)],
        "actuation": actuation,
        "passive_joints": [f"B{i}" for i in range(1, n + 1)],
        "end_effector": {"frame": "platform", "coordinates": ["x", "y", "rz"]},
        "working_modes": {"default": {"configuration": cfg, "task": list(p.home)}},
    }


def write_platform_rrr(folder: str | Path, p: PlatformRRRParameters | None = None) -> Path:
    """Write robot.urdf and robot.yaml of a planar n-RRR with a platform into ``folder``."""
    p = PlatformRRRParameters() if p is None else p
    return write_robot_folder(folder, platform_rrr_urdf(p),
                              dump_yaml(platform_rrr_yaml(p), "parallel_dyn.model.generators.platform"))


#: The built-in variants: robots/<name> -> parameters.
BUILTIN_PLATFORMS = {
    "3rrr_platform": PlatformRRRParameters(),
    "4rrr_platform": PlatformRRRParameters(pivots=PIVOTS_4),
}
