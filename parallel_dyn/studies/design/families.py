"""Robot families of design studies: a registry of parametric generators.

A *family* is a parametric generator of :mod:`parallel_dyn.model.generators`: a frozen
parameters dataclass, a writer of robot folders, and what a study may ask of it::

    FAMILIES["3rrr"] = Family(name="3rrr", parameters=PlanarRRRParameters,
                              writer=write_planar_rrr, urdf=planar_rrr_urdf,
                              spec=planar_rrr_yaml, variables=..., objectives=..., modes=...)

A newcomer registers one with :func:`register_family` (one call, in the module that
defines the generator or in a plug-in); nothing else here needs to change.

*Design variables* are the scalars a study may vary: by default every float field of
the parameters dataclass (:func:`field_variables`), plus derived ones such as
``pivot_radius`` (the base scaled homothetically). Tuple-valued fields (pivots,
working mode signs, gravity, home pose) may only be fixed. Every value is SI.

When a family gives ``urdf`` and ``spec`` (URDF text and robot.yaml dict of a
parameters instance), a worker builds each design in memory (no files, a fraction of a
millisecond); a family with only a ``writer`` is written to a per-process temporary
folder and loaded from there (see :mod:`.evaluate`).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

from ...errors import UnknownNameError
from ...model.generators import planar, platform, spatial

#: Objectives every built-in family can compute (see :mod:`.objectives`).
ALL_OBJECTIVES = ("peak_torque", "rms_torque", "peak_passive_force", "peak_power", "energy",
                  "conditioning", "moving_mass", "cycle_time")


@dataclass(frozen=True)
class Variable:
    """One scalar design variable of a family.

    Attributes:
        name: the name a study uses; unit: SI unit text ('m', 'kg', ...);
        kind: 'length' or 'positive' (both must be > 0), or 'real' (any finite value);
        doc: one line; get(params) -> float: its value in a parameters instance;
        set(params, value) -> params: a copy with the new value.
    """

    name: str
    unit: str
    kind: str
    doc: str
    get: Callable
    set: Callable


@dataclass(frozen=True)
class Family:
    """A parametric robot family.

    Attributes:
        name: registry name; description: one line;
        parameters: the frozen parameters dataclass (its defaults are the start design);
        writer(folder, params) -> Path: writes robot.urdf + robot.yaml;
        urdf(params) -> str and spec(params) -> dict: the same files in memory (optional);
        variables: {name: Variable} the scalars a study may vary or fix;
        fixed_only: names of dataclass fields that may be fixed but not varied;
        objectives: names of the objectives it can compute;
        modes(params) -> tuple: the distribution modes it supports for these parameters.
    """

    name: str
    description: str
    parameters: type
    writer: Callable
    variables: dict
    objectives: tuple[str, ...] = ALL_OBJECTIVES
    modes: Callable | None = None
    urdf: Callable | None = None
    spec: Callable | None = None
    fixed_only: tuple[str, ...] = ()

    def supported_modes(self, params) -> tuple[str, ...]:
        """Distribution modes for these parameters (non-redundant only when not given)."""
        return tuple(self.modes(params)) if self.modes is not None else _non_redundant(params)

    def default(self):
        """The parameters dataclass with its defaults (the family's reference design)."""
        return self.parameters()

    def apply(self, base, values: dict):
        """A parameters instance: ``base`` with the named design variables set.

        Derived variables (e.g. ``pivot_radius``) are applied after the plain fields,
        so they act on the fixed values.
        """
        plain = {k: v for k, v in values.items() if k in _field_names(self.parameters)}
        p = replace(base, **plain) if plain else base
        for k, v in values.items():
            if k not in plain:
                p = self.variables[k].set(p, float(v))
        return p


FAMILIES: dict[str, Family] = {}


def register_family(family: Family) -> Family:
    """Add (or replace) a family in the registry; returns it."""
    FAMILIES[family.name] = family
    return family


def get_family(name: str) -> Family:
    """The registered family of that name; raises with the valid names."""
    if name not in FAMILIES:
        raise UnknownNameError("robot family", name, FAMILIES,
                               where="the design-study registry (parallel_dyn.studies.design.families)")
    return FAMILIES[name]


def _field_names(cls) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def _get_field(p, name: str):
    return getattr(p, name)


def _set_field(p, value: float, name: str):
    return replace(p, **{name: value})


def field_variables(cls, *, lengths=(), units: dict | None = None, docs: dict | None = None) -> dict:
    """Design variables for every float field of a parameters dataclass.

    Args:
        lengths: names of the fields that are lengths [m] (must be > 0); every other
            float field is 'positive' unless its unit is given as '' in ``units``.
        units, docs: per field, the unit text and a one-line description.
    """
    units, docs = dict(units or {}), dict(docs or {})
    out = {}
    defaults = cls()
    for f in dataclasses.fields(cls):
        val = getattr(defaults, f.name)
        if not (isinstance(val, float) or (val is None and "float" in str(f.type))):
            continue
        kind = "length" if f.name in lengths else "positive"
        out[f.name] = Variable(
            f.name, units.get(f.name, "m" if kind == "length" else ""), kind,
            docs.get(f.name, f.name.replace("_", " ")),
            get=partial(_get_field, name=f.name), set=partial(_set_field, name=f.name))
    return out


def _pivot_radius(p) -> float:
    return max(math.hypot(x, y) for x, y in p.pivots)


def _scale_pivots(p, r: float):
    s = r / _pivot_radius(p)
    return replace(p, pivots=tuple((x * s, y * s) for x, y in p.pivots))


PIVOT_RADIUS = Variable(
    "pivot_radius", "m", "length",
    "largest distance of a base pivot from the origin; the base scales homothetically",
    get=_pivot_radius, set=_scale_pivots)


def _pivot_spacing(p) -> float:
    (x1, y1), (x2, y2) = p.pivots
    return math.hypot(x2 - x1, y2 - y1)


def _set_spacing(p, d: float):
    (x1, y1), (x2, y2) = p.pivots
    cx, cy, s = (x1 + x2) / 2, (y1 + y2) / 2, d / _pivot_spacing(p)
    return replace(p, pivots=((cx + (x1 - cx) * s, cy + (y1 - cy) * s),
                              (cx + (x2 - cx) * s, cy + (y2 - cy) * s)))


PIVOT_SPACING = Variable("pivot_spacing", "m", "length",
                         "distance between the two base pivots (about their midpoint)",
                         get=_pivot_spacing, set=_set_spacing)

_BAR_UNITS = {"section": "m^2", "density": "kg/m^3", "m3": "kg", "m_ee": "kg",
              "platform_mass": "kg"}
_BAR_DOCS = {"l1": "proximal (driving) link length", "l2": "distal link length",
             "section": "bar cross-section", "density": "bar density",
             "m3": "end-effector point mass (default: one proximal link's mass)",
             "m_ee": "end-effector point mass", "platform_radius": "platform attachment radius",
             "platform_mass": "platform mass"}


def distribution_modes(*, redundant: bool) -> tuple[str, ...]:
    """The registered distribution objectives a robot can use, read when asked (so an
    objective registered later is included): every one with redundant actuation, the
    square-set ones (``non-redundant``) without."""
    from ...dynamics.objectives import OBJECTIVE_TYPES
    return tuple(name for name, o in OBJECTIVE_TYPES.items() if redundant or o.square_only)


def _redundant_if_more_chains(p) -> tuple[str, ...]:
    return distribution_modes(redundant=len(p.pivots) > 3)


def _every_mode(p) -> tuple[str, ...]:
    return distribution_modes(redundant=True)


def _non_redundant(p) -> tuple[str, ...]:
    return distribution_modes(redundant=False)


def _end_effector_mass(p) -> float:
    return p.end_effector_mass


register_family(Family(
    name="3rrr", description="planar n-RRR with a translating point end effector (the paper's)",
    parameters=planar.PlanarRRRParameters, writer=planar.write_planar_rrr,
    urdf=planar.planar_rrr_urdf, spec=planar.planar_rrr_yaml,
    variables={**field_variables(planar.PlanarRRRParameters, lengths=("l1", "l2"),
                                 units=_BAR_UNITS, docs=_BAR_DOCS),
               "m3": Variable("m3", "kg", "positive", _BAR_DOCS["m3"],
                              get=_end_effector_mass, set=partial(_set_field, name="m3")),
               "pivot_radius": PIVOT_RADIUS},
    modes=_every_mode, fixed_only=("pivots", "working_mode", "gravity")))

register_family(Family(
    name="5bar", description="planar 5-bar (two RR chains meeting at the end effector)",
    parameters=planar.FiveBarParameters, writer=planar.write_five_bar,
    urdf=planar.five_bar_urdf, spec=planar.five_bar_yaml,
    variables={**field_variables(planar.FiveBarParameters, lengths=("l1", "l2"),
                                 units=_BAR_UNITS, docs=_BAR_DOCS),
               "pivot_spacing": PIVOT_SPACING},
    fixed_only=("pivots", "working_mode", "gravity")))

register_family(Family(
    name="3rrr_platform", description="planar n-RRR with a rigid moving platform (x, y, rz)",
    parameters=platform.PlatformRRRParameters, writer=platform.write_platform_rrr,
    urdf=platform.platform_rrr_urdf, spec=platform.platform_rrr_yaml,
    variables={**field_variables(platform.PlatformRRRParameters,
                                 lengths=("l1", "l2", "platform_radius"),
                                 units=_BAR_UNITS, docs=_BAR_DOCS),
               "pivot_radius": PIVOT_RADIUS},
    modes=_redundant_if_more_chains, fixed_only=("pivots", "working_mode", "home", "gravity")))

register_family(Family(
    name="delta", description="spatial delta robot (Clavel), parallelograms as U-S rods",
    parameters=spatial.DeltaParameters, writer=spatial.write_delta,
    urdf=spatial.delta_urdf, spec=spatial.delta_yaml,
    variables=field_variables(
        spatial.DeltaParameters,
        lengths=("base_radius", "platform_radius", "arm_length", "rod_length", "width",
                 "arm_radius", "rod_radius"),
        units={"arm_mass": "kg", "rod_mass": "kg", "platform_mass": "kg", "effort": "N*m"},
        docs={"effort": "actuator torque limit written in robot.yaml"}),
    fixed_only=("home", "gravity")))
