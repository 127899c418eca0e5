"""Load and validate a robot folder: ``robot.urdf`` (open tree) + ``robot.yaml`` (loops).

This module reads our own format only (a Gepetto, SDF or MJCF robot.yaml is refused
with a pointer to :func:`parallel_dyn.importers.load_robot`, the one loader that reads
every format). ``load_robot(name_or_path)`` accepts a name on the robot search path
(:mod:`parallel_dyn.importers.search_path`) or a path to a folder (or to its
robot.yaml). Every problem found is reported at once in a
:class:`RobotDescriptionError`; ``check_robot`` returns them as a list.

robot.yaml, schema 1 (SI units; see docs/robot-format.md)::

    schema: 1
    urdf: robot.urdf
    gravity: [0, 0, 0]
    loops:
      - {name: C1, frame_a: tip1, frame_b: P, type: planar_point, normal: [0, 0, 1]}
    actuation: {redundant: [A1, A2, A3], non_redundant: [A1, A2]}
    passive_joints: [B1, B2, B3]
    end_effector: {frame: P, coordinates: [x, y]}
    working_modes: {paper: {configuration: {A1: -0.63, ...}, task: [0, 0]}}
    limits: {A1: {effort: 2.0}}
    friction: {A1: {viscous: 0.02, coulomb: 0.01, offset: 0.0}, B1: {viscous: 0.001}}
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..model.closures import CLOSURE_TYPES, ClosureFrames, LoopConstraints, closure_type
from ..errors import ParallelDynError, RobotDescriptionError, UnknownNameError, URDFParseError
from ..kernels.settings import KernelsUnavailableError
from ..model.robot import ParallelRobot, WorkingMode
from ..model.tasks import TASK_COORDINATES, TaskMap
from ..tolerances import numerical_rank
from .search_path import builtin_robots, find_robot_folder, missing_description
from .registry import robot_yaml_format  # noqa: F401  (re-exported: it was defined here)
from .search_path import robots_dir  # noqa: F401  (re-exported: robots_dir was defined here)
from .spec_values import analytic_problems, joint_coordinates, task_reference, urdf_effort_limits
from .urdf_check import CapturedText, build_checked_model, captured_stderr, check_urdf  # noqa: F401
from ..validation import BOUNDS, require_path
from .robot_yaml import read_robot_yaml
from ..kinematics.solvers import assemble, constraint_jacobian, solve_task
from .mode_checks import working_mode_notes
from ..units import EFFORT_UNITS, joint_kind
from ..model.analytic import ANALYTIC_TYPES
from ..kinematics.branches import branch_problems, branch_spec_problems
from ..model.friction import friction_from_values, friction_problems

SCHEMA_VERSION = 1
_KNOWN_KEYS = {"schema", "name", "description", "source", "license", "urdf", "gravity",
               "loops", "actuation", "passive_joints", "end_effector", "working_modes",
               "limits", "analytic_ik", "meshes", "friction"}


def resolve_robot_path(name_or_path: str | Path) -> Path:
    """The robot folder for a name on the search path or a path; raises with the valid names.

    A folder without robot.yaml, or a URDF file, is refused with what to add
    (:func:`~parallel_dyn.importers.search_path.missing_description`).
    """
    p = require_path("robot", name_or_path)
    if p.is_file() and p.suffix in (".yaml", ".yml"):
        return p.parent
    if p.is_file() and p.suffix.lower() == ".urdf":
        raise missing_description(p)
    if p.is_dir():
        if not (p / "robot.yaml").is_file():
            raise missing_description(p)
        return p
    cand = find_robot_folder(str(name_or_path))
    if cand is not None:
        return cand
    raise UnknownNameError("robot", str(name_or_path), builtin_robots(),
                           where="robots/ (or give a path to a robot folder)")


def read_description(name_or_path: str | Path) -> tuple[Path, dict]:
    """The robot folder of a name or path (:func:`resolve_robot_path`) and its parsed
    robot.yaml: the first step of every folder load, whatever the format."""
    folder = resolve_robot_path(name_or_path)
    return folder, read_yaml(folder / "robot.yaml")


def read_yaml(path: Path) -> dict:
    """A robot.yaml as a dict (:func:`parallel_dyn.importers.robot_yaml.read_robot_yaml`:
    duplicate keys, alias bombs, deep nesting and oversized files refused)."""
    return read_robot_yaml(path)


def build_tree_model(urdf: Path) -> pin.Model:
    """Pinocchio model of a URDF open tree, with every URDF problem named: the file as
    written, then the model as built against it (:mod:`.urdf_check`)."""
    return build_checked_model(urdf)


def _frame_names(model: pin.Model) -> list[str]:
    return [f.name for f in model.frames]


def _vec(value, n: int, kind: str = "length") -> np.ndarray | None:
    """n finite numbers within the plausible magnitude of ``kind`` (validation.BOUNDS)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
    ok = arr.shape == (n,) and np.all(np.isfinite(arr)) and np.all(np.abs(arr) <= BOUNDS[kind])
    return arr if ok else None


