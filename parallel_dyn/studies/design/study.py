"""A validated design study: plain, picklable, hashable data (see :mod:`.manifest`).

:class:`Study` is what the manifest reader returns and what every task carries to the
workers; its :meth:`Study.fingerprint` (SHA-256 of everything that decides the
results) identifies a study folder's results when a study is resumed.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from ...errors import ParallelDynError
from .families import Family, get_family
from .objectives import Constraint, Objective


class StudyError(ParallelDynError):
    """A design study manifest is invalid.

    Attributes:
        source: the file (or 'study'); problems: every problem found, one line each.
    """

    def __init__(self, source: str, problems):
        self.source = source
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid design study {source}:\n{lines}")


@dataclass(frozen=True)
class Bound:
    """A varied parameter: name, lower and upper bound [SI]."""

    name: str
    low: float
    high: float


@dataclass(frozen=True)
class Trajectory:
    """The required motion: the reference spiral, a CSV (its arrays loaded), or a
    task-space builder of :mod:`parallel_dyn.trajectories.registry`.

    Attributes:
        kind: 'spiral', 'csv' or 'builder'; samples, duration [s], end [m]: the spiral's;
        path: the CSV file; table: its columns (t, x..., vx..., ax...), shape (n, 1+3*nt);
        spec: the builder's canonical text (``circle:radius=0.01``).
        The spiral starts at the working mode's task point (the other task
        coordinates stay there); a CSV is taken as written; a builder builds for each
        design (its robot and working mode), as ``inverse-dynamics --trajectory`` does.
    """

    kind: str
    samples: int = 1000
    duration: float = 0.5
    end: tuple[float, float] = (-14.42e-3, 36.15e-3)
    path: str | None = None
    table: np.ndarray | None = field(default=None, compare=False)
    spec: str | None = None


@dataclass(frozen=True)
class Region:
    """A task-space region to cover: a grid on two task coordinates.

    Attributes:
        axes: the two coordinates; ranges: ((min, max), (min, max)) [m or rad];
        resolution: grid points per axis; fixed: values of other coordinates.
    """

    axes: tuple[str, str]
    ranges: tuple[tuple[float, float], tuple[float, float]]
    resolution: int = 11
    fixed: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class Search:
    """How designs are chosen: method 'grid' (levels per variable), 'random' (samples),
    or 'nsga2' (population, generations); seed; batch: designs per task (None: auto)."""

    method: str = "nsga2"
    seed: int = 0
    samples: int = 100
    levels: tuple[tuple[str, int], ...] = ()
    population: int = 20
    generations: int = 10
    batch: int | None = None


@dataclass(frozen=True)
class ReportOptions:
    """best: how many chosen designs; modes: distribution modes compared (None: all the
    family's); workspace_resolution: grid points per axis of the workspace maps."""

    best: int = 3
    modes: tuple[str, ...] | None = None
    workspace_resolution: int = 41
    workspace: bool = True


@dataclass(frozen=True)
class Study:
    """A validated design study (see the module docstring). Picklable, hashable data."""

    name: str
    family: str
    vary: tuple[Bound, ...]
    fixed: tuple[tuple[str, object], ...]
    start: tuple[tuple[str, float], ...]
    trajectory: Trajectory | None
    region: Region | None
    working_mode: str | None
    distribution: str
    objectives: tuple[Objective, ...]
    constraints: tuple[Constraint, ...]
    search: Search
    report: ReportOptions = ReportOptions()
    description: str = ""
    source: str = "study"

    @property
    def variables(self) -> tuple[str, ...]:
        """Names of the varied parameters, in order."""
        return tuple(b.name for b in self.vary)

    def family_entry(self) -> Family:
        return get_family(self.family)

    def base_parameters(self):
        """The family's defaults with the fixed parameters applied."""
        fam = self.family_entry()
        return fam.apply(fam.default(), dict(self.fixed))

    def start_values(self) -> dict:
        """Values of the varied parameters at the starting design."""
        fam, base = self.family_entry(), self.base_parameters()
        given = dict(self.start)
        return {b.name: float(given.get(b.name, fam.variables[b.name].get(base)))
                for b in self.vary}

    def to_dict(self) -> dict:
        """The normalised study as JSON-ready data (CSV tables as their hash)."""
        d = asdict(self)
        if self.trajectory is not None and self.trajectory.table is not None:
            d["trajectory"]["table"] = hashlib.sha256(
                np.ascontiguousarray(self.trajectory.table).tobytes()).hexdigest()
        return json.loads(json.dumps(d, default=_jsonable))

    @cached_property
    def _fingerprint(self) -> str:
        d = self.to_dict()
        for k in ("name", "description", "source", "report"):
            d.pop(k, None)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()

    def fingerprint(self) -> str:
        """SHA-256 of what decides the results (everything but name, text and report)."""
        return self._fingerprint


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x))


# -- reading ---------------------------------------------------------------------------
