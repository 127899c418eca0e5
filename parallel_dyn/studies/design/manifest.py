"""The study manifest (YAML): read, validate (every problem at once), normalise.

A study, schema 1 (SI units; see docs/design-studies.md)::

    schema: 1
    name: 3rrr_paper
    family: 3rrr                      # a registered family (families.FAMILIES)
    parameters:
      vary:                           # bounds: [min, max], {min:, max:} or {relative: r}
        pivot_radius: {relative: 0.3} #   (start value * (1 -+ r))
        l1: [0.1708, 0.3172]
      fixed: {section: 4.0e-5}        # any parameter, tuple-valued ones included
      start: {}                       # the starting design (default: family defaults)
    working_mode: paper               # default: the robot's first
    motion:
      trajectory: {type: spiral, samples: 1000}   # or {type: csv, path: file.csv}
      region: {x: [-0.03, 0.03], y: [-0.03, 0.03], resolution: 11}
    distribution: min-force           # mode of the torque objectives (default min-force)
    objectives: [peak_torque, {name: peak_passive_force}, {name: conditioning, over: region}]
    constraints: {reachable: true, type_II: {min: 0.2}, torque_limit: {effort: 0.5}}
    search: {method: nsga2, population: 24, generations: 10, seed: 1}   # grid, random
    report: {best: 3, workspace_resolution: 41}

:func:`load_study` raises :class:`StudyError` listing every problem found before any
design is evaluated: unknown keys, family, parameters, objectives or constraints; bounds
out of order; non-positive lengths; an objective the family or the motion cannot give;
a working mode or actuation set the family's robots do not have.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml

from ...dynamics.distribution import OBJECTIVES as DISTRIBUTIONS
from ...errors import ParallelDynError
from .families import FAMILIES, Family
from .objectives import CONSTRAINT_NAMES, OBJECTIVE_INFO, Constraint, Objective

SCHEMA_VERSION = 1
SEARCH_METHODS = ("grid", "random", "nsga2")
_TOP_KEYS = ("schema", "name", "description", "family", "parameters", "working_mode", "motion",
             "distribution", "objectives", "constraints", "search", "report")
#: Built-in example studies (package data), by name.
EXAMPLES_DIR = Path(__file__).resolve().parent / "examples"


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
    """The required motion: the reference spiral or a CSV (its arrays loaded).

    Attributes:
        kind: 'spiral' or 'csv'; samples, duration [s], end [m]: the spiral's;
        path: the CSV file; table: its columns (t, x..., vx..., ax...), shape (n, 1+3*nt).
        The spiral starts at the working mode's task point (the other task
        coordinates stay there); a CSV is taken as written.
    """

    kind: str
    samples: int = 1000
    duration: float = 0.5
    end: tuple[float, float] = (-14.42e-3, 36.15e-3)
    path: str | None = None
    table: np.ndarray | None = field(default=None, compare=False)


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
        return FAMILIES[self.family]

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
def _num(x) -> float | None:
    """A finite float from a number or a numeric string ('4e-5': YAML 1.1 reads it as text)."""
    if isinstance(x, bool):
        return None
    if isinstance(x, str):
        try:
            x = float(x)
        except ValueError:
            return None
    if isinstance(x, (int, float)) and math.isfinite(float(x)):
        return float(x)
    return None


def _int(x, name: str, problems: list, minimum: int = 1) -> int | None:
    if isinstance(x, bool) or not isinstance(x, int) or x < minimum:
        problems.append(f"{name} must be a whole number >= {minimum}, got {x!r}")
        return None
    return x


def _mapping(x, name: str, problems: list) -> dict:
    if x is None:
        return {}
    if not isinstance(x, dict):
        problems.append(f"'{name}' must be a mapping, got {type(x).__name__}")
        return {}
    return x


def _unknown(d: dict, valid, where: str, problems: list) -> None:
    bad = [k for k in d if k not in valid]
    if bad:
        problems.append(f"{where}: unknown key(s) {bad}; valid: {', '.join(valid)}")


def resolve_study_path(name_or_path: str | Path) -> Path:
    """A study file path, or the built-in example of that name; raises with the names."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    cand = EXAMPLES_DIR / f"{name_or_path}.yaml"
    if cand.is_file():
        return cand
    from ...errors import UnknownNameError
    raise UnknownNameError("design study", str(name_or_path), builtin_examples(),
                           where="the built-in examples (or give a path to a study YAML file)")