def _list_str(value) -> list[str] | None:
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return list(value)
    return None


def parse_spec(spec: dict, model: pin.Model, source: str) -> tuple[dict, list[str]]:
    """Validate a schema-1 robot.yaml dict against a tree model.

    Returns:
        (parts, problems): parts holds the validated pieces (only meaningful when
        problems is empty).
    """
    problems: list[str] = []
    parts: dict = {}
    frames = _frame_names(model)
    joints = list(model.names[1:])
    one_dof = {n for n in joints if model.joints[model.getJointId(n)].nv == 1}

    unknown = sorted(set(spec) - _KNOWN_KEYS)
    if unknown:
        problems.append(f"unknown keys {unknown}; valid keys: {sorted(_KNOWN_KEYS)}")
    if spec.get("schema") != SCHEMA_VERSION:
        problems.append(f"'schema' is {spec.get('schema')!r}; this version reads schema {SCHEMA_VERSION}")

    g = _vec(spec.get("gravity", [0.0, 0.0, -9.81]), 3, "gravity")
    if g is None:
        problems.append(f"'gravity' must be 3 finite numbers of magnitude at most 1e3 [m/s^2], "
                        f"got {spec.get('gravity')!r}")
    parts["gravity"] = g

    def frame_id(name, where):
        if not isinstance(name, str) or name not in frames:
            problems.append(f"{where}: unknown frame {name!r}; frames: {', '.join(frames)}")
            return None
        return model.getFrameId(name)

    closures = []
    loops = spec.get("loops", [])
    if not isinstance(loops, list):
        problems.append("'loops' must be a list of {name, frame_a, frame_b, type}")
        loops = []
    names_seen = set()
    for k, lp in enumerate(loops):
        where = f"loops[{k}]"
        if not isinstance(lp, dict):
            problems.append(f"{where}: expected a mapping with name, frame_a, frame_b, type")
            continue
        name = lp.get("name", f"loop{k}")
        if not isinstance(name, str):
            problems.append(f"{where}: 'name' must be a string, got {name!r}")
            name = f"loop{k}"
        where = f"loop '{name}'"
        if name in names_seen:
            problems.append(f"{where}: the name is used twice")
        names_seen.add(name)
        try:
            cls = closure_type(lp.get("type"))
        except UnknownNameError:
            cls = None
            problems.append(f"{where}: unknown closure type {lp.get('type')!r}; valid types: "
                            f"{', '.join(CLOSURE_TYPES)}")
        else:
            extra = sorted(set(lp) - {"name", "frame_a", "frame_b", "type"} - set(cls.spec_keys))
            if extra:
                problems.append(f"{where}: unknown key(s) {extra} for a {cls.type_name} closure; "
                                "it takes name, frame_a, frame_b, type"
                                + "".join(f", {key}" for key in cls.spec_keys))
        fa, fb = frame_id(lp.get("frame_a"), where), frame_id(lp.get("frame_b"), where)
        same_body = False
        if fa is not None and fb is not None:
            ja, jb = model.frames[fa].parentJoint, model.frames[fb].parentJoint
            if ja == jb:
                same_body = True
                problems.append(f"{where}: frames '{lp['frame_a']}' and '{lp['frame_b']}' are on "
                                f"the same body (joint '{model.names[ja]}'): a loop must join two bodies")
        if cls is not None:
            common = ClosureFrames(name, lp.get("frame_a"), lp.get("frame_b"), fa, fb,
                                   None if fa is None else model.frames[fa].parentJoint,
                                   None if fb is None else model.frames[fb].parentJoint)
            closure, found = cls.from_spec(lp, common)
            problems += found
            if closure is not None and fa is not None and fb is not None and not same_body:
                closures.append(closure)
    parts["loops"] = LoopConstraints(closures)

    act = spec.get("actuation")
    sets: dict[str, tuple[str, ...]] = {}
    if not isinstance(act, dict) or not act:
        problems.append("'actuation' must map set names to lists of joint names, e.g. "
                        "{non_redundant: [A1, A2]}")
    else:
        for sname, js in act.items():
            lst = _list_str(js)
            if not lst:
                problems.append(f"actuation set '{sname}' must be a non-empty list of joint names")
                continue
            for j in lst:
                if j not in joints:
                    problems.append(f"actuation set '{sname}': unknown joint '{j}'; joints: "
                                    f"{', '.join(joints)}")
                elif j not in one_dof:
                    problems.append(f"actuation set '{sname}': joint '{j}' has "
                                    f"{model.joints[model.getJointId(j)].nv} dofs; actuated "
                                    "joints must have one")
            if len(set(lst)) != len(lst):
                problems.append(f"actuation set '{sname}' names a joint twice")
            sets[sname] = tuple(lst)
    parts["actuation_sets"] = sets

    passive = _list_str(spec.get("passive_joints", []))
    if passive is None:
        problems.append("'passive_joints' must be a list of joint names")
        passive = []
    for j in passive:
        if j not in joints:
            problems.append(f"passive_joints: unknown joint '{j}'; joints: {', '.join(joints)}")
    if not passive:
        actuated = {j for s in sets.values() for j in s}
        passive = [j for j in joints if j not in actuated]
    parts["passive_joints"] = tuple(passive)

    ee = spec.get("end_effector")
    task = None
    if not isinstance(ee, dict):
        problems.append("'end_effector' must be {frame: NAME, coordinates: [x, y, ...]}")
    else:
        fid = frame_id(ee.get("frame"), "end_effector")
        coords = _list_str(ee.get("coordinates"))
        if not coords:
            problems.append(f"end_effector.coordinates must be a non-empty list of "
                            f"{', '.join(TASK_COORDINATES)}")
        else:
            bad = [c for c in coords if c not in TASK_COORDINATES]
            if bad:
                problems.append(f"end_effector.coordinates: unknown coordinate(s) {bad}; the "
                                f"frame has: {', '.join(TASK_COORDINATES)}")
            elif len(set(coords)) != len(coords):
                problems.append("end_effector.coordinates names a coordinate twice")
            elif fid is not None:
                task = TaskMap(ee["frame"], fid, coords,
                               task_reference(ee.get("reference"), problems))
    parts["task"] = task

    modes = {}
    wm = spec.get("working_modes") or {"neutral": {"configuration": {}}}
    if not isinstance(wm, dict):
        problems.append("'working_modes' must map names to {configuration: {joint: value}}")
        wm = {}
    for mname, m in wm.items():
        cfg = (m or {}).get("configuration", {}) if isinstance(m, dict) else None
        if not isinstance(cfg, dict):
            problems.append(f"working mode '{mname}': 'configuration' must map joints to values")
            continue
        q = pin.neutral(model)
        for j, val in cfg.items():
            if j not in joints:
                problems.append(f"working mode '{mname}': unknown joint '{j}'; joints: "
                                f"{', '.join(joints)}")
                continue
            jm = model.joints[model.getJointId(j)]
            vals = joint_coordinates(jm, val)
            if isinstance(vals, str):
                problems.append(f"working mode '{mname}': joint '{j}' {vals}")
                continue
            q[jm.idx_q: jm.idx_q + jm.nq] = vals
        tsk = m.get("task") if isinstance(m, dict) else None
        if tsk is not None and task is not None and _vec(tsk, task.size) is None:
            problems.append(f"working mode '{mname}': 'task' must be {task.size} finite numbers "
                            "of magnitude at most 1e4 [m or rad]")
            tsk = None
        branch = m.get("branch") if isinstance(m, dict) else None
        if branch is not None:
            more = branch_spec_problems(branch, joints, f"working mode '{mname}'")
            problems += more
            branch = None if more else branch
        modes[mname] = WorkingMode(mname, q, None if tsk is None else np.asarray(tsk, float),
                                   guess=q.copy() if cfg else None, branch=branch)
    parts["working_modes"] = modes

    # URDF effort limits of the actuated joints are the defaults (a <limit effort="E">
    # gives -E..E; no <limit>, or effort 0 -- URDF's "unspecified" -- gives none);
    # robot.yaml's limits replace them joint by joint
    limits = urdf_effort_limits(model, {j for s in sets.values() for j in s} & one_dof)
    parts["limit_sources"] = {j: "urdf" for j in limits}
    lim = spec.get("limits") or {}
    if not isinstance(lim, dict):
        problems.append("'limits' must map joints to {effort: E} or {lower: L, upper: U} [N*m for a "
                        "revolute joint, N for a prismatic one]")
        lim = {}
    actuated = {j for s in sets.values() for j in s}
    for j, l in lim.items():
        if j not in actuated:
            problems.append(f"limits: '{j}' is not an actuated joint; actuated: {', '.join(sorted(actuated))}")
            continue
        if not isinstance(l, dict):
            problems.append(f"limits of '{j}' must be {{effort: E}} or {{lower: L, upper: U}}")
            continue
        try:
            if "effort" in l:
                e = float(l["effort"])
                lo, hi = -e, e
            else:
                lo, hi = float(l["lower"]), float(l["upper"])
        except (KeyError, TypeError, ValueError, OverflowError):
            problems.append(f"limits of '{j}': give effort, or lower and upper, as numbers "
                            f"[{_effort_unit(model, j)}]")
            continue
        if not lo < hi:
            problems.append(f"limits of '{j}': lower {lo} must be below upper {hi}")
        limits[j] = (lo, hi)
        parts["limit_sources"][j] = "robot.yaml"
    parts["limits"] = limits

    an = spec.get("analytic_ik")
    if an is not None:
        if not isinstance(an, dict) or an.get("type") not in ANALYTIC_TYPES:
            problems.append(f"analytic_ik.type must be one of {ANALYTIC_TYPES}")
        else:
            problems += analytic_problems(an, joints)
            unbounded = [j for ch in an.get("chains") or [] if isinstance(ch, dict)
                         for j in (ch.get("proximal"), ch.get("distal"))
                         if j in joints and model.joints[model.getJointId(j)].nq != 1]
            if unbounded:
                problems.append(f"analytic_ik: joint(s) {unbounded} are continuous; the closed "
                                "form writes angles into one coordinate: declare them revolute "
                                "(with limits) or remove analytic_ik")
    parts["analytic_ik"] = an
    more = friction_problems(spec.get("friction"), model, actuated)
    problems += more
    parts["friction"] = None if more else friction_from_values(model, spec.get("friction") or {})
    return parts, problems


