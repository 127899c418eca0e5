"""Suite manifests: the YAML schema, validated as a whole before any work.

A manifest (``schema: 1``; every key but ``robots`` optional)::

    schema: 1
    name: my-suite                  # default: the file name
    description: what it measures
    robots:                         # a list, or 'catalog' (every catalog robot), or
      - 3rrr                        #   'redundant' (those with a redundant actuation set)
      - {catalog: gepetto/talos_like}
      - {folder: robots/my_robot, name: mine}      # relative to the manifest
      - {generator: five_bar, params: {l1: 0.25}, name: long_5bar}
    trajectories:                   # builders as on the command line, or mappings
      - auto
      - circle:size=0.2
      - {builder: lissajous, size: 0.1, frequencies: [1, 2]}
      - {file: traj.csv}            # relative to the manifest
    samples: [200, 2000]            # for builders that take samples (unless they set it)
    distributions: all              # or a list of objectives
    actuation: allowed              # allowed | default | [set names]
    limits: [robot]                 # robot | none | {peak_fraction: 0.9}
    working_mode: null              # the robot's first
    engines: []                     # replay in pinocchio and/or mujoco
    baseline: false                 # time the naive per-sample QP too
    round_trip: false               # replay the torques in pin.forwardDynamics per sample
    time_optimal: false             # also the time-optimal law along the path (its duration)
    repeats: 1                      # best of N for every stage timing
    workers: [1]                    # processes a run's samples are split over

Every problem (unknown key, wrong type, unknown robot, unknown builder or builder
parameter, unknown objective or engine) is listed at once in one
:class:`ManifestError`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from ...errors import ParallelDynError, TrajectoryError
from ...fileio import note_input
from ...trajectories.spec import TrajectorySpec, spec_from_mapping
from .robots import RobotSource, generator_problems
from ...importers.catalog import entries, thirdparty_dir, thirdparty_hint
from ...trajectories.registry import parameter_problems
from ...resources import get_limit
from ...dynamics.distribution import OBJECTIVES
from ...importers.robot_yaml import YamlProblem, parse_yaml_text, read_yaml_document

SCHEMA = 1
KEYS = ("schema", "name", "description", "robots", "trajectories", "samples", "distributions",
        "actuation", "limits", "working_mode", "engines", "baseline", "round_trip", "repeats",
        "workers", "time_optimal")
ENGINES = ("pinocchio", "mujoco")
#: The keywords ``robots:`` accepts instead of a list.
ROBOT_SETS = ("catalog", "redundant")
ACTUATION_CHOICES = ("allowed", "default")


class ManifestError(ParallelDynError):
    """A suite manifest that cannot run; ``problems`` lists every problem found."""

    def __init__(self, source: str, problems):
        self.source = source
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid suite manifest {source} ({len(self.problems)} problem"
                         f"{'s' if len(self.problems) != 1 else ''}):\n{lines}")


@dataclass(frozen=True)
class LimitSpec:
    """Torque limits of a run: 'robot' (declared), 'none', or 'peak_fraction' (symmetric
    limits at a fraction of the unlimited solution's largest |tau|, redundant sets only)."""

    kind: str
    fraction: float = 0.0

    @property
    def text(self) -> str:
        return f"peak_fraction={self.fraction:g}" if self.kind == "peak_fraction" else self.kind


@dataclass
class Suite:
    """A validated manifest.

    Attributes:
        name, description; robots: RobotSource list, or a keyword of ROBOT_SETS;
        trajectories: TrajectorySpec list; samples: sample counts; distributions:
        objective names; actuation: 'allowed', 'default' or set names; limits:
        LimitSpec list; working_mode; engines; baseline; repeats; workers: chunk
        counts; source: where it was read; document: the manifest as read.
    """

    name: str
    robots: list | str
    trajectories: list
    samples: list
    distributions: list
    actuation: str | list
    limits: list
    working_mode: str | None = None
    engines: tuple = ()
    baseline: bool = False
    round_trip: bool = False
    repeats: int = 1
    workers: list = field(default_factory=lambda: [1])
    time_optimal: bool = False
    description: str = ""
    source: str = ""
    document: dict = field(default_factory=dict)


def builtin_suites() -> list[str]:
    """Names of the built-in suites (parallel_dyn/studies/bench/suites/*.yaml)."""
    folder = resources.files(__package__) / "suites"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _int_list(key: str, value, minimum: int, problems: list) -> list:
    vals = value if isinstance(value, list) else [value]
    if not vals or not all(_is_int(v) and v >= minimum for v in vals):
        problems.append(f"'{key}' must be a whole number >= {minimum} or a list of them, got "
                        f"{value!r}")
        return []
    return list(dict.fromkeys(vals))


def _robots(value, base: Path, problems: list):
    if isinstance(value, str) and value in ROBOT_SETS:
        return value
    if not isinstance(value, list) or not value:
        problems.append(f"'robots' must be a non-empty list or one of {', '.join(ROBOT_SETS)}, "
                        f"got {value!r}")
        return []
    names = {e.name for e in entries()}
    out = []
    for i, item in enumerate(value):
        where = f"robots[{i}]"
        if isinstance(item, str):
            if item not in names and not (base / item).exists():
                problems.append(f"{where}: unknown robot '{item}': not a catalog robot and no "
                                f"folder at {(base / item).resolve()}; catalog robots: "
                                f"{', '.join(sorted(names))}")
                continue
            item = {"catalog": item} if item in names else {"folder": item}
        if not isinstance(item, dict):
            problems.append(f"{where}: a catalog name, a folder, or a mapping with 'catalog', "
                            f"'folder' or 'generator'; got {item!r}")
            continue
        kinds = [k for k in ("catalog", "folder", "generator") if k in item]
        extra = sorted(set(item) - {"catalog", "folder", "generator", "params", "name"})
        if len(kinds) != 1 or extra:
            problems.append(f"{where}: give exactly one of 'catalog', 'folder', 'generator' "
                            f"(with 'name', and 'params' for a generator); got keys {sorted(item)}")
            continue
        kind = kinds[0]
        label = item.get("name")
        if label is not None and not isinstance(label, str):
            problems.append(f"{where}: 'name' must be text, got {label!r}")
            continue
        ref = item[kind]
        if not isinstance(ref, str):
            problems.append(f"{where}: '{kind}' must be text, got {ref!r}")
            continue
        if kind == "catalog":
            if ref not in names:
                hint = f" ({thirdparty_hint()})" if ref.startswith("gepetto/") and \
                    thirdparty_dir() is None else ""
                problems.append(f"{where}: unknown robot '{ref}'; catalog robots: "
                                f"{', '.join(sorted(names))}{hint}")
                continue
            out.append(RobotSource("catalog", label or ref, ref))
        elif kind == "folder":
            path = (base / ref).resolve()
            if not path.exists():
                problems.append(f"{where}: robot folder '{ref}' does not exist (looked at {path})")
                continue
            note_input(path)  # an output folder holding it is refused before any work
            out.append(RobotSource("folder", label or Path(ref).name, str(path)))
        else:
            params = item.get("params", {})
            bad = generator_problems(ref, params)
            if bad:
                problems.extend(f"{where}: {p}" for p in bad)
                continue
            out.append(RobotSource("generator", label or ref, ref,
                                   json.dumps(params, sort_keys=True)))
    labels = [r.label for r in out]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        problems.append(f"robots: the name(s) {dup} are used twice; give each a distinct 'name'")
    return out


def _trajectories(value, base: Path, problems: list) -> list:
    if not isinstance(value, list) or not value:
        problems.append(f"'trajectories' must be a non-empty list, got {value!r}")
        return []
    out = []
    for i, item in enumerate(value):
        try:
            spec = spec_from_mapping(item)
        except TrajectoryError as exc:
            problems.append(f"trajectories[{i}]: {exc}")
            continue
        bad = parameter_problems(spec.builder, spec.params)
        if bad:
            problems.extend(f"trajectories[{i}]: {p}" for p in bad)
            continue
        if spec.builder == "csv":
            f = spec.params.get("file")
            path = (base / str(f)).resolve() if f else None
            if path is None or not path.is_file():
                problems.append(f"trajectories[{i}]: trajectory file '{f}' does not exist"
                                + (f" (looked at {path})" if path else ""))
                continue
            note_input(path)
            spec = TrajectorySpec("csv", {**spec.params, "file": str(path)})
        out.append(spec)
    return out


def _sample_limits(samples: list, trajs: list, problems: list) -> None:
    """The ``samples`` resource limit on every sample count the manifest asks for (its
    ``samples`` and a builder's own ``samples:``), before any run: each is one
    trajectory held in memory (the memory estimate, per robot, is :func:`plan`'s)."""
    most = get_limit("samples")
    asked = [("samples", n) for n in samples]
    asked += [(f"trajectories[{i}].samples", t.params["samples"]) for i, t in enumerate(trajs)
              if isinstance(t.params.get("samples"), (int, float))]
    for where, n in asked:
        if n > most:
            problems.append(f"'{where}' asks for {n:.6g} samples, more than the 'samples' limit "
                            f"({most:.0f}); ask for fewer, or raise it with --limit samples=N")


def _limits(value, problems: list) -> list:
    vals = value if isinstance(value, list) else [value]
    out = []
    for v in vals:
        if v in ("robot", "none"):
            out.append(LimitSpec(v))
        elif isinstance(v, dict) and set(v) == {"peak_fraction"} and \
                isinstance(v["peak_fraction"], (int, float)) and not isinstance(v["peak_fraction"], bool) \
                and 0 < v["peak_fraction"]:
            out.append(LimitSpec("peak_fraction", float(v["peak_fraction"])))
        else:
            problems.append(f"'limits' entries are 'robot', 'none' or {{peak_fraction: F}} with "
                            f"F > 0; got {v!r}")
    return out


def parse_manifest(doc, *, source: str = "<manifest>", base: Path | None = None) -> Suite:
    """Validate a manifest document (the parsed YAML) into a :class:`Suite`.

    Args:
        base: folder that relative paths are relative to (default: the working folder).
    Raises:
        ManifestError: listing every problem found.
    """
    base = Path.cwd() if base is None else Path(base)
    problems: list[str] = []
    if not isinstance(doc, dict):
        raise ManifestError(source, [f"expected a mapping at the top level, got {type(doc).__name__}"])
    unknown = [k for k in doc if k not in KEYS]
    if unknown:
        problems.append(f"unknown key(s) {unknown}; valid keys: {', '.join(KEYS)}")
    if doc.get("schema", SCHEMA) != SCHEMA:
        problems.append(f"'schema' must be {SCHEMA}, got {doc.get('schema')!r}")
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        problems.append(f"'name' must be text, got {name!r}")
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        problems.append(f"'description' must be text, got {desc!r}")
    if "robots" not in doc:
        problems.append("'robots' is required: a list of robots, or 'catalog'")
        robots = []
    else:
        robots = _robots(doc["robots"], base, problems)
    trajs = _trajectories(doc.get("trajectories", ["auto"]), base, problems)
    samples = _int_list("samples", doc.get("samples", 200), 2, problems)
    _sample_limits(samples, trajs, problems)
    dist = doc.get("distributions", "all")
    if dist == "all":
        dist = list(OBJECTIVES)
    elif not isinstance(dist, list) or not dist or not all(isinstance(d, str) for d in dist):
        problems.append(f"'distributions' must be 'all' or a list of objectives, got {dist!r}")
        dist = []
    else:
        bad = [d for d in dist if d not in OBJECTIVES]
        if bad:
            problems.append(f"unknown distribution(s) {bad}; valid: {', '.join(OBJECTIVES)}")
    act = doc.get("actuation", "allowed")
    if not (act in ACTUATION_CHOICES or isinstance(act, list) and act and
            all(isinstance(a, str) for a in act)):
        problems.append(f"'actuation' must be 'allowed', 'default' or a list of set names, got {act!r}")
    limits = _limits(doc.get("limits", ["robot"]), problems)
    wm = doc.get("working_mode")
    if wm is not None and not isinstance(wm, str):
        problems.append(f"'working_mode' must be a mode name, got {wm!r}")
    engines = doc.get("engines", [])
    if not isinstance(engines, list) or any(e not in ENGINES for e in engines):
        problems.append(f"'engines' must be a list of {', '.join(ENGINES)}, got {engines!r}")
        engines = []
    baseline = doc.get("baseline", False)
    if not isinstance(baseline, bool):
        problems.append(f"'baseline' must be true or false, got {baseline!r}")
    round_trip = doc.get("round_trip", False)
    if not isinstance(round_trip, bool):
        problems.append(f"'round_trip' must be true or false, got {round_trip!r}")
    time_optimal = doc.get("time_optimal", False)
    if not isinstance(time_optimal, bool):
        problems.append(f"'time_optimal' must be true or false, got {time_optimal!r}")
    repeats = doc.get("repeats", 1)
    if not (_is_int(repeats) and repeats >= 1):
        problems.append(f"'repeats' must be a whole number >= 1, got {repeats!r}")
    workers = _int_list("workers", doc.get("workers", 1), 1, problems)
    if problems:
        raise ManifestError(source, problems)
    return Suite(name=name, description=desc, robots=robots, trajectories=trajs, samples=samples,
                 distributions=list(dict.fromkeys(dist)), actuation=act, limits=limits,
                 working_mode=wm, engines=tuple(dict.fromkeys(engines)), baseline=baseline,
                 round_trip=round_trip, repeats=repeats, workers=workers, source=source, document=doc,
                 time_optimal=time_optimal)


def load_manifest(suite: str | Path) -> Suite:
    """A built-in suite by name, or a manifest file.

    The file is read by the strict YAML reader of robot.yaml
    (:func:`parallel_dyn.importers.robot_yaml.read_yaml_document`: duplicate keys,
    alias bombs, deep nesting, oversized files and ``0_0.0`` refused).

    Raises:
        ManifestError: an unreadable file, bad YAML, or any schema problem (all listed).
    """
    text = str(suite)
    if text in builtin_suites() and not Path(text).is_file():
        ref = resources.files(__package__) / "suites" / f"{text}.yaml"
        doc = parse_yaml_text(ref.read_text(encoding="utf-8"), f"built-in suite '{text}'")
        return parse_manifest(doc, source=f"built-in suite '{text}'", base=Path.cwd())
    path = Path(text)
    if not path.is_file():
        raise ManifestError(text, [f"no such manifest file, and not a built-in suite; built-in "
                                   f"suites: {', '.join(builtin_suites())}"])
    try:
        doc = read_yaml_document(path, "suite manifest")
    except YamlProblem as exc:
        raise ManifestError(text, [str(exc)]) from None
    return parse_manifest(doc, source=str(path), base=path.parent)
