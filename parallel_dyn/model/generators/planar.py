"""Parametric generators of the built-in planar mechanisms (URDF + robot.yaml).

The files in ``robots/3rrr`` and ``robots/5bar`` are written by these functions
(``python -m parallel_dyn generate ...``); a test checks that the committed files
are exactly what the generators write, so a variant is one call away::

    from parallel_dyn.model.generators.planar import PlanarRRRParameters, write_planar_rrr
    write_planar_rrr("my3rrr", PlanarRRRParameters(l1=0.3))

All quantities are SI: lengths [m], section [m^2], density [kg/m^3], mass [kg].
Links are uniform bars along their local x axis with centroidal inertia
m*l^2/12 about the joint axis z (the paper's model).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..analytic import rr_chain_point, wrap_angle
from ...fileio import atomic_write_text
from .spatial import _f, urdf_cylinder_visual, urdf_inertial, urdf_link
from .spatial import dump_yaml as spatial_dump_yaml
from ...resources import check_model_size
from ...validation import InvalidArgumentError, as_array, check_number

#: The paper's base pivots A1, A2, A3 [m].
PAPER_PIVOTS: tuple[tuple[float, float], ...] = ((0.0, 0.289), (0.25, -0.144), (-0.25, -0.144))


@dataclass(frozen=True)
class PlanarRRRParameters:
    """Parameters of the planar 3-RRR (or n-RRR) with a point end effector.

    Attributes:
        pivots: base pivot A_i of each chain [m], shape (n_chains, 2).
        l1: proximal (driving) link length [m]; l2: distal link length [m].
        section: bar cross-section [m^2]; density: [kg/m^3].
        m3: end-effector point mass [kg]; ``None`` means one link's mass (docs/paper-study.md).
        working_mode: sign of the arccos term of eq (5) per chain (+1 or -1).
        gravity: world gravity [m/s^2]; the paper's plane is horizontal.
    """

    pivots: tuple[tuple[float, float], ...] = PAPER_PIVOTS
    l1: float = 0.244
    l2: float = 0.244
    section: float = 40e-6
    density: float = 2700.0
    m3: float | None = None
    working_mode: tuple[int, ...] = (1, 1, 1)
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _check_parameters(self, "m3", min_chains=2)

    def link_mass(self, length: float) -> float:
        """Mass of a bar of the given length [kg]."""
        return self.density * self.section * length

    @property
    def end_effector_mass(self) -> float:
        """m3 [kg]: the given value, or one proximal link's mass."""
        return self.link_mass(self.l1) if self.m3 is None else self.m3


@dataclass(frozen=True)
class FiveBarParameters:
    """Parameters of the planar 5-bar (two RR chains meeting at the end effector).

    Attributes:
        pivots: A1, A2 [m]; l1, l2: proximal and distal lengths [m];
        section, density: bar properties; m_ee: point mass at the end effector [kg];
        working_mode: elbow sign of each chain (+1 or -1).
    """

    pivots: tuple[tuple[float, float], ...] = ((-0.1, 0.0), (0.1, 0.0))
    l1: float = 0.2
    l2: float = 0.25
    section: float = 40e-6
    density: float = 2700.0
    m_ee: float = 0.02
    working_mode: tuple[int, ...] = (1, -1)  # elbows out
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _check_parameters(self, "m_ee", min_chains=2, max_chains=2)


def _check_parameters(p, mass_field: str, *, min_chains: int, max_chains: int | None = None):
    """Validate generator parameters before anything is computed or written (issue 9).

    Raises:
        InvalidArgumentError: a value that is not finite, not positive where it must
        be, beyond its plausible magnitude (validation.BOUNDS), or a pivot count or
        working mode of the wrong length.
        ResourceLimitError: more chains than the model-size limits allow (a 3-RRR with
        500 pivots would need about 200 GB in Pinocchio's data).
    """
    try:
        pivots = [tuple(pt) for pt in p.pivots]
    except TypeError:
        raise InvalidArgumentError(f"pivots must be a sequence of [x, y] pairs [m], got "
                                   f"{p.pivots!r}") from None
    n = len(pivots)
    if n < min_chains or (max_chains is not None and n > max_chains):
        need = f"exactly {max_chains}" if max_chains == min_chains else f"at least {min_chains}"
        raise InvalidArgumentError(f"pivots: {need} [x, y] pairs are needed, got {n}")
    check_model_size(joints=2 * n + 2, frames=6 * n + 8,
                     what=f"a planar mechanism with {n} chains")
    for k, pt in enumerate(pivots):
        as_array(f"pivots[{k}]", pt, (2,), "length")
    for name in ("l1", "l2"):
        check_number(name, getattr(p, name), "length", positive=True)
    check_number("section", p.section, "section", positive=True)
    check_number("density", p.density, "density", positive=True)
    if getattr(p, mass_field) is not None:
        check_number(mass_field, getattr(p, mass_field), "mass", positive=True)
    check_number("link mass density*section*max(l1, l2)",
                 p.density * p.section * max(p.l1, p.l2), "mass", positive=True)
    as_array("gravity", p.gravity, (3,), "gravity")
    if len(p.working_mode) != n or any(s not in (1, -1) for s in p.working_mode):
        raise InvalidArgumentError(f"working_mode must give +1 or -1 for each of the {n} "
                                   f"chains, got {p.working_mode!r}")