def check_mobility(robot: ParallelRobot) -> list[str]:
    """Problems of mobility and actuation, found at every assembled working mode."""
    return assemble_working_modes(robot)[1]


def assemble_working_modes(robot: ParallelRobot) -> tuple[ParallelRobot, list[str]]:
    """Assemble every working mode and check mobility and actuation there.

    Returns:
        (the robot with each working mode's guess replaced by its assembled
        configuration — a new robot, the argument is unchanged —, the problems found).
    """
    problems = []
    modes = dict(robot.working_modes)
    for mode in robot.working_modes.values():
        problems += robot.loops.geometry_problems(
            robot.model, robot.data, mode.q_guess,
            f"working mode '{mode.name}''s starting configuration")
        try:
            if mode.task is not None:
                q = solve_task(robot, mode.task, mode.q_guess)
            else:
                q = assemble(robot, mode.q_guess)
        except KernelsUnavailableError:
            raise  # a setting ($PARALLEL_DYN_KERNELS), not a property of this robot
        except ParallelDynError as exc:
            problems.append(f"working mode '{mode.name}' does not assemble: {exc}")
            continue
        K = constraint_jacobian(robot, q)
        sv = np.linalg.svd(K, compute_uv=False) if K.size else np.zeros(0)
        rank = numerical_rank(sv, max(sv.max(initial=0), 1.0))
        if rank < K.shape[0]:
            problems.append(f"the loop closures have {K.shape[0]} rows but rank {rank} at working "
                            f"mode '{mode.name}': use closure types whose rows are independent "
                            f"(e.g. planar_point instead of point for a planar loop)")
        mobility = robot.model.nv - rank
        if mobility != robot.task.size:
            problems.append(f"the mechanism has mobility {mobility} but the end effector has "
                            f"{robot.task.size} coordinates {robot.task.coordinates}: name "
                            f"{mobility} coordinates")
        for sname, js in robot.actuation_sets.items():
            if len(js) < mobility:
                problems.append(f"actuation set '{sname}' has {len(js)} actuators, fewer than the "
                                f"mobility {mobility}: the mechanism cannot be driven")
        if mode.branch and mode.guess is not None:
            problems += branch_problems(robot, mode.name, mode.branch, mode.guess, q)
        modes[mode.name] = dataclasses.replace(mode, q_guess=q)
    notes = {}
    if not problems:
        notes = {name: n for name, m in modes.items()
                 if (n := working_mode_notes(robot, name, m.q_guess))}
    # the same finding at several modes, once
    return (dataclasses.replace(robot, working_modes=modes,
                                meta={**robot.meta, "working_mode_notes": notes}),
            list(dict.fromkeys(problems)))


