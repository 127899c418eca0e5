"""``parallel-dyn check PATH``: validate a robot and print every problem found.

PATH is anything :func:`parallel_dyn.importers.load_robot` reads: a robot folder
(schema-1, Gepetto, or a robot.yaml naming an SDF or MJCF file), an MJCF or SDF
file, or a catalog name; a folder without robot.yaml, or a bare URDF, is a problem
that says what to add. Every problem of the description is listed, not only the
first: when robot.yaml has errors, the loops, actuation sets and working modes
that are valid are still assembled to report mobility and actuation problems too.
A valid robot then goes through the physics smoke checks (``--no-physics`` skips
them): loop residual after assembly, the closure and task Jacobians and drifts
against finite differences of the loop residual and of the task error the solvers
zero (:func:`parallel_dyn.studies.checks.jacobian_errors`), and the inverse-then-forward
dynamics round trip on a small motion of the actuated joints. Exit status: 0 valid;
3 problems found (the check ran, its verdict is negative); 2 a user error (PATH is
neither a file, a folder nor a catalog name).
"""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("check", help="validate a robot folder and list every problem found",
                       description="Validate a robot (folder, MJCF or SDF file, or catalog name), list "
                                   "every problem, then run the physics smoke checks. Exit "
                                   "status 0 valid, 3 problems found, 2 unknown PATH.")
    p.add_argument("path", help="a robot folder (robot.urdf + robot.yaml), an MJCF .xml or SDF "
                                ".sdf file, a built-in or catalog name")
    p.add_argument("--no-physics", action="store_true",
                   help="skip the assembly / finite-difference / round-trip checks")
    return p


def run(args) -> int:
    import sys
    import warnings
    from pathlib import Path

    from ..importers import load_robot
    from ..studies.checks import partial_problems, physics_problems
    from ..errors import ParallelDynError, RobotDescriptionError, UnknownNameError
    problems: list[str] = []
    partial_notes: list[str] = []
    robot = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            robot = load_robot(args.path)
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
    from ..studies.mode_report import jump_notes, mode_lines, mode_reports, task_description
    s = robot.summary()
    print(f"{args.path}: valid; dof {s['dof']}, {s['loops']} loop(s) ({s['constraint_rows']} rows), "
          f"actuation sets {s['actuation_sets']}")
    print(f"  task: {task_description(robot)}")
    for report in mode_reports(robot):
        for line in mode_lines(report):
            print(line)
        for n in jump_notes(report) + list(
                (robot.meta.get("working_mode_notes") or {}).get(report.name, [])):
            print(f"{args.path}: warning: {n}", file=sys.stderr)
    if measured:
        fd = measured["finite_differences"]
        rt = measured["round_trip"]
        print(f"  physics: assembly residual {measured['assembly_residual']:.1e}; finite "
              f"differences K {fd['K']:.1e}, task {fd['task']:.1e}, drift {fd['drift']:.1e}, "
              f"task drift {fd['task_drift']:.1e}; task error at its own coordinates "
              f"{fd['task_zero']:.1e}; "
              f"round trip {rt['acceleration']:.1e} (accelerations), "
              f"{rt['loop_forces']:.1e} (loop forces)")
    return 0
