"""``parallel-dyn export-mjcf ROBOT -o FILE.xml``: the robot as a MuJoCo model.

The MJCF is the one ``verify`` replays (:func:`parallel_dyn.simulation.mjcf_export.export_mjcf`):
bodies with the Pinocchio model's inertias, hinge/slide/ball/free joints, a motor on
each joint of the actuation set, the loop closures as equality constraints, and sites
at the closure and end-effector frames, and what makes it the same robot when loaded
back with ``parallel-dyn ... FILE.xml``: the working modes as keyframes, the limits,
and the closures, actuation sets and task as custom data (docs/simulation.md). The
options are checked before the robot is loaded; the file is written atomically;
MuJoCo, when installed, must accept it first.
"""
from __future__ import annotations

from ._common import add_json_argument, add_robot_argument


def add_parser(sub):
    p = sub.add_parser("export-mjcf", help="write a robot as a MuJoCo MJCF file",
                       description="Write ROBOT as MJCF (MuJoCo's format): the model verify "
                                   "replays, loadable again by every command.")
    add_robot_argument(p)
    # a file, not an output folder (dest is not 'output', which names folders)
    p.add_argument("-o", "--output", required=True, metavar="FILE.xml", dest="mjcf_file",
                   help="MJCF file to write (.xml), written atomically")
    p.add_argument("--actuation", help="actuation set whose joints get motors (default: the "
                                       "robot's first)")
    p.add_argument("--timestep", type=float, default=5e-4, help="MuJoCo step [s] (default 5e-4; valid 1e-6 to 1e-2)")
    add_json_argument(p, "the output file and what it holds as JSON")
    p.epilog = "Exit status: 0 written; 2 bad input or a robot MJCF cannot represent."
    return p


def run(args) -> int:
    from pathlib import Path

    from ..errors import OutputError
    from ..importers import load_robot
    from ..simulation.mjcf_export import compile_model, export_mjcf
    from ._common import emit_json, info
    out = Path(args.mjcf_file)
    if out.suffix.lower() != ".xml":
        raise OutputError(f"-o {out}: the MJCF file must end in .xml")
    if out.is_dir():
        raise OutputError(f"-o {out} is a folder; give a file name ending in .xml")
    if not out.parent.is_dir():
        raise OutputError(f"-o {out}: the folder {out.parent} does not exist")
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
    exported.write(out)
    info(f"wrote {robot.name} to {out} ({len(exported.joints)} joints, "
         f"{sum(len(v) for v in exported.equality.values())} equality constraints, "
         f"{len(exported.actuated)} motors)")
    if args.json:
        emit_json({"output": str(out), "robot": robot.name, "actuated": list(exported.actuated),
                   "equality": exported.equality, "checked_by_mujoco": mujoco is not None})
    return 0