def check_robot(name_or_path: str | Path) -> list[str]:
    """Every problem of a robot folder, as a list of lines (empty when valid)."""
    try:
        load_robot(name_or_path)
    except RobotDescriptionError as exc:
        return exc.problems
    except ParallelDynError as exc:
        return [str(exc)]
    return []


def load_robot(name_or_path: str | Path) -> ParallelRobot:
    """Load a robot folder into a validated :class:`ParallelRobot`.

    Args:
        name_or_path: built-in robot name (see :func:`builtin_robots`) or a folder path.
    Raises:
        RobotDescriptionError: listing every problem found.
        UnknownNameError: no such built-in robot (the valid names are listed).
    """
    folder, spec = read_description(name_or_path)
    fmt = robot_yaml_format(spec)
    if fmt != "native":
        raise RobotDescriptionError(str(folder), [
            f"robot.yaml describes a {fmt} robot, not a schema-1 one: load it with "
            "parallel_dyn.importers.load_robot"])
    return load_native(folder, spec)


def load_native(folder: Path, spec: dict) -> ParallelRobot:
    """The robot of a schema-1 folder and its parsed robot.yaml (the importer entry's
    reader): the URDF checked and built, then :func:`robot_from_spec`."""
    urdf_name = spec.get("urdf", "robot.urdf")
    urdf = folder / str(urdf_name)
    if not urdf.is_file():
        raise RobotDescriptionError(str(folder), [f"URDF file '{urdf_name}' not found in {folder}"])
    return robot_from_spec(spec, build_tree_model(urdf), source=str(folder), folder=folder)


