"""The study manifest (YAML): read, validate (every problem at once), normalise.

A study, schema 1 (SI units; see docs/design-studies.md)::

    schema: 1
    name: 3rrr_paper
    family: 3rrr                      # a family (model.generators.registry, families.py)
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

import tempfile
from pathlib import Path

from ...errors import UnknownNameError
from ...fileio import note_input
from ...importers.native import read_yaml
from ...importers.robot_yaml import YamlProblem, read_yaml_document
from ...resources import get_limit
from ...validation import value_problem
from .families import Family, distribution_modes, family_names, find_family
from .readers import mapping, number, unknown_keys
from .sections import (parse_constraints, parse_objectives, parse_region, parse_report,
                       parse_search, parse_trajectory)
from .study import Bound, Study, StudyError

SCHEMA_VERSION = 1
_TOP_KEYS = ("schema", "name", "description", "family", "parameters", "working_mode", "motion",
             "distribution", "objectives", "constraints", "search", "report")
#: Built-in example studies (package data), by name.
EXAMPLES_DIR = Path(__file__).resolve().parent / "examples"


def resolve_study_path(name_or_path: str | Path) -> Path:
    """A study file path, or the built-in example of that name; raises with the names."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    cand = EXAMPLES_DIR / f"{name_or_path}.yaml"
    if cand.is_file():
        return cand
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
        note_input(path)  # an output folder holding it is never replaced
        source = str(path)
        base_dir = path.parent if base_dir is None else base_dir
        try:  # robot.yaml's strict reader: duplicate keys, alias bombs, depth, size
            data = read_yaml_document(path, "design study")
        except YamlProblem as exc:
            raise StudyError(source, [str(exc)]) from None
    else:
        data = study
    if not isinstance(data, dict):
        raise StudyError(source, ["expected a mapping at the top level"])
    return parse_study(data, source=source, base_dir=Path(base_dir or "."))


