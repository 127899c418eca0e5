"""``parallel-dyn workspace ROBOT -o DIR``: reachability and singularity maps of any robot.

Writes ``workspace.csv`` (one row per grid point: the two axes, reachable, the
type I measure, and per actuation set the type II measure, its determinant and the
conditioning index), ``workspace.png`` (one panel per actuation set, type II
singular curves in red) and ``workspace.json`` (a summary; printed on stdout with --json).

The options are checked before any computation (exit status 2 with one message):
two different task coordinates for ``--axes``; finite ranges with MIN < MAX;
``--fixed`` only for coordinates that are not mapped, each once, with a finite value.
A reachable set that touches a side of the sampled range is cut there: a warning
line on stderr names the side and suggests a wider --u-range / --v-range, and
workspace.json lists the sides under ``cut_by_range`` (exit status 0).
A slice where no grid point is reachable is written as usual, with a warning line on
stderr and exit status 3 (the command ran, its verdict is negative): the slice or the
ranges most likely miss the workspace of the working mode.
"""
from __future__ import annotations


from ._common import (add_json_argument, add_output_argument, add_quiet_argument,
                      add_working_mode_argument, emit_output_json, robot_command_parser)


def add_parser(sub):
    p = robot_command_parser(
        sub, "workspace", help="workspace, type I/II singularity and conditioning maps of a robot",
        description="Sample a 2-D slice of ROBOT's task space (the working mode's branch, by "
                    "continuation) and map reachability, type I / type II measures and the "
                    "conditioning index of every actuation set.")
    add_output_argument(p)
    add_json_argument(p, "workspace.json's content")
    add_quiet_argument(p)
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
    add_working_mode_argument(p)
    p.add_argument("--svg", action="store_true", help="also write workspace.svg")
    p.epilog = ("Exit status: 0 success; 2 bad input (nothing written); 3 no grid point of "
                "the slice is reachable (files written, warning on stderr).")
    return p


def _parse_axes(axes, coords) -> tuple[str, str]:
    """The two mapped coordinates (default: the first two); ParallelDynError otherwise."""
    from ..errors import ParallelDynError
    if axes is None:
        if len(coords) < 2:
            raise ParallelDynError(f"a workspace map needs two task coordinates; this robot's "
                                   f"task has {list(coords)}")
        return tuple(coords[:2])
    if any(a not in coords for a in axes):
        raise ParallelDynError(f"--axes: workspace axes must be two of the task coordinates "
                               f"{list(coords)}, got {list(axes)}")
    if axes[0] == axes[1]:
        raise ParallelDynError(f"--axes: the two axes must be different task coordinates, got "
                               f"{axes[0]!r} twice; valid: {', '.join(coords)}")
    return tuple(axes)


def _check_range(option: str, value):
    """(min, max) of an axis, finite with min < max; None stays None (default range)."""
    import math

    from ..errors import ParallelDynError
    if value is None:
        return None
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParallelDynError(f"{option}: the range must be two finite numbers [m or rad], "
                               f"got {lo!r} {hi!r}")
    if not lo < hi:
        raise ParallelDynError(f"{option}: MIN must be less than MAX, got {lo!r} {hi!r}")
    return (lo, hi)


def _parse_fixed(items, coords, axes=()) -> dict:
    import math

    from ..errors import ParallelDynError
    out = {}
    free = [c for c in coords if c not in axes]
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in coords:
            raise ParallelDynError(f"--fixed {item!r}: expected COORD=VALUE with COORD one of "
                                   f"{', '.join(coords)}, not a mapped axis (fixable here: "
                                   f"{', '.join(free) or 'none'})")
        if name in axes:
            raise ParallelDynError(f"--fixed {item!r}: {name} is a mapped axis (--axes "
                                   f"{' '.join(axes)}), it cannot also be fixed; fixable: "
                                   f"{', '.join(free) or 'none'}")
        if name in out:
            raise ParallelDynError(f"--fixed {item!r}: {name} is fixed twice")
        try:
            out[name] = float(value)
        except ValueError:
            raise ParallelDynError(f"--fixed {item!r}: {value!r} is not a number") from None
        if not math.isfinite(out[name]):
            raise ParallelDynError(f"--fixed {item!r}: the value must be finite [m or rad]")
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
            # sides of the range that the reachable set touches: the map is cut there
            "cut_by_range": wmap.cut_sides(),
            "actuation_sets": sets}


