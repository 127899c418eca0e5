"""``parallel-dyn excite ROBOT -o DIR``: a periodic excitation motion for identification
(docs/identification.md "Designing the motion")."""
from __future__ import annotations

from pathlib import Path

from ._common import (add_json_argument, add_output_argument, add_working_mode_argument,
                      emit_output_json, info, progress, robot_command_parser)


def add_parser(sub):
    p = robot_command_parser(
        sub, "excite", help="design an exciting motion for identification",
        description="Optimise a periodic finite Fourier series of ROBOT's "
                    "actuated joints within their reach and away from "
                    "singularities, minimising the condition number of the "
                    "base regressor; write DIR/trajectory.csv (task space, for "
                    "inverse-dynamics --trajectory), DIR/excitation.csv (the "
                    "joint motion in the log format) and DIR/summary.json.")
    p.add_argument("--harmonics", type=int, default=3, help="harmonics L (default 3)")
    p.add_argument("--frequency", type=float, default=0.5,
                   help="fundamental frequency [Hz] (default 0.5: a 2 s period)")
    p.add_argument("--periods", type=int, default=2, help="periods written (default 2)")
    p.add_argument("--rate", type=float, default=200.0,
                   help="samples per second written [Hz] (default 200)")
    p.add_argument("--evaluations", type=int, default=200,
                   help="most cost evaluations of the optimiser (default 200)")
    p.add_argument("--starts", type=int, default=8,
                   help="random starts; the optimiser begins at the best (default 8)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    add_working_mode_argument(p)
    add_output_argument(p)
    add_json_argument(p, "summary.json's content")
    return p


def run(args) -> int:
    import numpy as np

    from ..errors import InvalidArgumentError
    from ..fileio import check_output_directory, output_directory
    from ..identification.excite import excitation_motion, excite
    from ..importers import load_robot
    from ..report.tables import write_csv, write_json
    check_output_directory(args.output)
    for name in ("periods", "evaluations"):
        if getattr(args, name) < (1 if name == "periods" else 0):
            raise InvalidArgumentError(f"--{name} must be a positive integer, got "
                                       f"{getattr(args, name)}")
    if not (np.isfinite(args.rate) and args.rate > 4 * args.frequency * args.harmonics):
        raise InvalidArgumentError(f"--rate must exceed 4 x frequency x harmonics "
                                   f"({4 * args.frequency * args.harmonics:g} Hz), got {args.rate}")
    robot = load_robot(args.robot)
    with progress("excitation: cost evaluations", args.evaluations + args.starts) as advance:
        exc = excite(robot, harmonics=args.harmonics, frequency_hz=args.frequency,
                     max_evaluations=args.evaluations, seed=args.seed, starts=args.starts,
                     working_mode=args.working_mode, progress=advance)
    motion = excitation_motion(robot, exc, periods=args.periods, rate_hz=args.rate,
                               working_mode=args.working_mode)
    coords = list(robot.task.coordinates)
    header = ["t"] + coords + [f"v{c}" for c in coords] + [f"a{c}" for c in coords]
    jhead = ["t"] + [f"{j}_{k}" for j in exc.joints for k in "qva"]
    q, v, a = exc.joint_motion(motion.t)
    jcols = [motion.t] + [x[:, i] for i in range(len(exc.joints)) for x in (q, v, a)]
    summary = {"robot": robot.name, "joints": list(exc.joints), "frequency_hz": exc.frequency_hz,
               "period_s": 1.0 / exc.frequency_hz, "harmonics": exc.harmonics,
               "q0": exc.q0.tolist(), "a": exc.a.tolist(), "b": exc.b.tolist(),
               "condition_number": exc.cond, "condition_number_start": exc.cond_start,
               "evaluations": exc.evaluations, "samples": int(len(motion.t)),
               "formula": "q_i(t) = q0_i + sum_l a_il sin(2 pi l f t) + b_il (cos(2 pi l f t) - 1)"}
    with output_directory(args.output) as stage:
        write_csv(stage / "trajectory.csv", header,
                  np.column_stack([motion.t, motion.x, motion.x_dot, motion.x_ddot]))
        write_csv(stage / "excitation.csv", jhead, np.column_stack(jcols))
        write_json(stage / "summary.json", summary)
    info(f"excitation of {robot.name}: condition number {exc.cond_start:.4g} -> {exc.cond:.4g} "
         f"({exc.evaluations} evaluations); wrote trajectory.csv, excitation.csv, summary.json "
         f"to {Path(args.output)}")
    emit_output_json(args, summary)
    return 0