def parse_study(data: dict, *, source: str = "study", base_dir: Path = Path(".")) -> Study:
    """Validate a study dict (see the module docstring); StudyError lists every problem."""
    problems: list[str] = []
    unknown_keys(data, _TOP_KEYS, "study", problems)
    if data.get("schema", SCHEMA_VERSION) != SCHEMA_VERSION:
        problems.append(f"'schema' is {data.get('schema')!r}; this version reads schema "
                        f"{SCHEMA_VERSION}")
    name = str(data.get("name") or Path(source).stem or "study")
    fam_name = data.get("family")
    fam = find_family(fam_name)
    if fam is None:
        problems.append(f"unknown robot family {fam_name!r}; valid families: "
                        f"{', '.join(family_names())}")
    params = mapping(data.get("parameters"), "parameters", problems)
    unknown_keys(params, ("vary", "fixed", "start"), "parameters", problems)
    vary_d = mapping(params.get("vary"), "parameters.vary", problems)
    fixed_d = mapping(params.get("fixed"), "parameters.fixed", problems)
    start_d = mapping(params.get("start"), "parameters.start", problems)
    fixed, base = _parse_fixed(fam, fixed_d, vary_d, problems)
    start = _parse_start(fam, start_d, vary_d, problems)
    vary = _parse_vary(fam, vary_d, base, dict(start), problems)
    if not vary:
        problems.append("parameters.vary must name at least one parameter to vary, with bounds")
    spec = _start_spec(fam, base, vary, dict(start), problems)
    coords = list(spec["end_effector"]["coordinates"]) if spec else []
    sets = list(spec["actuation"]) if spec else []
    wm = data.get("working_mode")
    if wm is not None and not isinstance(wm, str):
        problems.append(f"'working_mode' must be a working mode name, got {wm!r}")
        wm = None
    elif wm is not None and spec and wm not in spec.get("working_modes", {}):
        problems.append(f"unknown working mode {wm!r} of family '{fam_name}'; valid: "
                        f"{', '.join(spec.get('working_modes', {}))}")
    before = len(problems)
    motion = mapping(data.get("motion"), "motion", problems)
    unknown_keys(motion, ("trajectory", "region"), "motion", problems)
    traj = parse_trajectory(motion.get("trajectory"), coords, base_dir, problems)
    region = parse_region(motion.get("region"), coords, problems)
    if traj is None and region is None and len(problems) == before:
        problems.append("motion must give a trajectory, a region, or both")
    every = distribution_modes(redundant=True)
    modes = fam.supported_modes(base) if fam is not None and base is not None else every
    dist = data.get("distribution", "min-force")
    if dist not in every:
        problems.append(f"unknown distribution {dist!r}; valid: {', '.join(every)}")
    elif fam is not None and dist not in modes:
        problems.append(f"family '{fam_name}' cannot compute the distribution {dist!r} (no "
                        f"redundant actuation); it supports: {', '.join(modes)}")
    objectives = parse_objectives(data.get("objectives"), fam, modes, sets, traj, region,
                                   dist, problems)
    constraints = parse_constraints(data.get("constraints"), modes, sets, traj, region, dist,
                                     problems)
    search = parse_search(data.get("search"), [b.name for b in vary], objectives, problems)
    report = parse_report(data.get("report"), modes, problems)
    _size_problems(traj, region, search, report, problems)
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
            v = number(value) if value is not None else None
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
        pts = [tuple(number(c) for c in pt) if isinstance(pt, (list, tuple)) and len(pt) == 2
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
    return number(value)


def _parse_start(fam, start_d: dict, vary_d: dict, problems: list):
    out = []
    for key, value in start_d.items():
        if fam is not None and key not in vary_d:
            problems.append(f"parameters.start: '{key}' is not a varied parameter; varied: "
                            f"{', '.join(vary_d) or 'none'}")
            continue
        v = number(value)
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
            lo, hi = number(spec[0]), number(spec[1])
        elif isinstance(spec, dict) and set(spec) == {"min", "max"}:
            lo, hi = number(spec["min"]), number(spec["max"])
        elif isinstance(spec, dict) and set(spec) == {"relative"}:
            r = number(spec["relative"])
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
        bad = [f"{end} {v!r} {why}" for end, v in (("min", lo), ("max", hi))
               for why in [value_problem(v, _bound_kind(fam.variables[key]))] if why]
        if bad:
            problems.append(f"{where}: the bound {'; the bound '.join(bad)}")
            continue
        if _check_value(fam, key, lo, where + " (min)", problems):
            out.append(Bound(key, lo, hi))
    return out


#: Most designs a study may ask for (the grid's, a random sweep's, NSGA-II's).
MAX_DESIGNS = 1_000_000


def _size_problems(traj, region, search, report, problems: list) -> None:
    """The resource limits of robot.yaml and trajectories on the study's sizes, before
    any design is evaluated: samples of the trajectory and of the grids (the
    ``samples`` limit, held in memory per design), and the number of designs."""
    most = get_limit("samples")
    sizes = []
    if traj is not None and traj.kind != "csv":
        sizes.append(("motion.trajectory.samples", traj.samples, "samples"))
    if region is not None:
        sizes.append(("motion.region.resolution", region.resolution ** 2, "grid points"))
    sizes.append(("report.workspace_resolution", report.workspace_resolution ** 2,
                  "grid points"))
    for where, n, what in sizes:
        if n > most:
            problems.append(f"{where} asks for {n:.6g} {what}, more than the 'samples' limit "
                            f"({most:.0f}); ask for fewer, or raise it with --limit samples=N")
    designs = {"random": search.samples,
               "nsga2": search.population * search.generations}.get(search.method)
    if designs is not None and designs > MAX_DESIGNS:
        problems.append(f"search ({search.method}) asks for {designs:.6g} designs; at most "
                        f"{MAX_DESIGNS} (fewer samples, a smaller population or fewer "
                        "generations)")


#: The kind of validation.BOUNDS of a design variable, by its unit (the plausible magnitude
#: of a length, a mass, ...); a variable of another unit is bounded as "number".
_UNIT_KINDS = {"m": "length", "kg": "mass", "kg/m^3": "density", "m^2": "section",
               "rad": "angle", "kg*m^2": "inertia", "N*m": "torque", "N": "torque"}


def _bound_kind(var) -> str:
    return _UNIT_KINDS.get(var.unit, "number")


def _start_spec(fam, base, vary, start: dict, problems: list) -> dict | None:
    """robot.yaml content of the starting design (in memory), or None when not buildable."""
    if fam is None or base is None:
        return None
    values = {b.name: start.get(b.name, fam.variables[b.name].get(base)) for b in vary}
    try:
        p = fam.apply(base, values)
        if fam.spec is not None:
            return fam.spec(p)
        with tempfile.TemporaryDirectory() as tmp:
            return read_yaml(Path(fam.writer(tmp, p)) / "robot.yaml")
    except Exception as exc:  # noqa: BLE001 - a generator's own check, reported
        problems.append(f"the starting design of family '{fam.name}' cannot be generated: {exc}")
        return None