def cut_warnings(summary: dict) -> list[str]:
    """One warning per side of the range that cuts the reachable set, naming the side
    and the option (--u-range / --v-range) with a range half as wide again on that side."""
    from ..units import si_unit
    out = []
    for cut in summary["cut_by_range"]:
        k = summary["axes"].index(cut["axis"])
        option, (lo, hi) = ("--u-range", summary["u_range"]) if k == 0 else \
            ("--v-range", summary["v_range"])
        grow = 0.5 * (hi - lo)
        wider = (lo - grow, hi) if cut["side"] == "min" else (lo, hi + grow)
        unit = si_unit(cut["axis"])
        out.append(f"the reachable set reaches the {'lower' if cut['side'] == 'min' else 'upper'} "
                   f"side of the map, {cut['axis']} = {cut['at']:.6g} {unit} ({cut['points']} "
                   f"grid points on it): the map is cut by its range and the workspace may "
                   f"continue beyond; widen it, e.g. {option} {wider[0]:.6g} {wider[1]:.6g}")
    return out


def run(args) -> int:
    from ..importers import load_robot
    from ..errors import ParallelDynError
    from ..fileio import check_output_directory, output_directory
    from ..report.tables import write_csv, write_json
    from ..kinematics.workspace import workspace_map
    from ..report.plots import plot_workspace
    from ._common import info, progress, quiet
    if args.resolution < 2:
        raise ParallelDynError(f"--resolution must be at least 2, got {args.resolution}")
    check_output_directory(args.output)  # before any work
    u_range = _check_range("--u-range", args.u_range)
    v_range = _check_range("--v-range", args.v_range)
    robot = load_robot(args.robot)
    coords = list(robot.task.coordinates)
    axes = _parse_axes(args.axes, coords)
    fixed = _parse_fixed(args.fixed, coords, axes)
    robot.working_mode(args.working_mode)  # an unknown name fails here, before the work
    n = args.resolution * args.resolution
    from ..resources import check_samples
    check_samples(n, what=f"the workspace grid ({args.resolution} x {args.resolution})")
    with progress("workspace", n, quiet=quiet(args)) as advance:
        wmap = workspace_map(robot, axes=axes, u_range=u_range, v_range=v_range,
                             resolution=args.resolution, fixed=fixed,
                             working_mode=args.working_mode, progress=advance)
    summary = summarize(robot, wmap)
    with output_directory(args.output) as stage:
        write_csv(stage / "workspace.csv", *wmap.table())
        plot_workspace(wmap, stage / "workspace.png", svg=args.svg)
        write_json(stage / "workspace.json", summary)
    info(f"wrote workspace.csv, workspace.png, workspace.json to {args.output}")
    for line in cut_warnings(summary):
        info(f"parallel-dyn workspace: warning: {line}")
    emit_output_json(args, summary)
    if summary["reachable_points"] == 0:
        (u0, u1), (v0, v1) = summary["u_range"], summary["v_range"]
        fixed_text = ", ".join(f"{c} = {x:.6g}" for c, x in summary["fixed"].items()) or "none"
        info(f"parallel-dyn workspace: warning: no grid point of the slice is reachable in "
             f"working mode '{robot.working_mode(args.working_mode).name}' ({axes[0]} in "
             f"[{u0:.6g}, {u1:.6g}], {axes[1]} in [{v0:.6g}, {v1:.6g}], fixed: {fixed_text}); "
             f"check the ranges and --fixed values")
        return 3  # the command ran, its verdict is negative
    return 0
