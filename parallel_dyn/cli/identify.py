"""``parallel-dyn identify ROBOT --data LOG -o DIR [--validate LOG2]``: base parameters,
friction and an identified robot folder from a measured motion (docs/identification.md)."""
from __future__ import annotations

from pathlib import Path

from ._common import (add_json_argument, add_output_argument, add_working_mode_argument,
                      emit_output_json, info, progress, robot_command_parser)


def add_parser(sub):
    from ..identification.logs import DEFAULT_CUTOFF_HZ
    from ..tolerances import EXCITATION_COND_MAX
    p = robot_command_parser(
        sub, "identify", help="dynamic parameters of a robot from a measured motion",
        description="Identify the base inertial parameters and the friction of "
                    "ROBOT from a log of its actuated joint positions and motor "
                    "torques (a CSV with t, <joint>_q, tau_<joint>; or an "
                    "inverse-dynamics or simulate output folder); write "
                    "parameters.csv, friction.csv, summary.json, figures and "
                    "the identified robot folder DIR/robot.")
    p.add_argument("--data", required=True, help="the log: a CSV file or an output folder")
    p.add_argument("--validate", help="a second log: the prediction error on it is reported")
    p.add_argument("--actuation", help="actuation set of the torque columns (default: the set "
                                       "with exactly these joints)")
    p.add_argument("--cutoff", type=float, default=None, metavar="HZ",
                   help=f"cut-off of the zero-phase low-pass filter before differentiation "
                        f"[Hz] (default {DEFAULT_CUTOFF_HZ:g}; used when the log has no "
                        "velocities and accelerations, or with --filter)")
    p.add_argument("--filter", action="store_true",
                   help="filter and differentiate the positions even when the log has rates "
                        "and accelerations")
    p.add_argument("--decimate", type=int, default=None,
                   help="keep every k-th sample (default: 1 with the log's derivatives, else "
                        "2 samples per cut-off period)")
    p.add_argument("--method", choices=("wls", "ols"), default="wls",
                   help="weighted (default) or ordinary least squares")
    p.add_argument("--consistent", action="store_true",
                   help="also the physically consistent estimate (needs cvxpy: pip install "
                        "'parallel-dyn[identification]')")
    p.add_argument("--max-cond", type=float, default=EXCITATION_COND_MAX,
                   help=f"largest accepted condition number of the scaled base regressor "
                        f"(default {EXCITATION_COND_MAX:g})")
    add_working_mode_argument(p)
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    add_output_argument(p)
    add_json_argument(p, "summary.json's content")
    return p


def run(args) -> int:
    from ..errors import InvalidArgumentError
    from ..fileio import check_output_directory, output_directory
    from ..identification.identify import identify
    from ..identification.outputs import write_identification
    from ..importers import load_robot
    inputs = [args.data] + ([args.validate] if args.validate else [])
    check_output_directory(args.output, inputs=inputs)
    if args.decimate is not None and args.decimate < 1:
        raise InvalidArgumentError(f"--decimate must be a positive integer, got {args.decimate}")
    if not args.max_cond > 1:
        raise InvalidArgumentError(f"--max-cond must be a number above 1, got {args.max_cond}")
    robot = load_robot(args.robot)
    with progress("identification", 1):
        result = identify(robot, args.data, validate=args.validate, method=args.method,
                          consistent=args.consistent, max_cond=args.max_cond,
                          actuation=args.actuation, cutoff_hz=args.cutoff,
                          decimate=args.decimate,
                          derivatives="filter" if args.filter else "auto",
                          working_mode=args.working_mode)
    with output_directory(args.output, inputs=inputs) as stage:
        summary = write_identification(result, robot, stage, plots=not args.no_plots)
    info(f"{result.base.rank} base parameters identified (condition number {result.cond:.3g}); "
         f"wrote parameters.csv, friction.csv, summary.json to {Path(args.output)}")
    if summary.get("robot_folder"):
        info(f"robot/: the identified robot folder ({summary['robot_folder_note']})")
    else:
        info(f"no robot/ folder: {summary.get('robot_folder_note')}")
    emit_output_json(args, summary)
    return 0