def builtin_examples() -> list[str]:
    """Names of the built-in example studies."""
    return sorted(p.stem for p in EXAMPLES_DIR.glob("*.yaml"))


def load_study(study, *, base_dir: str | Path | None = None) -> Study:
    """A validated :class:`Study` from a file path, a built-in example name, or a dict.

    Raises:
        StudyError: every problem of the manifest, at once.
    """
    if isinstance(study, Study):
        return study
    source = "study"
    if isinstance(study, (str, Path)):
        path = resolve_study_path(study)
        source = str(path)
        base_dir = path.parent if base_dir is None else base_dir
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise StudyError(source, [f"cannot read the study: {exc}"]) from None
        except yaml.YAMLError as exc:
            raise StudyError(source, [f"YAML syntax error: {exc}"]) from None
    else:
        data = study
    if not isinstance(data, dict):
        raise StudyError(source, ["expected a mapping at the top level"])
    return parse_study(data, source=source, base_dir=Path(base_dir or "."))


def parse_study(data: dict, *, source: str = "study", base_dir: Path = Path(".")) -> Study:
    """Validate a study dict (see the module docstring); StudyError lists every problem."""
    problems: list[str] = []
    _unknown(data, _TOP_KEYS, "study", problems)
    if data.get("schema", SCHEMA_VERSION) != SCHEMA_VERSION:
        problems.append(f"'schema' is {data.get('schema')!r}; this version reads schema "
                        f"{SCHEMA_VERSION}")
    name = str(data.get("name") or Path(source).stem or "study")
    fam_name = data.get("family")
    fam = FAMILIES.get(fam_name) if isinstance(fam_name, str) else None
    if fam is None:
        problems.append(f"unknown robot family {fam_name!r}; valid families: "
                        f"{', '.join(sorted(FAMILIES))}")
    params = _mapping(data.get("parameters"), "parameters", problems)
    _unknown(params, ("vary", "fixed", "start"), "parameters", problems)
    vary_d = _mapping(params.get("vary"), "parameters.vary", problems)
    fixed_d = _mapping(params.get("fixed"), "parameters.fixed", problems)
    start_d = _mapping(params.get("start"), "parameters.start", problems)
    fixed, base = _parse_fixed(fam, fixed_d, vary_d, problems)
    start = _parse_start(fam, start_d, vary_d, problems)
    vary = _parse_vary(fam, vary_d, base, dict(start), problems)
    if not vary:
        problems.append("parameters.vary must name at least one parameter to vary, with bounds")
    spec = _start_spec(fam, base, vary, dict(start), problems)
    coords = list(spec["end_effector"]["coordinates"]) if spec else []
    sets = list(spec["actuation"]) if spec else []
    wm = data.get("working_mode")
    if wm is not None and spec and wm not in spec.get("working_modes", {}):
        problems.append(f"unknown working mode {wm!r} of family '{fam_name}'; valid: "
                        f"{', '.join(spec.get('working_modes', {}))}")
    before = len(problems)
    motion = _mapping(data.get("motion"), "motion", problems)
    _unknown(motion, ("trajectory", "region"), "motion", problems)
    traj = _parse_trajectory(motion.get("trajectory"), coords, base_dir, problems)
    region = _parse_region(motion.get("region"), coords, problems)
    if traj is None and region is None and len(problems) == before:
        problems.append("motion must give a trajectory, a region, or both")
    modes = fam.supported_modes(base) if fam is not None and base is not None else DISTRIBUTIONS
    dist = data.get("distribution", "min-force")
    if dist not in DISTRIBUTIONS:
        problems.append(f"unknown distribution {dist!r}; valid: {', '.join(DISTRIBUTIONS)}")
    elif fam is not None and dist not in modes:
        problems.append(f"family '{fam_name}' cannot compute the distribution {dist!r} (no "
                        f"redundant actuation); it supports: {', '.join(modes)}")
    objectives = _parse_objectives(data.get("objectives"), fam, modes, sets, traj, region,
                                   dist, problems)
    constraints = _parse_constraints(data.get("constraints"), modes, sets, traj, region, dist,
                                     problems)
    search = _parse_search(data.get("search"), [b.name for b in vary], objectives, problems)
    report = _parse_report(data.get("report"), modes, problems)
    if problems:
        raise StudyError(source, problems)
    return Study(name=name, family=fam_name, vary=tuple(vary), fixed=fixed, start=start,
                 trajectory=traj, region=region, working_mode=wm, distribution=dist,
                 objectives=tuple(objectives), constraints=tuple(constraints), search=search,
                 report=report, description=str(data.get("description", "")), source=source)


