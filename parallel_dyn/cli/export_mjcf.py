"""``parallel-dyn export-mjcf ROBOT -o FILE.xml``: the robot as a MuJoCo model.

The MJCF is the one ``verify`` replays (:func:`parallel_dyn.simulation.mjcf_export.export_mjcf`):
bodies with the Pinocchio model's inertias, hinge/slide/ball/free joints, a motor on
each joint of the actuation set, the loop closures as equality constraints, and sites
at the closure and end-effector frames, and what makes it the same robot when loaded
back with ``parallel-dyn ... FILE.xml``: the working modes as keyframes, the limits,
and the closures, actuation sets and task as custom data (docs/simulation.md). The
options are checked before the robot is loaded; the file is written atomically;
MuJoCo, when installed, must accept it first. The target follows the one-file output
guard of every command (:mod:`parallel_dyn.output_file`), checked before the robot is
loaded and again before the write: an existing file is replaced only with ``--force``,
and never one of the robot's own files (its folder, its description files), even
with ``--force``.
"""
from __future__ import annotations

from ._common import add_json_argument, robot_command_parser


def add_parser(sub):
    p = robot_command_parser(
        sub, "export-mjcf", help="write a robot as a MuJoCo MJCF file",
        description="Write ROBOT as MJCF (MuJoCo's format): the model verify "
                    "replays, loadable again by every command.")
    # a file, not an output folder (dest is not 'output', which names folders)
    p.add_argument("-o", "--output", required=True, metavar="FILE.xml", dest="mjcf_file",
                   help="MJCF file to write (.xml), written atomically")
    p.add_argument("--force", action="store_true",
                   help="replace FILE.xml if it exists (never one of the robot's own files)")
    p.add_argument("--actuation", help="actuation set whose joints get motors (default: the "
                                       "robot's first)")
    p.add_argument("--timestep", type=float, default=5e-4, help="MuJoCo step [s] (default 5e-4; valid 1e-6 to 1e-2)")
    add_json_argument(p, "the output file and what it holds as JSON")
    p.epilog = "Exit status: 0 written; 2 bad input or a robot MJCF cannot represent."
    return p


def run(args) -> int:
    from pathlib import Path

    from ..importers import load_robot
    from ..output_file import check_output_file, write_output_file
    from ..simulation.mjcf_export import compile_model, export_mjcf
    from ._common import emit_json, info
    guard = dict(force=args.force, what="the MJCF export", suffix=".xml")
    out = check_output_file(args.mjcf_file, **guard)  # before loading anything
    from ..simulation.mjcf_description import check_options
    check_options(str(args.robot), timestep=args.timestep)  # before anything is loaded
    robot = load_robot(args.robot)
    exported = export_mjcf(robot, actuation=args.actuation, timestep=args.timestep)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        mujoco = None
    if mujoco is not None:
        compile_model(exported)  # MuJoCo accepts it, or an ExportError says why
    folder = Path(robot.folder) if robot.folder is not None else None
    inputs = {folder: f"one of the files of robot '{robot.name}' (folder {folder})"} \
        if folder is not None and (folder / "robot.yaml").is_file() else {}  # as view's
    write_output_file(out, exported.xml, inputs=inputs, **guard)  # the robot's files now known
    info(f"wrote {robot.name} to {out} ({len(exported.joints)} joints, "
         f"{sum(len(v) for v in exported.equality.values())} equality constraints, "
         f"{len(exported.actuated)} motors)")
    if args.json:
        emit_json({"output": str(out), "robot": robot.name, "actuated": list(exported.actuated),
                   "equality": exported.equality, "checked_by_mujoco": mujoco is not None})
    return 0
