"""``parallel-dyn simulate ROBOT --torques FILE.csv -o DIR [--engine pinocchio|mujoco] [--dt S]``."""
from __future__ import annotations

from pathlib import Path

from ._common import (TRAJECTORY_HELP, add_json_argument, add_output_argument,
                      add_quiet_argument, add_working_mode_argument, info, load_trajectory,
                      progress, quiet, robot_command_parser)


def add_parser(sub):
    p = robot_command_parser(
        sub, "simulate", help="forward simulation of a robot under actuator torques",
        description="Integrate the closed-loop equations of motion of ROBOT under the "
                    "efforts of FILE.csv (header t,<joint>,... [s; N*m for a revolute "
                    "actuator, N for a prismatic one], as written by "
                    "inverse-dynamics) and write DIR/simulation.csv and DIR/summary.json.")
    p.add_argument("--torques", required=True, help="torques CSV: t and one column per actuated joint")
    add_output_argument(p)
    add_json_argument(p, "summary.json's content")
    add_quiet_argument(p)
    p.add_argument("--engine", choices=("pinocchio", "mujoco"), default="pinocchio",
                   help="our simulator (default) or MuJoCo on the exported MJCF model")
    p.add_argument("--dt", type=float, help="largest step [s] (default: the torque sample interval "
                                            "for pinocchio, 1e-4 s for mujoco)")
    p.add_argument("--actuation", help="actuation set the columns must match (default: the set "
                                       "with exactly these joints)")
    p.add_argument("--trajectory", help="planned trajectory: start from its first state and "
                                        "report the end-effector error against it (default: the "
                                        "working mode at rest); " + TRAJECTORY_HELP)
    p.add_argument("--trust-derivatives", action="store_true",
                   help="use a trajectory CSV's velocities and accelerations unchecked")
    add_working_mode_argument(p)
    p.add_argument("--t-end", type=float, help="end time [s] (default and largest: the last torque sample; a later "
                        "time is refused, as there are no torques to integrate)")
    p.add_argument("--method", choices=("rk4", "ab4"), default="rk4",
                   help="our integrator: rk4 (default) or ab4 (Adams-Bashforth, 1 evaluation/step)")
    p.add_argument("--dynamics", choices=("kkt", "rigid"), default="kkt",
                   help="our constrained dynamics: kkt with our K and gamma (default), or "
                        "Pinocchio's rigid point constraints (point-like closures only)")
    p.add_argument("--integrator", default="RK4", choices=("RK4", "Euler", "implicit", "implicitfast"),
                   help="MuJoCo integrator (default RK4)")
    return p


def stages(args) -> list[str]:
    """The stages a run goes through, for its progress lines (one as each starts)."""
    return (["reading the robot and the torques"]
            + (["tracking the planned trajectory"] if args.trajectory else [])
            + [f"integrating in {args.engine}", "writing simulation.csv and summary.json"])


def run(args) -> int:
    names = stages(args)
    with progress("simulate", len(names), stages=names, quiet=quiet(args)) as advance:
        return _run(args, advance)


