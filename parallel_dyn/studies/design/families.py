"""Robot families of design studies: the generator table plus what a study asks.

A *family* is a parametric generator of the one table
:mod:`parallel_dyn.model.generators.registry` (its name, aliases, frozen parameters
dataclass, writer of robot folders and in-memory URDF / robot.yaml functions), and what
a study may ask of it: design variables, objectives, distribution modes.

Every family of that table is a design family: :func:`get_family` derives one with
the defaults (every float field a positive variable, the other fields fixed-only, the
non-redundant modes) for a generator that registers nothing here. A family that knows
better (length units, derived variables such as ``pivot_radius``, redundant modes)
registers its :class:`Family` with :func:`register_family` and :func:`from_generator`,
which copies the generator's entry::

    register_family(from_generator("3rrr", variables=..., modes=..., fixed_only=...))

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
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

from ...dynamics.objectives import OBJECTIVE_TYPES
from ...errors import UnknownNameError
from ...model.generators import planar, platform, spatial
from ...model.generators.registry import GENERATORS, Generator, canonical_name, get_generator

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


#: The families registered with their design knowledge (the others of the generator
#: table are derived when asked, :func:`get_family`).
FAMILIES: dict[str, Family] = {}


def register_family(family: Family) -> Family:
    """Add (or replace) a family in the registry; returns it."""
    FAMILIES[family.name] = family
    return family


def from_generator(name: str, **design) -> Family:
    """A :class:`Family` of the generator table's entry ``name`` (its description,
    parameters, writer, in-memory URDF and robot.yaml), with the design fields given
    (default: :func:`field_variables` of the parameters, every other field fixed-only)."""
    g = get_generator(name)
    if "variables" not in design:
        design["variables"] = field_variables(g.parameters)
    if "fixed_only" not in design:
        design["fixed_only"] = tuple(f.name for f in dataclasses.fields(g.parameters)
                                     if f.name not in design["variables"])
    return Family(name=g.name, description=g.description, parameters=g.parameters,
                  writer=g.writer, urdf=g.urdf, spec=g.spec, **design)


@functools.lru_cache(maxsize=64)
def _derived(generator: Generator) -> Family:
    return from_generator(generator.name)


def family_names() -> tuple[str, ...]:
    """Every family a study may name (registered here, or in the generator table)."""
    return tuple(sorted(set(FAMILIES) | set(GENERATORS)))


def find_family(name) -> Family | None:
    """The family of a name or a generator alias; None when there is none."""
    if isinstance(name, str) and name in FAMILIES:
        return FAMILIES[name]
    canonical = canonical_name(name)
    if canonical is None:
        return None
    return FAMILIES.get(canonical) or _derived(GENERATORS[canonical])


def get_family(name: str) -> Family:
    """The family of that name (or a generator alias); raises with the valid names."""
    fam = find_family(name)
    if fam is None:
        raise UnknownNameError("robot family", str(name), family_names(),
                               where="the design-study registry (parallel_dyn.studies.design.families)")
    return fam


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
    ones that need no redundancy (``non-redundant``) without."""
    return tuple(name for name, o in OBJECTIVE_TYPES.items()
                 if redundant or not o.needs_redundancy)


def _redundant_if_more_chains(p) -> tuple[str, ...]:
    return distribution_modes(redundant=len(p.pivots) > 3)


def _every_mode(p) -> tuple[str, ...]:
    return distribution_modes(redundant=True)


def _non_redundant(p) -> tuple[str, ...]:
    return distribution_modes(redundant=False)


def _end_effector_mass(p) -> float:
    return p.end_effector_mass


register_family(from_generator(
    "3rrr",
    variables={**field_variables(planar.PlanarRRRParameters, lengths=("l1", "l2"),
                                 units=_BAR_UNITS, docs=_BAR_DOCS),
               "m3": Variable("m3", "kg", "positive", _BAR_DOCS["m3"],
                              get=_end_effector_mass, set=partial(_set_field, name="m3")),
               "pivot_radius": PIVOT_RADIUS},
    modes=_every_mode, fixed_only=("pivots", "working_mode", "gravity")))

register_family(from_generator(
    "5bar",
    variables={**field_variables(planar.FiveBarParameters, lengths=("l1", "l2"),
                                 units=_BAR_UNITS, docs=_BAR_DOCS),
               "pivot_spacing": PIVOT_SPACING},
    fixed_only=("pivots", "working_mode", "gravity")))

register_family(from_generator(
    "3rrr_platform",
    variables={**field_variables(platform.PlatformRRRParameters,
                                 lengths=("l1", "l2", "platform_radius"),
                                 units=_BAR_UNITS, docs=_BAR_DOCS),
               "pivot_radius": PIVOT_RADIUS},
    modes=_redundant_if_more_chains, fixed_only=("pivots", "working_mode", "home", "gravity")))

register_family(from_generator(
    "delta",
    variables=field_variables(
        spatial.DeltaParameters,
        lengths=("base_radius", "platform_radius", "arm_length", "rod_length", "width",
                 "arm_radius", "rod_radius"),
        units={"arm_mass": "kg", "rod_mass": "kg", "platform_mass": "kg", "effort": "N*m"},
        docs={"effort": "actuator torque limit written in robot.yaml"}),
    fixed_only=("home", "gravity")))