def _bar_link(name: str, length: float, mass: float, section: float, rgba: str) -> str:
    izz = mass * length**2 / 12.0
    ixx = mass * section / 6.0  # square section: m*(a^2+a^2)/12 with a^2 = section
    iyy = izz + ixx / 2.0
    radius = max(math.sqrt(section), 0.004)
    return urdf_link(name, urdf_inertial(mass, (length / 2, 0.0, 0.0), (ixx, iyy, izz)),
                     urdf_cylinder_visual(name, length, radius, (length / 2, 0.0, 0.0),
                                          (0.0, math.pi / 2, 0.0), rgba))


def _point_mass_link(name: str, mass: float, radius: float, rgba: str) -> str:
    # A point mass: the sphere inertia below only gives simulators a positive
    # definite inertia; the body never rotates in these mechanisms.
    i = 0.4 * mass * radius**2
    visual = (f"    <visual>\n      <geometry><sphere radius=\"{_f(radius)}\"/></geometry>\n"
              f"      <material name=\"{name}_color\"><color rgba=\"{rgba}\"/></material>\n"
              f"    </visual>\n")
    return urdf_link(name, urdf_inertial(mass, (0.0, 0.0, 0.0), (i, i, i)), visual)


def _joint(name: str, jtype: str, parent: str, child: str, xyz=(0.0, 0.0, 0.0),
           axis=(0.0, 0.0, 1.0)) -> str:
    xyz_s = " ".join(_f(c) for c in xyz)
    out = f'  <joint name="{name}" type="{jtype}">\n'
    out += f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    out += f'    <origin xyz="{xyz_s}" rpy="0 0 0"/>\n'
    if jtype != "fixed":
        out += f'    <axis xyz="{" ".join(_f(c) for c in axis)}"/>\n'
        lim = "3.0" if jtype == "prismatic" else "1000"
        out += f'    <limit lower="-{lim}" upper="{lim}" effort="1000" velocity="1000"/>\n'
    out += "  </joint>\n"
    return out


_CHAIN_COLORS = ("0.85 0.25 0.2 1", "0.2 0.55 0.85 1", "0.25 0.7 0.3 1", "0.8 0.6 0.1 1")


def _rr_chain(i: int, pivot, l1: float, l2: float, m1: float, m2: float, section: float) -> str:
    c = _CHAIN_COLORS[(i - 1) % len(_CHAIN_COLORS)]
    out = _bar_link(f"proximal{i}", l1, m1, section, c)
    out += _bar_link(f"distal{i}", l2, m2, section, c)
    out += urdf_link(f"tip{i}")
    out += _joint(f"A{i}", "revolute", "base", f"proximal{i}", (pivot[0], pivot[1], 0.0))
    out += _joint(f"B{i}", "revolute", f"proximal{i}", f"distal{i}", (l1, 0.0, 0.0))
    out += _joint(f"tip{i}_fixed", "fixed", f"distal{i}", f"tip{i}", (l2, 0.0, 0.0))
    return out


def _header(name: str, doc: str) -> str:
    return (f'<?xml version="1.0"?>\n<!-- Generated by parallel_dyn.model.generators.planar: {doc} -->\n'
            f'<robot name="{name}">\n  <link name="base"/>\n')


def planar_rrr_urdf(p: PlanarRRRParameters) -> str:
    """URDF text of the planar n-RRR open tree.

    The tree: each chain ``base -A_i-> proximal_i -B_i-> distal_i -fixed-> tip_i``;
    the end effector ``P`` is a point mass on two prismatic joints ``Px``, ``Py``
    (it translates without rotating); each tip is bound to P by a planar point
    closure (in robot.yaml).
    """
    out = _header("planar_rrr", "planar n-RRR with a point end effector")
    for i, pivot in enumerate(p.pivots, start=1):
        out += _rr_chain(i, pivot, p.l1, p.l2, p.link_mass(p.l1), p.link_mass(p.l2), p.section)
    out += urdf_link("slider_x")
    out += _point_mass_link("P", p.end_effector_mass, 0.01, "0.3 0.3 0.3 1")
    out += _joint("Px", "prismatic", "base", "slider_x", axis=(1.0, 0.0, 0.0))
    out += _joint("Py", "prismatic", "slider_x", "P", axis=(0.0, 1.0, 0.0))
    return out + "</robot>\n"