def _check_value(fam: Family, key: str, value: float, where: str, problems: list) -> bool:
    var = fam.variables[key]
    if var.kind in ("length", "positive") and not value > 0:
        what = "length" if var.kind == "length" else "value"
        problems.append(f"{where}: '{key}' is a {what} [{var.unit or '-'}] and must be "
                        f"positive, got {value!r}")
        return False
    return True


def _parse_fixed(fam, fixed_d: dict, vary_d: dict, problems: list):
    """((name, value), ...) and the base parameters (None when they cannot be built)."""
    if fam is None:
        return tuple(fixed_d.items()), None
    out = []
    for key, value in fixed_d.items():
        if key in vary_d:
            problems.append(f"parameter '{key}' is both varied and fixed")
        elif key in fam.variables:
            v = _num(value) if value is not None else None
            if value is None and fam.variables[key].get(fam.default()) is None:
                out.append((key, None))
            elif v is None:
                problems.append(f"parameters.fixed: '{key}' must be a number "
                                f"[{fam.variables[key].unit or '-'}], got {value!r}")
            elif _check_value(fam, key, v, "parameters.fixed", problems):
                out.append((key, v))
        elif key in fam.fixed_only:
            v = _nested_tuple(value, getattr(fam.default(), key), key)
            if v is None:
                like = _as_list(getattr(fam.default(), key))
                hint = {"pivots": "two or more [x, y] pairs [m]",
                        "working_mode": "a list of +1/-1, one per chain"}.get(key, like)
                problems.append(f"parameters.fixed: '{key}' must be {hint}, got {value!r}")
            else:
                out.append((key, v))
        else:
            problems.append(f"parameters.fixed: unknown parameter '{key}' of family "
                            f"'{fam.name}'; valid: {', '.join(_param_names(fam))}")
    try:
        base = fam.apply(fam.default(), dict(out))
    except Exception as exc:  # noqa: BLE001 - a generator's own check, reported
        problems.append(f"parameters.fixed: these values do not make a '{fam.name}': {exc}")
        base = None
    return tuple(out), base


def _param_names(fam: Family) -> list[str]:
    return sorted(list(fam.variables) + list(fam.fixed_only))


def _as_list(x):
    return [_as_list(v) for v in x] if isinstance(x, tuple) else x


