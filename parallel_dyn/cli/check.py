"""``parallel-dyn check PATH``: validate a robot and print every problem found.

PATH is a robot folder (schema-1 robot.yaml or a Gepetto robot.yaml), an MJCF
file, or a catalog name. Every problem of the description is listed, not only the
first: when robot.yaml has errors, the loops, actuation sets and working modes
that are valid are still assembled to report mobility and actuation problems too.
A valid robot then goes through the physics smoke checks (``--no-physics`` skips
them): loop residual after assembly, closure / task Jacobians and drift against
finite differences, and the inverse-then-forward dynamics round trip on a small
motion of the actuated joints. Exit status: 0 valid; 3 problems found (the check ran,
its verdict is negative); 2 a user error (PATH is neither a file, a folder nor a
catalog name).
"""
from __future__ import annotations

#: Bounds of the physics smoke checks: assembly residual [m, rad]; finite-difference
#: agreement (h = 1e-6, central) [-]; round trip relative error [-].
RESIDUAL_BOUND = 1e-10
FD_BOUND = 1e-6
ROUND_TRIP_BOUND = 1e-8


def add_parser(sub):
    p = sub.add_parser("check", help="validate a robot folder and list every problem found",
                       description="Validate a robot (folder, MJCF file or catalog name), list "
                                   "every problem, then run the physics smoke checks. Exit "
                                   "status 0 valid, 3 problems found, 2 unknown PATH.")
    p.add_argument("path", help="a robot folder (robot.urdf + robot.yaml), an MJCF .xml file, "
                                "a built-in or catalog name")
    p.add_argument("--no-physics", action="store_true",
                   help="skip the assembly / finite-difference / round-trip checks")
    return p


def partial_problems(folder) -> tuple[list[str], list[str]]:
    """Mobility and actuation problems of a schema-1 folder whose robot.yaml has errors.

    When every loop is valid, the valid parts (loops, actuation sets, working modes)
    are assembled with a placeholder task if the declared one is invalid; problems
    about the task's size are kept only when the declared coordinates were valid.
    With an invalid loop the mobility is unknown: a note says so.

    Returns:
        (problems, notes).
    """
    from pathlib import Path

    import numpy as np

    from ..description import _read_yaml, build_tree_model, check_mobility, parse_spec
    from ..errors import ParallelDynError
    from ..robot import ParallelRobot, WorkingMode
    from ..task import TaskMap
    folder = Path(folder)
    try:
        spec = _read_yaml(folder / "robot.yaml")
        if "closed_loop" in spec:
            return [], []
        model = build_tree_model(folder / str(spec.get("urdf", "robot.urdf")))
    except ParallelDynError:
        return [], []
    parts, _ = parse_spec(spec, model, str(folder))
    declared = spec.get("loops") if isinstance(spec.get("loops"), list) else []
    if len(parts["loops"].closures) < len(declared):
        return [], ["mobility and actuation are checked once every loop is valid"]
    sets = parts.get("actuation_sets") or {}
    if not sets or not parts.get("working_modes"):
        return [], []
    task = parts.get("task")
    placeholder = task is None
    if placeholder:
        task = TaskMap(model.frames[-1].name, model.nframes - 1, ["x"])
    modes = {k: WorkingMode(k, m.q_guess, None) for k, m in parts["working_modes"].items()}
    g = parts.get("gravity")
    robot = ParallelRobot("partial", model, parts["loops"], sets, tuple(parts["passive_joints"]),
                          task, modes)
    if g is not None:
        import pinocchio as pin
        model.gravity = pin.Motion(np.asarray(g, float), np.zeros(3))
    try:
        found = check_mobility(robot)
    except ParallelDynError as exc:
        return [str(exc)], []
    if placeholder:
        found = [p for p in found if "end effector has" not in p]
    return found, []


def physics_problems(robot) -> tuple[list[str], dict]:
    """Run the smoke checks on a loaded robot: (problems, measured values)."""
    from ..catalog import _start_configuration, actuated_motion, jacobian_errors, round_trip
    from ..errors import ParallelDynError
    from ..kinematics import loop_residual
    from ..pipeline import inverse_dynamics
    problems: list[str] = []
    out: dict = {}
    try:
        q = _start_configuration(robot, None)
        out["assembly_residual"] = float(abs(loop_residual(robot, q)).max(initial=0.0))
        motion = actuated_motion(robot, amplitude=0.02, samples=7)
        out["finite_differences"] = jacobian_errors(robot, motion.q[3], motion.v[3])
        res = inverse_dynamics(robot, motion, "non-redundant",
                               actuation=robot.actuation_name("non_redundant"))
        rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
        out["round_trip"] = {"acceleration": rt.acceleration, "loop_forces": rt.loop_forces}
    except ParallelDynError as exc:
        return [f"physics: {exc}"], out
    if out["assembly_residual"] >= RESIDUAL_BOUND:
        problems.append(f"physics: loop residual after assembly {out['assembly_residual']:.2e} "
                        f">= {RESIDUAL_BOUND:g}")
    for k, v in out["finite_differences"].items():
        if not v < FD_BOUND:
            problems.append(f"physics: {k} differs from finite differences by {v:.2e} "
                            f"(relative) >= {FD_BOUND:g}")
    for k, v in out["round_trip"].items():
        if not v < ROUND_TRIP_BOUND:
            problems.append(f"physics: inverse-then-forward round trip of the {k.replace('_', ' ')} "
                            f"is off by {v:.2e} (relative) >= {ROUND_TRIP_BOUND:g}")
    return problems, out


def run(args) -> int:
    import sys
    import warnings
    from pathlib import Path

    from ..catalog import resolve
    from ..errors import ParallelDynError, RobotDescriptionError, UnknownNameError
    problems: list[str] = []
    partial_notes: list[str] = []
    robot = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            robot = resolve(args.path)
        except RobotDescriptionError as exc:
            problems = list(exc.problems)
            if Path(args.path).is_dir():
                more, later = partial_problems(args.path)
                problems += [p for p in more if p not in problems]
                partial_notes = later
        except UnknownNameError as exc:
            if exc.kind in ("robot", "catalog robot") and exc.name == str(args.path):
                raise  # nothing to check: a user error (exit 2)
            problems = [str(exc)]
        except ParallelDynError as exc:
            problems = [str(exc)]
    notes = [str(w.message) for w in caught] + partial_notes
    measured: dict = {}
    if robot is not None and not args.no_physics:
        more, measured = physics_problems(robot)
        problems += more
    for n in notes:
        print(f"{args.path}: note: {n}", file=sys.stderr)
    if problems:
        print(f"{args.path}: {len(problems)} problem(s)", file=sys.stderr)
        for p in problems:
            print(f"  - {p}", file=sys.stderr)
        return 3  # the check ran, its verdict is negative
    s = robot.summary()
    print(f"{args.path}: valid; dof {s['dof']}, {s['loops']} loop(s) ({s['constraint_rows']} rows), "
          f"actuation sets {s['actuation_sets']}")
    if measured:
        fd = measured["finite_differences"]
        rt = measured["round_trip"]
        print(f"  physics: assembly residual {measured['assembly_residual']:.1e}; finite "
              f"differences K {fd['K']:.1e}, task {fd['task']:.1e}, drift {fd['drift']:.1e}; "
              f"round trip {rt['acceleration']:.1e} (accelerations), "
              f"{rt['loop_forces']:.1e} (loop forces)")
    return 0
