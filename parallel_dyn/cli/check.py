"""``parallel-dyn check PATH``: validate a robot folder and print every problem."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("check", help="validate a robot folder and list every problem found")
    p.add_argument("path", help="a robot folder (robot.urdf + robot.yaml) or a built-in name")
    return p


def run(args) -> int:
    import sys

    from ..description import check_robot, load_robot
    problems = check_robot(args.path)
    if problems:
        print(f"{args.path}: {len(problems)} problem(s)", file=sys.stderr)
        for p in problems:
            print(f"  - {p}", file=sys.stderr)
        return 1
    r = load_robot(args.path)
    s = r.summary()
    print(f"{args.path}: valid; dof {s['dof']}, {s['loops']} loop(s) ({s['constraint_rows']} rows), "
          f"actuation sets {s['actuation_sets']}")
    return 0