def _nested_tuple(value, like, key: str = ""):
    """A tuple-valued parameter from YAML lists, shaped like its default, or None.

    ``pivots``: two or more [x, y] pairs; ``working_mode``: +1/-1 per chain; a point or
    vector (``gravity``, ``home``): as many numbers as the default.
    """
    if key == "pivots":
        if not isinstance(value, (list, tuple)) or len(value) < 2:
            return None
        pts = [tuple(_num(c) for c in pt) if isinstance(pt, (list, tuple)) and len(pt) == 2
               else None for pt in value]
        return None if any(pt is None or None in pt for pt in pts) else tuple(pts)
    if key == "working_mode":
        ok = isinstance(value, (list, tuple)) and value and all(v in (1, -1) and not
                                                                 isinstance(v, bool) for v in value)
        return tuple(int(v) for v in value) if ok else None
    if isinstance(like, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(like):
            return None
        items = [_nested_tuple(v, e) for v, e in zip(value, like)]
        return None if any(i is None for i in items) else tuple(items)
    return _num(value)


def _parse_start(fam, start_d: dict, vary_d: dict, problems: list):
    out = []
    for key, value in start_d.items():
        if fam is not None and key not in vary_d:
            problems.append(f"parameters.start: '{key}' is not a varied parameter; varied: "
                            f"{', '.join(vary_d) or 'none'}")
            continue
        v = _num(value)
        if v is None:
            problems.append(f"parameters.start: '{key}' must be a number, got {value!r}")
        elif fam is not None and key in fam.variables and \
                _check_value(fam, key, v, "parameters.start", problems):
            out.append((key, v))
    return tuple(out)


def _parse_vary(fam, vary_d: dict, base, start: dict, problems: list) -> list[Bound]:
    out = []
    for key, spec in vary_d.items():
        if fam is None:
            continue
        if key not in fam.variables:
            hint = " (it can only be fixed)" if key in fam.fixed_only else ""
            problems.append(f"parameters.vary: unknown parameter '{key}' of family "
                            f"'{fam.name}'{hint}; variable: {', '.join(sorted(fam.variables))}")
            continue
        where = f"parameters.vary.{key}"
        lo = hi = None
        if isinstance(spec, (list, tuple)) and len(spec) == 2:
            lo, hi = _num(spec[0]), _num(spec[1])
        elif isinstance(spec, dict) and set(spec) == {"min", "max"}:
            lo, hi = _num(spec["min"]), _num(spec["max"])
        elif isinstance(spec, dict) and set(spec) == {"relative"}:
            r = _num(spec["relative"])
            ref = start.get(key)
            if ref is None and base is not None:
                ref = fam.variables[key].get(base)
            if r is None or not 0 < r:
                problems.append(f"{where}: 'relative' must be a positive fraction, got "
                                f"{spec['relative']!r}")
                continue
            if ref is None:
                continue
            lo, hi = ref * (1 - r), ref * (1 + r)
            if ref < 0:
                lo, hi = hi, lo
        else:
            problems.append(f"{where}: bounds must be [min, max], {{min: , max: }} or "
                            f"{{relative: r}}, got {spec!r}")
            continue
        if lo is None or hi is None:
            problems.append(f"{where}: the bounds must be finite numbers, got {spec!r}")
            continue
        if not lo < hi:
            problems.append(f"{where}: bounds out of order: min {lo!r} must be below max {hi!r}")
            continue
        if _check_value(fam, key, lo, where + " (min)", problems):
            out.append(Bound(key, lo, hi))
    return out


def _start_spec(fam, base, vary, start: dict, problems: list) -> dict | None:
    """robot.yaml content of the starting design (in memory), or None when not buildable."""
    if fam is None or base is None:
        return None
    values = {b.name: start.get(b.name, fam.variables[b.name].get(base)) for b in vary}
    try:
        p = fam.apply(base, values)
        if fam.spec is not None:
            return fam.spec(p)
        import tempfile
        from ...importers.native import read_yaml
        with tempfile.TemporaryDirectory() as tmp:
            return read_yaml(Path(fam.writer(tmp, p)) / "robot.yaml")
    except Exception as exc:  # noqa: BLE001 - a generator's own check, reported
        problems.append(f"the starting design of family '{fam.name}' cannot be generated: {exc}")
        return None


def _parse_trajectory(t, coords, base_dir: Path, problems: list) -> Trajectory | None:
    if t is None:
        return None
    if t == "spiral":
        t = {"type": "spiral"}
    elif isinstance(t, str):
        t = {"type": "csv", "path": t}
    if not isinstance(t, dict):
        problems.append(f"motion.trajectory must be 'spiral', a CSV path, or a mapping with "
                        f"'type', got {t!r}")
        return None
    kind = t.get("type")
    if kind == "spiral":
        _unknown(t, ("type", "samples", "duration", "end"), "motion.trajectory", problems)
        n = _int(t.get("samples", 1000), "motion.trajectory.samples", problems, minimum=3)
        dur = _num(t.get("duration", 0.5))
        if dur is None or dur <= 0:
            problems.append(f"motion.trajectory.duration must be a positive time [s], got "
                            f"{t.get('duration')!r}")
        end = t.get("end", [-14.42e-3, 36.15e-3])
        e = [_num(v) for v in end] if isinstance(end, (list, tuple)) and len(end) == 2 else None
        if e is None or None in e or math.hypot(*e) == 0:
            problems.append(f"motion.trajectory.end must be a non-zero point [x, y] [m], got {end!r}")
        if len(coords) < 2 and coords:
            problems.append(f"the spiral needs two task coordinates; the family has {coords}")
        if n is None or dur is None or dur <= 0 or e is None or None in e:
            return None
        return Trajectory("spiral", samples=n, duration=dur, end=(e[0], e[1]))
    if kind == "csv":
        _unknown(t, ("type", "path"), "motion.trajectory", problems)
        path = t.get("path")
        if not isinstance(path, str):
            problems.append("motion.trajectory.path must name a CSV file")
            return None
        p = Path(path) if Path(path).is_absolute() else base_dir / path
        if not coords:
            return None
        from ...trajectories.base import load_trajectory_csv
        try:
            traj = load_trajectory_csv(p, coords)
        except ParallelDynError as exc:
            problems.append(f"motion.trajectory: {exc}")
            return None
        return Trajectory("csv", samples=len(traj.t), path=str(p.resolve()),
                          table=np.column_stack([traj.t, traj.x, traj.x_dot, traj.x_ddot]))
    problems.append(f"motion.trajectory.type must be 'spiral' or 'csv', got {kind!r}")
    return None


def _parse_region(r, coords, problems: list) -> Region | None:
    if r is None:
        return None
    if not isinstance(r, dict):
        problems.append("motion.region must be a mapping {x: [min, max], y: [min, max], "
                        "resolution: n}")
        return None
    axes, ranges, fixed = [], [], []
    ok = True
    for key, val in r.items():
        if key == "resolution":
            continue
        if key == "fixed":
            for c, v in _mapping(val, "motion.region.fixed", problems).items():
                if coords and c not in coords:
                    problems.append(f"motion.region.fixed: unknown task coordinate '{c}'; "
                                    f"valid: {', '.join(coords)}")
                elif _num(v) is None:
                    problems.append(f"motion.region.fixed.{c} must be a number")
                else:
                    fixed.append((c, _num(v)))
            continue
        if coords and key not in coords:
            problems.append(f"motion.region: '{key}' is not a task coordinate of the family; "
                            f"valid: {', '.join(coords)}, resolution, fixed")
            ok = False
            continue
        v = [_num(x) for x in val] if isinstance(val, (list, tuple)) and len(val) == 2 else None
        if v is None or None in v:
            problems.append(f"motion.region.{key} must be [min, max], got {val!r}")
            ok = False
        elif not v[0] < v[1]:
            problems.append(f"motion.region.{key}: bounds out of order: min {v[0]!r} must be "
                            f"below max {v[1]!r}")
            ok = False
        else:
            axes.append(key)
            ranges.append((v[0], v[1]))
    if ok and len(axes) != 2:
        problems.append(f"motion.region must give exactly two task coordinates, got {axes}")
        ok = False
    res = _int(r.get("resolution", 11), "motion.region.resolution", problems, minimum=2)
    if not ok or res is None:
        return None
    return Region(tuple(axes), tuple(ranges), res, tuple(fixed))


def _objective_label(name: str, opts: dict) -> str:
    extra = [str(opts[k]).replace("-", "_") for k in ("mode", "over", "actuation") if k in opts]
    return "_".join([name] + extra)


def _check_common(d: dict, where: str, modes, sets, region, problems: list,
                  uses_mode: bool, uses_set: bool) -> bool:
    ok = True
    if "mode" in d:
        if not uses_mode:
            problems.append(f"{where}: 'mode' does not apply")
            ok = False
        elif d["mode"] not in modes:
            problems.append(f"{where}: the family cannot compute the distribution "
                            f"{d['mode']!r}; it supports: {', '.join(modes)}")
            ok = False
    if "actuation" in d:
        if not uses_set:
            problems.append(f"{where}: 'actuation' does not apply")
            ok = False
        elif sets and d["actuation"] not in sets:
            problems.append(f"{where}: unknown actuation set {d['actuation']!r}; the family's "
                            f"robots have: {', '.join(sets)}")
            ok = False
    if "over" in d:
        if d["over"] not in ("motion", "region"):
            problems.append(f"{where}: 'over' must be 'motion' or 'region', got {d['over']!r}")
            ok = False
        elif d["over"] == "region" and region is None:
            problems.append(f"{where}: 'over: region' needs motion.region")
            ok = False
    return ok


def _parse_objectives(objs, fam, modes, sets, traj, region, dist, problems) -> list[Objective]:
    if not isinstance(objs, list) or not objs:
        problems.append(f"'objectives' must be a non-empty list; valid objectives: "
                        f"{', '.join(OBJECTIVE_INFO)}")
        return []
    out, labels = [], set()
    for k, item in enumerate(objs):
        d = {"name": item} if isinstance(item, str) else item
        where = f"objectives[{k}]"
        if not isinstance(d, dict) or not isinstance(d.get("name"), str):
            problems.append(f"{where} must be a name or {{name: ..., mode: ...}}, got {item!r}")
            continue
        name = d["name"]
        where = f"objective '{name}'"
        _unknown(d, ("name", "label", "mode", "over", "actuation"), where, problems)
        if name not in OBJECTIVE_INFO:
            problems.append(f"unknown objective {name!r}; valid: {', '.join(OBJECTIVE_INFO)}")
            continue
        if fam is not None and name not in fam.objectives:
            problems.append(f"family '{fam.name}' cannot compute the objective {name!r}; it "
                            f"computes: {', '.join(fam.objectives)}")
            continue
        _, _, needs, uses_mode = OBJECTIVE_INFO[name]
        over = d.get("over", "motion" if traj is not None or needs != "any" else "region")
        if not _check_common(d, where, modes, sets, region, problems, uses_mode,
                             name == "conditioning"):
            continue
        if "over" in d and name != "conditioning":
            problems.append(f"{where}: 'over' applies to conditioning only")
            continue
        if (needs == "trajectory" or (name == "conditioning" and over == "motion")) and traj is None:
            problems.append(f"{where} needs a trajectory (motion.trajectory); the study gives "
                            "only a region")
            continue
        label = str(d.get("label") or _objective_label(name, d))
        if label in labels:
            problems.append(f"{where}: the label '{label}' is used twice; give 'label'")
            continue
        labels.add(label)
        out.append(Objective(label, name, d.get("mode", dist) if uses_mode else None,
                             over, d.get("actuation")))
    return out


def _parse_constraints(cons, modes, sets, traj, region, dist, problems) -> list[Constraint]:
    cons = _mapping(cons, "constraints", problems)
    _unknown(cons, CONSTRAINT_NAMES, "constraints", problems)
    if cons.get("reachable", True) is not True:
        problems.append("constraints.reachable cannot be turned off: the dynamics of an "
                        "unreachable sample do not exist")
    out = []
    t2 = cons.get("type_II")
    if t2 is not None:
        where = "constraints.type_II"
        if not isinstance(t2, dict):
            problems.append(f"{where} must be {{min: bound, actuation: set, over: motion|region}}")
        else:
            _unknown(t2, ("min", "actuation", "over"), where, problems)
            b = _num(t2.get("min"))
            if b is None or not 0 < b < 1:
                problems.append(f"{where}.min must be a number in (0, 1) (the type II measure "
                                f"sigma_min/sigma_max), got {t2.get('min')!r}")
            over = t2.get("over", "motion" if traj is not None else "region")
            if over == "motion" and traj is None:
                problems.append(f"{where}: 'over: motion' needs motion.trajectory")
            elif _check_common(t2, where, modes, sets, region, problems, False, True) and \
                    b is not None and 0 < b < 1:
                out.append(Constraint("type_II", "type_II", b, None, over, t2.get("actuation")))
    tl = cons.get("torque_limit")
    if tl is not None:
        where = "constraints.torque_limit"
        if not isinstance(tl, dict):
            problems.append(f"{where} must be {{effort: E [N*m], mode: distribution}}")
        else:
            _unknown(tl, ("effort", "mode"), where, problems)
            e = _num(tl.get("effort"))
            if e is None or e <= 0:
                problems.append(f"{where}.effort must be a positive torque [N*m], got "
                                f"{tl.get('effort')!r}")
            elif traj is None:
                problems.append(f"{where} needs motion.trajectory")
            elif _check_common(tl, where, modes, sets, region, problems, True, False):
                out.append(Constraint("torque_limit", "torque_limit", e, tl.get("mode", dist)))
    return out


def _parse_search(s, variables, objectives, problems) -> Search:
    s = _mapping(s, "search", problems)
    _unknown(s, ("method", "seed", "samples", "levels", "population", "generations", "batch"),
             "search", problems)
    method = s.get("method", "nsga2")
    if method not in SEARCH_METHODS:
        problems.append(f"unknown search method {method!r}; valid: {', '.join(SEARCH_METHODS)}")
        return Search()
    seed = s.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        problems.append(f"search.seed must be a whole number >= 0, got {seed!r}")
        seed = 0
    batch = s.get("batch")
    if batch is not None:
        batch = _int(batch, "search.batch", problems)
    kw = {"method": method, "seed": seed, "batch": batch}
    if method == "random":
        kw["samples"] = _int(s.get("samples", 100), "search.samples", problems) or 1
    elif method == "grid":
        lv = s.get("levels", 5)
        levels = {}
        if isinstance(lv, dict):
            for k, v in lv.items():
                if k not in variables:
                    problems.append(f"search.levels: '{k}' is not a varied parameter")
            levels = {k: lv.get(k, 5) for k in variables}
        else:
            levels = {k: lv for k in variables}
        for k, v in levels.items():
            levels[k] = _int(v, f"search.levels ({k})", problems) or 1
        total = int(np.prod(list(levels.values()))) if levels else 0
        if total > 1_000_000:
            problems.append(f"the grid has {total} designs; at most 1000000 (fewer levels)")
        kw["levels"] = tuple(levels.items())
    else:
        kw["population"] = _int(s.get("population", 20), "search.population", problems,
                                minimum=2) or 2
        kw["generations"] = _int(s.get("generations", 10), "search.generations", problems) or 1
        try:
            import pymoo  # noqa: F401
        except ImportError:
            problems.append("search.method nsga2 needs pymoo: pip install 'parallel-dyn[design]'")
    return Search(**kw)


def _parse_report(r, modes, problems) -> ReportOptions:
    r = _mapping(r, "report", problems)
    _unknown(r, ("best", "modes", "workspace_resolution", "workspace"), "report", problems)
    best = _int(r.get("best", 3), "report.best", problems, minimum=0)
    res = _int(r.get("workspace_resolution", 41), "report.workspace_resolution", problems,
               minimum=5)
    rm = r.get("modes")
    if rm is not None:
        if not isinstance(rm, list) or any(m not in modes for m in rm):
            problems.append(f"report.modes must list distribution modes of the family: "
                            f"{', '.join(modes)}; got {rm!r}")
            rm = None
        else:
            rm = tuple(rm)
    ws = r.get("workspace", True)
    if not isinstance(ws, bool):
        problems.append("report.workspace must be true or false")
        ws = True
    return ReportOptions(best if best is not None else 3, rm, res or 41, ws)