def planar_rrr_yaml(p: PlanarRRRParameters) -> dict:
    """robot.yaml content (as a dict) of the planar n-RRR."""
    n = len(p.pivots)
    mode = {}
    chains = []
    for i, pivot in enumerate(p.pivots, start=1):
        sign = p.working_mode[i - 1]
        alpha, beta = rr_chain_point(pivot, p.l1, p.l2, (0.0, 0.0), sign)
        mode[f"A{i}"] = round(alpha, 10)
        mode[f"B{i}"] = round(wrap_angle(beta - alpha), 10)
        chains.append({"proximal": f"A{i}", "distal": f"B{i}", "pivot": list(pivot),
                       "l1": p.l1, "l2": p.l2, "sign": sign})
    mode["Px"] = 0.0
    mode["Py"] = 0.0
    all_act = [f"A{i}" for i in range(1, n + 1)]
    return {
        "schema": 1,
        "name": "3rrr" if n == 3 else f"{n}rrr",
        "description": f"Planar {n}-RRR with a translating point end effector "
                       "(Yang, Liu, Chai: Newton-Euler 3-RRR paper)",
        "source": "parallel_dyn.model.generators.planar.planar_rrr",
        "license": "BSD-3-Clause",
        "urdf": "robot.urdf",
        "gravity": list(p.gravity),
        "loops": [{"name": f"C{i}", "frame_a": f"tip{i}", "frame_b": "P",
                   "type": "planar_point", "normal": [0, 0, 1]} for i in range(1, n + 1)],
        "actuation": {"redundant": all_act, "non_redundant": all_act[:2]},
        "passive_joints": [f"B{i}" for i in range(1, n + 1)],
        "end_effector": {"frame": "P", "coordinates": ["x", "y"]},
        "working_modes": {"paper": {"configuration": mode, "task": [0.0, 0.0]}},
        "analytic_ik": {"type": "planar_rr_chains", "point_joints": ["Px", "Py"],
                        "chains": chains},
    }


def five_bar_urdf(p: FiveBarParameters) -> str:
    """URDF text of the planar 5-bar open tree.

    Chains ``base -A_i-> proximal_i -B_i-> distal_i -fixed-> tip_i``; a point
    mass ``ee`` is fixed at tip1; tip1 and tip2 are bound by a planar point closure.
    """
    out = _header("five_bar", "planar 5-bar")
    m1, m2 = p.density * p.section * p.l1, p.density * p.section * p.l2
    for i, pivot in enumerate(p.pivots, start=1):
        out += _rr_chain(i, pivot, p.l1, p.l2, m1, m2, p.section)
    out += _point_mass_link("ee", p.m_ee, 0.008, "0.3 0.3 0.3 1")
    out += _joint("ee_fixed", "fixed", "tip1", "ee")
    return out + "</robot>\n"


def five_bar_yaml(p: FiveBarParameters, home: tuple[float, float] = (0.0, 0.3)) -> dict:
    """robot.yaml content (as a dict) of the planar 5-bar, assembled near ``home`` [m]."""
    mode = {}
    chains = []
    for i, pivot in enumerate(p.pivots, start=1):
        sign = p.working_mode[i - 1]
        alpha, beta = rr_chain_point(pivot, p.l1, p.l2, home, sign)
        mode[f"A{i}"] = round(alpha, 10)
        mode[f"B{i}"] = round(wrap_angle(beta - alpha), 10)
        chains.append({"proximal": f"A{i}", "distal": f"B{i}", "pivot": list(pivot),
                       "l1": p.l1, "l2": p.l2, "sign": sign})
    return {
        "schema": 1,
        "name": "5bar",
        "description": "Planar 5-bar: two RR chains meeting at the end effector",
        "source": "parallel_dyn.model.generators.planar.five_bar",
        "license": "BSD-3-Clause",
        "urdf": "robot.urdf",
        "gravity": list(p.gravity),
        "loops": [{"name": "C", "frame_a": "tip1", "frame_b": "tip2",
                   "type": "planar_point", "normal": [0, 0, 1]}],
        "actuation": {"non_redundant": ["A1", "A2"]},
        "passive_joints": ["B1", "B2"],
        "end_effector": {"frame": "ee", "coordinates": ["x", "y"]},
        "working_modes": {"default": {"configuration": mode, "task": list(home)}},
        "analytic_ik": {"type": "planar_rr_chains", "point_joints": [], "chains": chains},
    }


def _write(folder: str | Path, urdf: str, spec: dict) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / "robot.urdf", urdf)
    atomic_write_text(folder / "robot.yaml", dump_yaml(spec))
    return folder


def dump_yaml(spec: dict) -> str:
    """YAML text of a robot.yaml dict, with a generated-file header (no -0.0 in it)."""
    return spatial_dump_yaml(spec, "parallel_dyn.model.generators.planar")


def write_planar_rrr(folder: str | Path, p: PlanarRRRParameters | None = None) -> Path:
    """Write robot.urdf and robot.yaml of a planar n-RRR (default: the paper's) into ``folder``."""
    p = PlanarRRRParameters() if p is None else p
    return _write(folder, planar_rrr_urdf(p), planar_rrr_yaml(p))


def write_five_bar(folder: str | Path, p: FiveBarParameters | None = None) -> Path:
    """Write robot.urdf and robot.yaml of a planar 5-bar (default parameters) into ``folder``."""
    p = FiveBarParameters() if p is None else p
    return _write(folder, five_bar_urdf(p), five_bar_yaml(p))
