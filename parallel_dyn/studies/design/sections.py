"""The manifest's motion, objectives, constraints, search and report sections.

Each ``parse_*`` function appends every problem it finds to ``problems`` (one line
each, naming the key, what is wrong and what is valid) and returns what it could read.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...errors import ParallelDynError
from ...trajectories.base import load_trajectory_csv
from ...trajectories.registry import BUILDERS, parameter_problems
from ...trajectories.spec import parse_spec, spec_from_mapping
from .objectives import CONSTRAINT_NAMES, OBJECTIVE_INFO, Constraint, Objective
from .readers import mapping, number, unknown_keys, whole_number
from .study import Region, ReportOptions, Search, Trajectory

SEARCH_METHODS = ("grid", "random", "nsga2")


def parse_builder(t, problems: list) -> Trajectory | None:
    """A trajectory of the builder registry (:mod:`parallel_dyn.trajectories.registry`):
    ``{builder: circle, radius: 0.01}`` or ``circle:radius=0.01``; task-space builders only
    (a design's motion is its end effector's)."""
    try:
        spec = spec_from_mapping(t) if isinstance(t, dict) else parse_spec(t)
    except ParallelDynError as exc:
        problems.append(f"motion.trajectory: {exc}")
        return None
    found = parameter_problems(spec.builder, spec.params)
    if found:
        problems += [f"motion.trajectory: {p}" for p in found]
        return None
    if BUILDERS[spec.builder].kind != "task":
        problems.append(f"motion.trajectory: the builder '{spec.builder}' is of kind "
                        f"'{BUILDERS[spec.builder].kind}'; a design study needs a task-space "
                        "builder (or type: spiral / csv)")
        return None
    return Trajectory("builder", samples=int(spec.params.get("samples", 0)) or 0,
                      spec=spec.text)


def parse_trajectory(t, coords, base_dir: Path, problems: list) -> Trajectory | None:
    if t is None:
        return None
    if t == "spiral":
        t = {"type": "spiral"}
    elif isinstance(t, str) and t.lower().endswith(".csv"):
        t = {"type": "csv", "path": t}
    elif isinstance(t, str) or (isinstance(t, dict) and "builder" in t):
        return parse_builder(t, problems)
    if not isinstance(t, dict):
        problems.append(f"motion.trajectory must be 'spiral', a CSV path, a builder "
                        f"('circle:radius=0.01' or {{builder: circle, ...}}), or a mapping with "
                        f"'type', got {t!r}")
        return None
    kind = t.get("type")
    if kind == "spiral":
        unknown_keys(t, ("type", "samples", "duration", "end"), "motion.trajectory", problems)
        n = whole_number(t.get("samples", 1000), "motion.trajectory.samples", problems, minimum=3)
        dur = number(t.get("duration", 0.5))
        if dur is None or dur <= 0:
            problems.append(f"motion.trajectory.duration must be a positive time [s], got "
                            f"{t.get('duration')!r}")
        end = t.get("end", [-14.42e-3, 36.15e-3])
        e = [number(v) for v in end] if isinstance(end, (list, tuple)) and len(end) == 2 else None
        if e is None or None in e or math.hypot(*e) == 0:
            problems.append(f"motion.trajectory.end must be a non-zero point [x, y] [m], got {end!r}")
        if len(coords) < 2 and coords:
            problems.append(f"the spiral needs two task coordinates; the family has {coords}")
        if n is None or dur is None or dur <= 0 or e is None or None in e:
            return None
        return Trajectory("spiral", samples=n, duration=dur, end=(e[0], e[1]))
    if kind == "csv":
        unknown_keys(t, ("type", "path"), "motion.trajectory", problems)
        path = t.get("path")
        if not isinstance(path, str):
            problems.append("motion.trajectory.path must name a CSV file")
            return None
        p = Path(path) if Path(path).is_absolute() else base_dir / path
        if not coords:
            return None
        try:
            traj = load_trajectory_csv(p, coords)
        except ParallelDynError as exc:
            problems.append(f"motion.trajectory: {exc}")
            return None
        return Trajectory("csv", samples=len(traj.t), path=str(p.resolve()),
                          table=np.column_stack([traj.t, traj.x, traj.x_dot, traj.x_ddot]))
    problems.append(f"motion.trajectory.type must be 'spiral' or 'csv' (or give 'builder'), "
                    f"got {kind!r}")
    return None


def parse_region(r, coords, problems: list) -> Region | None:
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
            for c, v in mapping(val, "motion.region.fixed", problems).items():
                if coords and c not in coords:
                    problems.append(f"motion.region.fixed: unknown task coordinate '{c}'; "
                                    f"valid: {', '.join(coords)}")
                elif number(v) is None:
                    problems.append(f"motion.region.fixed.{c} must be a number")
                else:
                    fixed.append((c, number(v)))
            continue
        if coords and key not in coords:
            problems.append(f"motion.region: '{key}' is not a task coordinate of the family; "
                            f"valid: {', '.join(coords)}, resolution, fixed")
            ok = False
            continue
        v = [number(x) for x in val] if isinstance(val, (list, tuple)) and len(val) == 2 else None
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
    res = whole_number(r.get("resolution", 11), "motion.region.resolution", problems, minimum=2)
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


def parse_objectives(objs, fam, modes, sets, traj, region, dist, problems) -> list[Objective]:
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
        unknown_keys(d, ("name", "label", "mode", "over", "actuation", "effort"), where, problems)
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
                             name in ("conditioning", "cycle_time")):
            continue
        effort = d.get("effort")
        if effort is not None and (name != "cycle_time" or number(effort) is None
                                   or not number(effort) > 0):
            problems.append(f"{where}: 'effort' applies to cycle_time only, as a positive "
                            f"torque limit [N*m], got {effort!r}")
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
                             over, d.get("actuation"),
                             None if effort is None else float(number(effort))))
    return out


def parse_constraints(cons, modes, sets, traj, region, dist, problems) -> list[Constraint]:
    cons = mapping(cons, "constraints", problems)
    unknown_keys(cons, CONSTRAINT_NAMES, "constraints", problems)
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
            unknown_keys(t2, ("min", "actuation", "over"), where, problems)
            b = number(t2.get("min"))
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
            unknown_keys(tl, ("effort", "mode"), where, problems)
            e = number(tl.get("effort"))
            if e is None or e <= 0:
                problems.append(f"{where}.effort must be a positive torque [N*m], got "
                                f"{tl.get('effort')!r}")
            elif traj is None:
                problems.append(f"{where} needs motion.trajectory")
            elif _check_common(tl, where, modes, sets, region, problems, True, False):
                out.append(Constraint("torque_limit", "torque_limit", e, tl.get("mode", dist)))
    return out


def parse_search(s, variables, objectives, problems) -> Search:
    s = mapping(s, "search", problems)
    unknown_keys(s, ("method", "seed", "samples", "levels", "population", "generations", "batch"),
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
        batch = whole_number(batch, "search.batch", problems)
    kw = {"method": method, "seed": seed, "batch": batch}
    if method == "random":
        kw["samples"] = whole_number(s.get("samples", 100), "search.samples", problems) or 1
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
            levels[k] = whole_number(v, f"search.levels ({k})", problems) or 1
        total = int(np.prod(list(levels.values()))) if levels else 0
        if total > 1_000_000:
            problems.append(f"the grid has {total} designs; at most 1000000 (fewer levels)")
        kw["levels"] = tuple(levels.items())
    else:
        kw["population"] = whole_number(s.get("population", 20), "search.population", problems,
                                minimum=2) or 2
        kw["generations"] = whole_number(s.get("generations", 10), "search.generations", problems) or 1
        try:
            import pymoo  # noqa: F401 - deferred: pymoo is optional, only checked here
        except ImportError:
            problems.append("search.method nsga2 needs pymoo: pip install 'parallel-dyn[design]'")
    return Search(**kw)


def parse_report(r, modes, problems) -> ReportOptions:
    r = mapping(r, "report", problems)
    unknown_keys(r, ("best", "modes", "workspace_resolution", "workspace"), "report", problems)
    best = whole_number(r.get("best", 3), "report.best", problems, minimum=0)
    res = whole_number(r.get("workspace_resolution", 41), "report.workspace_resolution", problems,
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
