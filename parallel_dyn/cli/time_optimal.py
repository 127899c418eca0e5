"""``parallel-dyn time-optimal ROBOT --path SPEC -o DIR``: the fastest motion along a path."""
from __future__ import annotations

from pathlib import Path

from ._common import (add_json_argument, add_output_argument, add_torque_limit_argument,
                      add_working_mode_argument, emit_output_json, info, parse_limits,
                      replay_command, robot_command_parser, torque_limits)

PATH_HELP = ("the geometric path: a trajectory builder (circle:size=0.2, spiral, line, joints, "
             "...) or a CSV file of docs/trajectories.md; its time law is dropped, only the "
             "geometry and its parameterisation are kept (see docs/time-optimal.md)")


def add_parser(sub):
    from ..dynamics.distribution import OBJECTIVES
    from ..dynamics.time_optimal import DEFAULT_GRID
    p = robot_command_parser(
        sub, "time-optimal", help="the fastest motion along a path within the "
                                  "actuators' limits (TOPP-RA, redundancy used)",
        description="Time-optimal path parameterisation of ROBOT along a path "
                    "under torque, rate and passive-force limits; the free "
                    "torques of a redundant set are decision variables.")
    p.add_argument("--path", required=True, help=PATH_HELP)
    p.add_argument("--grid", type=int, default=DEFAULT_GRID,
                   help=f"grid points along the path (default {DEFAULT_GRID}; a builder's "
                        "samples, a CSV resampled)")
    add_torque_limit_argument(p)
    p.add_argument("--velocity-limit", action="append", default=[], metavar="VALUE|NAME=VALUE",
                   help="actuated joint rate limit [rad/s or m/s], same forms")
    p.add_argument("--passive-force-limit", action="append", default=[], metavar="VALUE|NAME=VALUE",
                   help="passive joint force limit [N] on each world component, same forms "
                        "(VALUE: every passive joint)")
    p.add_argument("--task-speed-limit", type=float, metavar="V",
                   help="bound on every task coordinate's speed |x_dot| [m/s or rad/s]")
    p.add_argument("--task-acceleration-limit", type=float, metavar="A",
                   help="bound on every task coordinate's acceleration |x_ddot| [m/s^2 or rad/s^2]")
    p.add_argument("--start-speed", type=float, default=0.0, metavar="SD",
                   help="path speed ds/dt at the start [1/s] (default 0: at rest)")
    p.add_argument("--end-speed", type=float, default=0.0, metavar="SD",
                   help="path speed ds/dt at the end [1/s] (default 0: at rest)")
    p.add_argument("--samples-per-interval", type=int, default=None, metavar="M",
                   help="samples of the timed motion per grid interval written to "
                        "trajectory.csv and the torque files (default 4, 1 for a joint path: "
                        "the grid points only); every sample within the limits")
    p.add_argument("--trust-derivatives", action="store_true",
                   help="use a CSV path's velocities and accelerations without checking them")
    p.add_argument("--actuation", help="actuation set (default: the redundant set if any)")
    p.add_argument("--distribution", choices=OBJECTIVES, default=None,
                   help="mode that picks the torques on the timed motion (default min-force; "
                        "min-norm for a robot without passive joints)")
    add_working_mode_argument(p)
    p.add_argument("--compare-actuation", action="store_true",
                   help="also run every actuation set on the same path and limits: "
                        "compare_actuation.csv and .png")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no status line on stderr")
    add_output_argument(p)
    add_json_argument(p, "summary.json's content")
    return p


def _solve(robot, args, set_name: str, samples: int = 1):
    from ..dynamics.time_optimal import time_optimal
    joints = robot.actuation(set_name)
    known = list(dict.fromkeys(j for s in robot.actuation_sets.values() for j in s))
    tl = torque_limits(robot, args.torque_limit, joints)
    vl = parse_limits(args.velocity_limit, joints, "velocity-limit", "rad/s or m/s", known)
    fl = parse_limits(args.passive_force_limit, robot.passive_joints, "passive-force-limit", "N")
    return time_optimal(robot, args.path, grid=args.grid, actuation=set_name,
                        distribution=args.distribution,
                        torque_limits=tl or None,
                        velocity_limits=vl, force_limits=fl, working_mode=args.working_mode,
                        trust_derivatives=args.trust_derivatives,
                        task_speed_limit=args.task_speed_limit,
                        task_acceleration_limit=args.task_acceleration_limit,
                        sd_start=args.start_speed, sd_end=args.end_speed,
                        samples_per_interval=samples)


def _passes_derivative_check(result, robot) -> bool:
    """Whether trajectory.csv (written at full precision) passes the CSV reader's
    derivative check: it does unless the path's own geometry is not smooth between two
    grid points (docs/trajectories.md), and then the replay needs --trust-derivatives."""
    from ..errors import TrajectoryError
    from ..trajectories.base import TaskTrajectory
    from ..trajectories.files import check_derivatives
    tr = result.trajectory
    try:
        check_derivatives("trajectory.csv", TaskTrajectory(tr.t, tr.x, tr.x_dot, tr.x_ddot,
                                                           tuple(robot.task.coordinates)))
    except TrajectoryError:
        return False
    return True


def run(args) -> int:
    from ..dynamics.pipeline import resolve_actuation
    from ..fileio import check_output_directory, output_directory
    from ..importers import load_robot
    from ..report.time_optimal import write_comparison, write_time_optimal
    check_output_directory(args.output)
    robot = load_robot(args.robot)
    objective = args.distribution or ("min-force" if robot.passive_joints else "min-norm")
    main_set = resolve_actuation(robot, objective, args.actuation)
    result = _solve(robot, args, main_set, args.samples_per_interval)
    durations = {main_set: result.duration}
    if args.compare_actuation:
        for name in robot.actuation_sets:
            if name != main_set:
                durations[name] = _solve(robot, args, name).duration
    checked = _passes_derivative_check(result, robot)
    replay = replay_command(args, main_set, result.objective,
                            str(Path(args.output) / "trajectory.csv"),
                            trust_derivatives=not checked)
    extra = {"torque_limit_options": list(args.torque_limit), "replay_command": replay,
             "trajectory_passes_derivative_check": checked}
    if args.compare_actuation:
        extra["compare_actuation_s"] = durations
    with output_directory(args.output) as stage:
        content = write_time_optimal(result, stage, robot, plots=not args.no_plots, extra=extra)
        if args.compare_actuation:
            write_comparison(durations, stage, plots=not args.no_plots)
    if not args.quiet:
        info(f"duration {result.duration:.6g} s on {len(result.s)} grid points "
             f"(actuation '{main_set}'); wrote trajectory.csv, torques.csv, joint_forces.csv, "
             f"open_loop_torques.csv, time_law.csv, summary.json to {Path(args.output)}")
        if args.compare_actuation:
            info("  " + ", ".join(f"{k}: {v:.6g} s" for k, v in durations.items()))
        info(f"replay: {replay}")
        info(f"open loop: parallel-dyn simulate {robot.name} --torques "
             f"{Path(args.output) / 'open_loop_torques.csv'} --trajectory "
             f"{Path(args.output) / 'trajectory.csv'} -o SIM_DIR")
    emit_output_json(args, content)
    return 0
