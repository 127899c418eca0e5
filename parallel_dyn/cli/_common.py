"""Helpers shared by the sub-commands: progress bars, status lines, the stdout policy.

The stdout policy, for every command: stdout carries data only. Commands that write
files print nothing there unless ``--json`` is given, which prints one JSON document
(the output folder and the key figures); query commands (``list``, ``check``,
``info``) print their report there, as JSON with ``--json``. Progress bars, status
lines, warnings and errors go to stderr.
"""
from __future__ import annotations

import sys
from contextlib import contextmanager


@contextmanager
def progress(description: str, total: int, *, stages=None):
    """A rich progress bar on stderr when it is a terminal; silent otherwise.

    Yields a callable ``advance(k)``: with an int, k is the index of the item just
    done (items done = k + 1); with no argument or anything else (a stage name),
    one more item is done. The library's ``progress=`` callbacks follow this.

    Args:
        description: what the bar measures.
        total: number of items.
        stages: optional names of the items, shape (total,): the bar shows the name of
            the stage under way ("description: stage"), so a long last stage is seen.
    """
    if not sys.stderr.isatty():
        yield lambda k=None: None
        return
    names = list(stages) if stages is not None else None

    def label(done: int) -> str:
        if names and done < len(names):
            return f"{description}: {names[done]}"
        return description
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeRemainingColumn(), console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(label(0), total=total)

        def advance(k=None):
            if not isinstance(k, int):
                bar.advance(task)
            else:
                bar.update(task, completed=k + 1)
            done = int(bar.tasks[0].completed)
            bar.update(task, description=label(done))
        yield advance


def info(message: str) -> None:
    """A status line on stderr (stdout stays clean for data)."""
    print(message, file=sys.stderr)


ROBOT_HELP = ("a catalog name (parallel-dyn list), a robot folder, or an MJCF .xml / "
              "Cassie .sdf file")


def add_robot_argument(p) -> None:
    """The positional ROBOT argument every robot command takes."""
    p.add_argument("robot", help=ROBOT_HELP)


def add_json_argument(p, what: str = "a JSON summary (output folder, key figures)") -> None:
    """The --json flag of the stdout policy (see the module docstring)."""
    p.add_argument("--json", action="store_true", help=f"print {what} on stdout")


def emit_json(obj) -> None:
    """Print one strict JSON document on stdout (non-finite numbers as null)."""
    import json

    from ..report.tables import strict_json
    print(json.dumps(strict_json(obj), indent=2, allow_nan=False))


def add_output_argument(p, what: str = "output folder") -> None:
    """The -o/--output argument (replaced as a whole; a foreign folder is refused)."""
    p.add_argument("-o", "--output", required=True,
                   help=f"{what} (a previous parallel_dyn output there is replaced)")


TRAJECTORY_HELP = ("a trajectory builder, NAME or NAME:KEY=VALUE,... (circle, line, lissajous, "
                   "quintic, joints, auto, spiral; e.g. circle:size=0.2 or circle:radius=0.01), "
                   "or a CSV file (t and the task coordinates, optionally v<c>, a<c> for each; "
                   "SI units); see docs/trajectories.md")


def add_trajectory_argument(p, *, required: bool = True) -> None:
    """The --trajectory and --trust-derivatives arguments of the robot commands."""
    p.add_argument("--trajectory", required=required, help=TRAJECTORY_HELP)
    p.add_argument("--trust-derivatives", action="store_true",
                   help="use a CSV's velocities and accelerations without checking them "
                        "against its positions")


def load_trajectory(args, robot):
    """The trajectory of --trajectory for this robot (and --working-mode, if any)."""
    from ..kinematics.motions import resolve_trajectory
    return resolve_trajectory(robot, args.trajectory,
                              working_mode=getattr(args, "working_mode", None),
                              trust_derivatives=getattr(args, "trust_derivatives", False))