def _run(args, advance) -> int:
    import numpy as np

    from ..importers import load_robot
    from ..errors import ParallelDynError
    from ..fileio import check_output_directory, output_directory
    from ..simulation.simulate import rest_state, simulate
    from ..simulation.torques import load_torques_csv
    from ..report.tables import write_csv, write_json
    from ..units import M_TO_MM, milli_unit
    check_output_directory(args.output)  # before any work
    robot = load_robot(args.robot)
    if args.dt is not None and not args.dt > 0:
        raise ParallelDynError(f"--dt must be a positive number of seconds, got {args.dt}")
    table, set_name = load_torques_csv(args.torques, robot, args.actuation)
    plan = None
    if args.trajectory:
        from ..kinematics.solvers import KinematicTrajectory, track
        advance()  # read: tracking next
        traj = load_trajectory(args, robot)
        plan = traj if isinstance(traj, KinematicTrajectory) else \
            track(robot, traj, working_mode=args.working_mode)
        q0, v0 = plan.q[0], plan.v[0]
        t0 = float(plan.t[0])
    else:
        q0, v0 = rest_state(robot, args.working_mode)
        t0 = None
    if args.engine == "pinocchio":
        options = {"method": args.method, "dynamics": args.dynamics}
        dt = args.dt
    else:
        from ..simulation.mujoco_engine import MUJOCO_DT
        options = {"integrator": args.integrator}
        dt = MUJOCO_DT if args.dt is None else args.dt
    info(f"simulating {robot.name} in {args.engine} under {args.torques} "
         f"({len(table.t)} samples, actuation '{set_name}')")
    advance()  # integrating next
    result = simulate(robot, table, q0=q0, v0=v0, actuation=set_name, engine=args.engine,
                      t0=t0, t_end=args.t_end, dt=dt, **options)

    coords = list(robot.task.coordinates)
    header = ["t"] + coords + ["loop_residual"]
    cols = [result.t, result.x, result.loop_residual]
    summary = {"robot": robot.name, "engine": result.engine, "torques": str(args.torques),
               "actuation_set": set_name, "actuated_joints": list(result.actuated),
               "t_start_s": float(result.t[0]), "t_end_s": float(result.t[-1]),
               "dt_s": result.dt, "steps": result.steps, "wall_time_s": result.wall_time_s,
               "us_per_step": result.us_per_step, "max_loop_residual": result.max_loop_residual,
               "settings": result.settings}
    if plan is not None:
        x_plan = np.column_stack([np.interp(result.t, plan.t, plan.x[:, i])
                                  for i in range(len(coords))])
        inside = (result.t >= plan.t[0]) & (result.t <= plan.t[-1])
        err = result.x - x_plan
        header += [f"{c}_plan" for c in coords] + [f"e{c}" for c in coords]
        cols += [x_plan, err]
        summary["trajectory"] = str(args.trajectory)
        summary["max_error"] = dict(zip(coords, map(float, np.abs(err[inside]).max(axis=0))))
        summary["units"] = "max_error: m for x, y, z; rad for rx, ry, rz"
        summary["note"] = ("the plan is interpolated linearly at the recorded times when they "
                           "differ from the trajectory's")
    model = robot.model
    for j in robot.joint_names:
        jm = model.joints[robot.joint_id(j)]
        names = [f"{j}_q"] if jm.nq == 1 else [f"{j}_q{i}" for i in range(jm.nq)]
        header += names
        cols.append(result.q[:, jm.idx_q:jm.idx_q + jm.nq])
    for j in robot.joint_names:
        jm = model.joints[robot.joint_id(j)]
        header += [f"{j}_v"] if jm.nv == 1 else [f"{j}_v{i}" for i in range(jm.nv)]
        cols.append(result.v[:, jm.idx_v:jm.idx_v + jm.nv])
    header += [f"tau_{j}" for j in result.actuated]
    cols.append(result.tau)
    # the unit of each tau_<joint> column: N*m (revolute actuator) or N (prismatic)
    summary["effort_units"] = robot.effort_units(result.actuated)
    advance()  # writing next
    with output_directory(args.output) as stage:
        write_csv(stage / "simulation.csv", header, np.column_stack(cols))
        write_json(stage / "summary.json", summary)
    if args.json:
        from ._common import emit_json
        emit_json({"output": str(args.output), **summary})
    msg = f"max loop residual {result.max_loop_residual:.3e}"
    if plan is not None:
        msg += ", max end-effector error " + ", ".join(
            f"{c} {v * M_TO_MM:.3e} {milli_unit(c)}"
            for c, v in summary["max_error"].items())
    advance()  # done
    info(f"wrote simulation.csv, summary.json to {Path(args.output)} ({msg})")
    return 0
