"""``parallel-dyn workspace ROBOT -o DIR``: reachability and singularity maps of any robot.

Writes ``workspace.csv`` (one row per grid point: the two axes, reachable, the
type I measure, and per actuation set the type II measure, its determinant and the
conditioning index), ``workspace.png`` (one panel per actuation set, type II
singular curves in red) and ``workspace.json`` (a summary, also printed).
"""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser(
        "workspace", help="workspace, type I/II singularity and conditioning maps of a robot",
        description="Sample a 2-D slice of ROBOT's task space (the working mode's branch, by "
                    "continuation) and map reachability, type I / type II measures and the "
                    "conditioning index of every actuation set.")
    p.add_argument("robot", help="a robot name in robots/, a catalog name (parallel-dyn list) "
                                 "or a path to a robot folder")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--resolution", type=int, default=81, help="grid points per axis (default 81)")
    p.add_argument("--axes", nargs=2, metavar=("U", "V"),
                   help="two task coordinates to map (default: the first two)")
    p.add_argument("--u-range", nargs=2, type=float, metavar=("MIN", "MAX"),
                   help="range of the first axis [m or rad] (default: around the working mode)")
    p.add_argument("--v-range", nargs=2, type=float, metavar=("MIN", "MAX"),
                   help="range of the second axis [m or rad]")
    p.add_argument("--fixed", action="append", default=[], metavar="COORD=VALUE",
                   help="value of another task coordinate on the slice [m or rad]; repeatable "
                        "(default: the working mode's value)")
    p.add_argument("--working-mode", help="working mode name (default: the robot's first)")
    p.add_argument("--svg", action="store_true", help="also write workspace.svg")
    return p


def _parse_fixed(items, coords) -> dict:
    from ..errors import ParallelDynError
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in coords:
            raise ParallelDynError(f"--fixed {item!r}: expected COORD=VALUE with COORD one of "
                                   f"{', '.join(coords)}")
        try:
            out[name] = float(value)
        except ValueError:
            raise ParallelDynError(f"--fixed {item!r}: {value!r} is not a number") from None
    return out


def summarize(robot, wmap) -> dict:
    """The summary of a workspace map (JSON-ready)."""
    import numpy as np
    sets = {}
    for s in wmap.type_II:
        det = wmap.det_II[s]
        finite = det[np.isfinite(det)]
        t2 = wmap.type_II[s][wmap.reachable]
        cond = wmap.conditioning[s][wmap.reachable]
        sets[s] = {
            "actuators": list(robot.actuation(s)),
            "min_type_II": float(t2.min()) if t2.size else None,
            "type_II_sign_change_inside": bool(finite.size and finite.min() < 0 < finite.max()),
            "min_conditioning": float(cond.min()) if cond.size else None,
        }
    du = float(wmap.u[1] - wmap.u[0]) if len(wmap.u) > 1 else 0.0
    dv = float(wmap.v[1] - wmap.v[0]) if len(wmap.v) > 1 else 0.0
    return {"robot": robot.name, "axes": list(wmap.axes), "fixed": dict(wmap.fixed),
            "u_range": [float(wmap.u[0]), float(wmap.u[-1])],
            "v_range": [float(wmap.v[0]), float(wmap.v[-1])],
            "grid": [len(wmap.v), len(wmap.u)],
            "reachable_points": int(wmap.reachable.sum()),
            "reachable_area": float(wmap.reachable.sum() * du * dv),
            "actuation_sets": sets}


def run(args) -> int:
    import json

    from ..catalog import resolve
    from ..errors import ParallelDynError
    from ..fileio import output_directory
    from ..report import write_csv, write_json
    from ..workspace import plot_workspace, workspace_map
    from ._common import info, progress
    if args.resolution < 2:
        raise ParallelDynError(f"--resolution must be at least 2, got {args.resolution}")
    robot = resolve(args.robot)
    fixed = _parse_fixed(args.fixed, robot.task.coordinates)
    n = args.resolution * args.resolution
    with progress("workspace", n) as advance:
        wmap = workspace_map(robot, axes=args.axes, u_range=tuple(args.u_range) if args.u_range
                             else None, v_range=tuple(args.v_range) if args.v_range else None,
                             resolution=args.resolution, fixed=fixed,
                             working_mode=args.working_mode, progress=advance)
    summary = summarize(robot, wmap)
    with output_directory(args.output) as stage:
        write_csv(stage / "workspace.csv", *wmap.table())
        plot_workspace(wmap, stage / "workspace.png", svg=args.svg)
        write_json(stage / "workspace.json", summary)
    info(f"wrote workspace.csv, workspace.png, workspace.json to {args.output}")
    print(json.dumps(summary, indent=2))
    return 0
