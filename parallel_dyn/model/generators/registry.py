"""The parametric robot families: one table, one entry per family.

The same names serve ``parallel-dyn generate KIND``, a bench suite's ``generator:``
robots (:mod:`parallel_dyn.studies.bench.robots`) and a design study's ``family:``
(:mod:`parallel_dyn.studies.design.families`, which adds the design variables and
modes of a family where it knows better than the defaults).

To add a family: write its module in this package (a frozen parameters dataclass whose
defaults assemble, ``write_<name>(folder, params) -> Path`` and, for design studies'
speed, ``<name>_urdf(params) -> str`` and ``<name>_yaml(params) -> dict``) and add its
entry below.

``aliases`` are the older spellings a suite manifest may still use (bench suites
spelled ``planar_rrr``, ``five_bar`` and ``platform_rrr`` before there was one table):
they are accepted everywhere and name the same family.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ...errors import UnknownNameError
from . import linear_delta, planar, platform, prr, spatial, stewart


@dataclass(frozen=True)
class Generator:
    """A parametric robot family.

    Attributes:
        name: its name (``generate``, suites, studies); description: one line;
        parameters: the frozen parameters dataclass (its defaults are the reference robot);
        writer(folder, params) -> Path: writes robot.urdf + robot.yaml into ``folder``;
        urdf(params) -> str and spec(params) -> dict: the same files in memory (optional);
        aliases: other accepted spellings of the name.
    """

    name: str
    description: str
    parameters: type
    writer: Callable
    urdf: Callable | None = None
    spec: Callable | None = None
    aliases: tuple[str, ...] = ()


#: Every family by name, in the order ``generate --help`` lists them.
GENERATORS: dict[str, Generator] = {}


def register_generator(generator: Generator) -> Generator:
    """Add (or replace) a family in the table; returns it."""
    GENERATORS[generator.name] = generator
    return generator


def canonical_name(name) -> str | None:
    """The family's name for a name or an alias; None when neither."""
    if isinstance(name, str):
        if name in GENERATORS:
            return name
        for g in GENERATORS.values():
            if name in g.aliases:
                return g.name
    return None


def get_generator(name) -> Generator:
    """The family of a name or alias.

    Raises:
        UnknownNameError: neither (the valid names are listed).
    """
    canonical = canonical_name(name)
    if canonical is None:
        raise UnknownNameError("robot family", str(name), GENERATORS,
                               where="parallel_dyn.model.generators.registry")
    return GENERATORS[canonical]


for _g in (
    Generator("3rrr", "planar n-RRR with a translating point end effector (the paper's)",
              planar.PlanarRRRParameters, planar.write_planar_rrr, planar.planar_rrr_urdf,
              planar.planar_rrr_yaml, aliases=("planar_rrr",)),
    Generator("5bar", "planar 5-bar (two RR chains meeting at the end effector)",
              planar.FiveBarParameters, planar.write_five_bar, planar.five_bar_urdf,
              planar.five_bar_yaml, aliases=("five_bar",)),
    Generator("3rrr_platform", "planar n-RRR with a rigid moving platform (x, y, rz)",
              platform.PlatformRRRParameters, platform.write_platform_rrr,
              platform.platform_rrr_urdf, platform.platform_rrr_yaml, aliases=("platform_rrr",)),
    Generator("delta", "spatial delta robot (Clavel), parallelograms as U-S rods",
              spatial.DeltaParameters, spatial.write_delta, spatial.delta_urdf, spatial.delta_yaml),
    Generator("stewart", "n-UPS Gough-Stewart platform (6 legs, or more: actuation redundancy)",
              stewart.StewartParameters, stewart.write_stewart, stewart.stewart_urdf,
              stewart.stewart_yaml),
    Generator("3prr", "planar 3-PRR (prismatic actuators on the base, a rigid platform)",
              prr.PRRParameters, prr.write_prr, prr.prr_urdf, prr.prr_yaml),
    Generator("linear_delta", "linear delta (three vertical prismatic actuators, U-S rods)",
              linear_delta.LinearDeltaParameters, linear_delta.write_linear_delta,
              linear_delta.linear_delta_urdf, linear_delta.linear_delta_yaml),
):
    register_generator(_g)
del _g
