"""``parallel-dyn inverse-dynamics ROBOT --trajectory FILE.csv --distribution MODE -o DIR``."""
from __future__ import annotations

from pathlib import Path

from ._common import (add_json_argument, add_output_argument, add_quiet_argument,
                      add_torque_limit_argument, add_trajectory_argument, add_working_mode_argument,
                      distribution_limits, info, load_trajectory, progress, quiet,
                      robot_command_parser)


def add_parser(sub):
    from ..dynamics.distribution import OBJECTIVES
    p = robot_command_parser(
        sub, "inverse-dynamics", help="torques and joint forces of any robot along a trajectory",
        description="Closed-loop inverse dynamics of ROBOT along a task trajectory, "
                    "with the actuator torques distributed by ProxSuite.")
    add_trajectory_argument(p)
    p.add_argument("--distribution", required=True, choices=OBJECTIVES)
    p.add_argument("--actuation", help="actuation set name (default: non-redundant set for "
                                       "'non-redundant', the redundant set otherwise)")
    add_working_mode_argument(p)
    add_torque_limit_argument(p, "symmetric torque limit [N*m or N], bounds of the distribution "
                                 "(overriding the robot's limits): VALUE for every actuated "
                                 "joint of the set, V1,V2,... one per joint of the set, or "
                                 "NAME=VALUE (repeatable), as time-optimal takes it")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--allow-singular", action="store_true",
                   help="compute a path that reaches or crosses a singularity of the actuation "
                        "set anyway: a warning, and the samples listed in summary.json "
                        "(singular_samples); by default it is an error naming the samples")
    p.add_argument("--threads", type=int, default=None,
                   help="chunks of samples computed at a time on a thread pool (default: "
                        "$PARALLEL_DYN_THREADS, else the cores available); the results do "
                        "not depend on it")
    p.add_argument("--chunk-size", type=int, default=None,
                   help="samples per chunk (default: $PARALLEL_DYN_CHUNK, else 4096): memory "
                        "grows with the chunk, not with the trajectory; the results do not "
                        "depend on it")
    add_output_argument(p)
    add_json_argument(p, "summary.json's content")
    add_quiet_argument(p)
    return p


def run(args) -> int:
    from ..importers import load_robot
    from ..fileio import check_output_directory, output_directory
    from ..dynamics.chunked import chunk_size, inverse_dynamics_chunked
    from ..errors import InvalidArgumentError
    from ..kernels import default_threads, retain_freed_memory
    from ..report.tables import write_inverse_dynamics
    check_output_directory(args.output)
    retain_freed_memory()  # this process is the command's own (kernels.settings)
    threads = default_threads() if args.threads is None else args.threads
    if threads < 1:
        raise InvalidArgumentError(f"--threads must be a positive integer, got {threads}")
    size = chunk_size(args.chunk_size)
    robot = load_robot(args.robot)
    from ..dynamics.pipeline import resolve_actuation
    limits = distribution_limits(robot, args.torque_limit,
                                 [resolve_actuation(robot, args.distribution, args.actuation)])
    traj = load_trajectory(args, robot)
    with progress("kinematics, inverse dynamics, distribution", len(traj.t),
                  quiet=quiet(args)) as advance:
        result = inverse_dynamics_chunked(robot, traj, args.distribution,
                                          actuation=args.actuation, limits=limits,
                                          working_mode=args.working_mode, progress=advance,
                                          singular="warn" if args.allow_singular else "error",
                                          chunk_size=size, threads=threads)
    with output_directory(args.output) as stage:
        summary = write_inverse_dynamics(result, stage, plots=not args.no_plots, robot=robot)
    info(f"wrote torques.csv, joint_forces.csv, joints.csv, summary.json to {Path(args.output)}")
    if args.json:
        from ._common import emit_json
        emit_json({"output": str(args.output), **(summary or {})})
    return 0