def robot_from_spec(spec: dict, model: pin.Model, *, source: str,
                    folder: Path | None = None) -> ParallelRobot:
    """A validated robot of a schema-1 robot.yaml dict and its Pinocchio tree model: the
    steps every schema-1 robot goes through, from a folder or in memory (design studies).

    Args:
        spec: the robot.yaml dict; model: the open tree (its gravity is set here);
        source: what the messages name (the folder); folder: the robot folder, if any
            (the default name is its name, else ``source``).
    Raises:
        RobotDescriptionError: every problem of the description or of its working modes.
    """
    parts, problems = parse_spec(spec, model, source)
    if problems:
        raise RobotDescriptionError(source, problems)
    model.gravity = pin.Motion(parts["gravity"], np.zeros(3))
    robot = ParallelRobot(
        name=str(spec.get("name", folder.name if folder is not None else source)), model=model,
        loops=parts["loops"], actuation_sets=parts["actuation_sets"],
        passive_joints=parts["passive_joints"], task=parts["task"],
        working_modes=parts["working_modes"], limits=parts["limits"],
        analytic_ik=parts["analytic_ik"], folder=folder, friction=parts["friction"],
        meta={**{k: spec.get(k, "") for k in ("description", "source", "license")},
              "limit_sources": parts["limit_sources"]},
    )
    robot, problems = assemble_working_modes(robot)
    if problems:
        raise RobotDescriptionError(source, problems)
    return robot


def _effort_unit(model, joint: str) -> str:
    """'N*m' (revolute) or 'N' (prismatic) for a joint of the model, 'N*m or N' otherwise."""
    if not model.existJointName(joint):
        return "N*m or N"
    return EFFORT_UNITS.get(joint_kind(model.joints[model.getJointId(joint)].shortname()),
                            "N*m or N")
