"""``parallel-dyn verify ROBOT --trajectory FILE.csv --distribution MODE -o DIR``.

Exit status: 0 when every target is met; 3 when the files are written but a target
is missed (see DIR/verify.json); 2 on a user error (nothing written).
"""
from __future__ import annotations

from pathlib import Path

from ._common import (add_json_argument, add_output_argument, add_torque_limit_argument,
                      add_trajectory_argument, add_working_mode_argument,
                      distribution_limits, emit_output_json, info, load_trajectory,
                      robot_command_parser)


def add_parser(sub):
    from ..dynamics.distribution import OBJECTIVES
    p = robot_command_parser(
        sub, "verify", help="replay inverse-dynamics torques in our simulator and MuJoCo",
        description="Inverse dynamics of ROBOT along a trajectory, then an open-loop "
                    "replay of the torques in our simulator and in MuJoCo: writes "
                    "DIR/tracking.csv, DIR/verify.json, DIR/tracking.png and "
                    "the replayed torques. Exit status 0 when every target is "
                    "met, 3 when one is missed (files written), 2 on bad input.")
    add_trajectory_argument(p)
    p.add_argument("--distribution", required=True, action="append",
                   choices=OBJECTIVES + ("all",),
                   help="distribution mode to verify (repeat for several, or 'all'); the first "
                        "is written to tracking.csv and plotted")
    p.add_argument("--actuation", help="actuation set name (default: as inverse-dynamics)")
    add_working_mode_argument(p)
    add_torque_limit_argument(p, "symmetric torque limit [N*m or N], bounds of every mode's "
                                 "distribution (overriding the robot's limits): VALUE, "
                                 "V1,V2,... or NAME=VALUE (repeatable), as inverse-dynamics")
    p.add_argument("--engines", default="pinocchio,mujoco",
                   help="comma-separated engines (default: pinocchio,mujoco)")
    p.add_argument("--dt", type=float, help="our largest step [s] (default: the sample interval, "
                                            "halved up to twice while a missed target's error "
                                            "falls with it)")
    p.add_argument("--mujoco-dt", type=float, help="MuJoCo's largest step [s] (default 1e-4, "
                                                   "halved in the same way)")
    from ..tolerances import (EE_ERROR_TARGET, ENGINE_AGREEMENT_TARGET, ID_AGREEMENT_TARGET,
                              LOOP_RESIDUAL_TARGET, MUJOCO_LOOP_RESIDUAL_TARGET)
    for flag, default, what in (
            ("--ee-tolerance", EE_ERROR_TARGET, "end-effector error target [m or rad]"),
            ("--loop-tolerance", LOOP_RESIDUAL_TARGET,
             "loop residual target of our simulator [m, rad]"),
            ("--mujoco-loop-tolerance", MUJOCO_LOOP_RESIDUAL_TARGET,
             "loop residual target of MuJoCo, whose loops are soft constraints [m, rad]"),
            ("--engine-tolerance", ENGINE_AGREEMENT_TARGET,
             "largest distance between the two engines' replays [m or rad]"),
            ("--id-tolerance", ID_AGREEMENT_TARGET,
             "MuJoCo's projected dynamics against our torques [relative]")):
        p.add_argument(flag, type=float, default=default, metavar="TOL",
                       help=f"{what} (default {default:g})")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG")
    add_output_argument(p)
    add_json_argument(p, "verify.json's content")
    from ._common import add_quiet_argument
    add_quiet_argument(p)
    return p


def run(args) -> int:
    from ..importers import load_robot
    from ..dynamics.distribution import OBJECTIVES
    from ..errors import ParallelDynError
    from ..fileio import check_output_directory, output_directory
    from ..report.tables import torques_table, write_csv
    from ..studies.verify import VerificationTargets, verify, write_verification
    from ..units import M_TO_MM, milli_unit
    from ._common import progress, quiet
    engines = tuple(e.strip() for e in args.engines.split(",") if e.strip())
    bad = [e for e in engines if e not in ("pinocchio", "mujoco")]
    if bad or not engines:
        raise ParallelDynError(f"unknown engine(s) {bad or [args.engines]}; valid: pinocchio, mujoco")
    for name, val in (("--dt", args.dt), ("--mujoco-dt", args.mujoco_dt)):
        if val is not None and not val > 0:
            raise ParallelDynError(f"{name} must be a positive number of seconds, got {val}")
    check_output_directory(args.output)  # before any work
    modes = list(OBJECTIVES) if "all" in args.distribution else list(dict.fromkeys(args.distribution))
    robot = load_robot(args.robot)
    from ..dynamics.pipeline import resolve_actuation
    limits = distribution_limits(robot, args.torque_limit,
                                 [resolve_actuation(robot, m, args.actuation) for m in modes])
    traj = load_trajectory(args, robot)
    targets = VerificationTargets(ee_error=args.ee_tolerance, loop_residual=args.loop_tolerance,
                                  mujoco_loop_residual=args.mujoco_loop_tolerance,
                                  engine_agreement=args.engine_tolerance,
                                  id_agreement=args.id_tolerance)
    with progress("verify", len(modes), quiet=quiet(args)) as advance:
        report = verify(robot, traj, modes, actuation=args.actuation, limits=limits,
                        working_mode=args.working_mode, engines=engines, dt=args.dt,
                        mujoco_dt=args.mujoco_dt, targets=targets, progress=advance)
    with output_directory(args.output) as stage:
        summary = write_verification(report, stage, primary=modes[0], plot=not args.no_plots)
        for mode, mv in report.modes.items():
            name = "torques.csv" if mode == modes[0] else f"torques_{mode}.csv"
            write_csv(stage / name, *torques_table(mv.inverse))
    for mode, s in summary["modes"].items():
        parts = [f"{e}: " + ", ".join(f"{c} {v * M_TO_MM:.3e} {milli_unit(c)}"
                                      for c, v in r["max_error"].items())
                 + f", loop {r['max_loop_residual']:.3e}" for e, r in s["engines"].items()]
        info(f"{mode}: " + "; ".join(parts))
    info(f"wrote tracking.csv, verify.json to {Path(args.output)}")
    emit_output_json(args, summary)
    if not summary["all_targets_met"]:
        for line in summary["missed_targets"]:
            info(f"target missed: {line}")
        info(f"details in {Path(args.output) / 'verify.json'}")
        return 3  # the command ran, its verdict is negative
    return 0
