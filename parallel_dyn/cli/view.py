"""``parallel-dyn view ROBOT [--motion DIR] [--html FILE]``: Meshcat views.

Without ``--html`` a Meshcat server starts (its URL on stderr) and the command waits
until Ctrl-C or SIGTERM; the server never outlives it. With ``--html`` one
self-contained file is written and the command returns. stdout only ever carries
the path of the written file. ``--html`` refuses an existing file unless ``--force``
is given, and never writes over one of the view's inputs (the robot's description
files, the motion files being read), even with ``--force``.
"""
from __future__ import annotations

from ._common import info, progress, robot_command_parser


def _positive(text: str) -> float:
    import argparse
    import math
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def add_parser(sub):
    from ..viewer.options import DEFAULT_MAX_FRAMES, DEFAULT_SPEED, GEOMETRY_STYLES
    p = robot_command_parser(
        sub, "view", help="show a robot (and a motion) in Meshcat, live or as a "
                          "self-contained HTML file",
        description="Show ROBOT in the browser with Meshcat: live (the URL is printed on stderr; "
                    "Ctrl-C stops it), or written to one HTML file that replays the motion offline. "
                    "See docs/viewing.md.")
    p.add_argument("--motion", metavar="DIR",
                   help="a results folder: joints.csv (here or up to two levels above, as "
                        "'parallel-dyn paper' writes it), and optionally torques.csv and "
                        "joint_forces.csv (as 'parallel-dyn inverse-dynamics' writes them) for arrows")
    p.add_argument("--trajectory", metavar="FILE|spiral|BUILDER",
                   help="when DIR has no joints.csv: the task trajectory CSV that produced it, "
                        "'spiral' for the reference spiral, or the builder that produced it "
                        "(e.g. circle:size=0.2, docs/trajectories.md); it is tracked again")
    p.add_argument("--html", metavar="FILE", help="write a self-contained HTML file instead of "
                                                  "starting a live viewer")
    p.add_argument("--json", action="store_true",
                   help="with --html: print the written file as JSON on stdout")
    p.add_argument("--force", action="store_true",
                   help="with --html: replace FILE if it exists (never one of the robot's or the "
                        "motion's own files)")
    p.add_argument("--no-arrows", action="store_true", help="no force and torque arrows")
    p.add_argument("--speed", type=_positive, default=DEFAULT_SPEED,
                   help=f"playback speed, motion seconds per second (default {DEFAULT_SPEED})")
    p.add_argument("--frames", type=int, default=DEFAULT_MAX_FRAMES,
                   help=f"most animation key frames (default {DEFAULT_MAX_FRAMES})")
    p.add_argument("--force-scale", type=_positive, metavar="M_PER_N",
                   help="force arrow length per newton [m/N] (default: the peak force is "
                        "half the robot's bounding radius long)")
    p.add_argument("--torque-scale", type=_positive, metavar="DEG_PER_NM",
                   help="angle swept by the curved torque arrows per N*m [deg/(N*m)] "
                        "(default: the peak torque sweeps 270 deg)")
    p.add_argument("--geometry", choices=GEOMETRY_STYLES, default="auto",
                   help="primitives drawn from the kinematics, the description's own visuals, "
                        "or auto: meshes when the description has them (default)")
    p.add_argument("--open", action="store_true", help="open the live view in the web browser")
    from ._common import add_quiet_argument
    add_quiet_argument(p)
    return p


def _known_inputs(args) -> dict:
    """The files the view will read, as far as they are known before loading anything:
    the robot's description (a path, or a catalog entry's folder) and the motion files."""
    from pathlib import Path

    from ..errors import ParallelDynError
    from ..importers.catalog import find_entry
    from ..viewer.export import folder_inputs
    from ..viewer.motion import motion_files

    what = f"robot '{args.robot}'"
    source = Path(args.robot)
    if not source.exists():
        try:
            source = find_entry(args.robot).path
        except ParallelDynError:  # reported by the loader, with the valid names
            source = None
    inputs = {}
    if source is not None and source.is_file():
        inputs.update(folder_inputs(source.parent, what))
        inputs[source] = f"the description file of {what}"
    elif source is not None and source.is_dir():
        inputs.update(folder_inputs(source, what))
    if args.motion is not None:
        inputs.update({p: "a motion file being read"
                       for p in motion_files(args.motion, trajectory=args.trajectory).paths()})
    return inputs


def run(args) -> int:
    from pathlib import Path

    from ..importers import load_robot
    from ..errors import ParallelDynError
    from ..viewer.export import check_html_path, export_html
    from ..viewer.motion import load_motion

    if args.frames < 2:
        raise ParallelDynError(f"--frames must be at least 2, got {args.frames}")
    if args.trajectory is not None and args.motion is None:
        raise ParallelDynError("--trajectory only applies with --motion DIR")
    if args.force and args.html is None:
        raise ParallelDynError("--force only applies with --html FILE")
    if args.html is not None:  # before loading or tracking anything
        check_html_path(args.html, force=args.force, inputs=_known_inputs(args))
    from functools import partial

    from ._common import quiet
    progress_ = partial(progress, quiet=quiet(args))
    robot = load_robot(args.robot)
    motion = None
    if args.motion is not None:
        motion = load_motion(robot, args.motion, trajectory=args.trajectory, progress=progress_)
    options = dict(arrows=not args.no_arrows, speed=args.speed, max_frames=args.frames,
                   force_scale=args.force_scale, torque_scale=args.torque_scale)
    n_frames = 0 if motion is None else min(args.frames, len(motion.t))

    if args.html is not None:
        with progress_("animation frames", n_frames) as advance:
            legend = export_html(robot, args.html, motion=motion, geometry=args.geometry,
                                 force=args.force, progress=advance, **options)
        for line in legend.lines():
            info(line)
        hint = " (append #t=SECONDS to its URL to freeze the motion)" if motion is not None else ""
        info(f"wrote {args.html}: open it in a web browser{hint}")
        if args.json:
            from ._common import emit_json
            emit_json({"output": str(Path(args.html))})
        return 0

    from ..viewer.live import LiveViewer
    with LiveViewer(robot, geometry=args.geometry, open_browser=args.open) as viewer:
        if motion is not None:
            with progress_("animation frames", n_frames) as advance:
                viewer.play(motion, progress=advance, **options)
        for line in viewer.legend.lines():
            info(line)
        info(f"meshcat: open {viewer.url} in a web browser (Ctrl-C to stop)")
        viewer.wait()
    return 0
