"""Helpers shared by the sub-commands: progress bars, status lines, the stdout policy.

The stdout policy, for every command: stdout carries data only. Commands that write
files print nothing there unless ``--json`` is given, which prints one JSON document
(the output folder and the key figures); query commands (``list``, ``check``,
``info``) print their report there, as JSON with ``--json``. Progress bars, status
lines, warnings and errors go to stderr. Long commands show progress on stderr, on a
terminal as a bar and otherwise as plain lines (one per stage or per 5 %), silent
with ``--quiet`` or ``--json``.
"""
from __future__ import annotations

import math
import sys
from contextlib import contextmanager


#: Off a terminal, a progress line is printed each time this fraction of the items is
#: done (and at every stage when the items are named stages).
PLAIN_STEP = 0.05


@contextmanager
def progress(description: str, total: int, *, stages=None, quiet: bool = False):
    """Progress on stderr: a rich bar on a terminal, plain lines otherwise, nothing
    when ``quiet`` (``--quiet``, ``--json``).

    Off a terminal (a log file, a pipe, CI), one line per stage when the items are
    named stages, otherwise one line each time another :data:`PLAIN_STEP` (5 %) of
    the items is done, so a long run is seen without flooding the log.

    Yields a callable ``advance(k)``: with an int, k is the index of the item just
    done (items done = k + 1); with no argument or anything else (a stage name),
    one more item is done. The library's ``progress=`` callbacks follow this.

    Args:
        description: what the bar measures.
        total: number of items (0 or less: unknown; lines then at 1, 2, 5, 10, 20, ...).
        stages: optional names of the items, shape (total,): the bar shows the name of
            the stage under way ("description: stage"), so a long last stage is seen.
        quiet: no output at all.
    """
    if quiet:
        yield lambda k=None: None
        return
    if not sys.stderr.isatty():
        with _plain_progress(description, total, stages) as advance:
            yield advance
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


def _next_mark(done: int, total: int) -> int:
    """The item count at which the next plain progress line is due (after ``done``)."""
    if total > 0:
        step = max(1, math.ceil(PLAIN_STEP * total))
        return min(total, (done // step + 1) * step)
    mark = 1
    while mark <= done:  # unknown total: 1, 2, 5, 10, 20, 50, ...
        mark = mark * 5 // 2 if str(mark).startswith("2") else mark * 2
    return mark


@contextmanager
def _plain_progress(description: str, total: int, stages):
    """Plain, rate-limited progress lines on stderr (see :func:`progress`)."""
    import time
    names = list(stages) if stages is not None else None
    start = time.monotonic()
    state = {"done": 0, "mark": _next_mark(0, total)}

    def line(text: str) -> None:
        print(f"{description}: {text}, {time.monotonic() - start:.0f} s", file=sys.stderr,
              flush=True)

    def stage_line(done: int) -> None:
        if done < len(names):
            line(f"stage {done + 1}/{len(names)}: {names[done]}")

    if names:
        stage_line(0)
    else:
        line(f"0/{total}" if total > 0 else "started")

    def advance(k=None):
        done = k + 1 if isinstance(k, int) else state["done"] + 1
        if done <= state["done"]:
            return  # a later stage reporting items already counted
        state["done"] = done
        if names:
            stage_line(done)
        elif done >= state["mark"]:
            state["mark"] = _next_mark(done, total)
            line(f"{done}/{total} ({100.0 * done / total:.0f} %)" if total > 0 else f"{done} done")
    yield advance
    if names and state["done"] >= len(names):
        line(f"all {len(names)} stages done")
    elif total <= 0 and state["done"]:
        line(f"{state['done']} done")


def add_quiet_argument(p) -> None:
    """The --quiet flag: no progress lines on stderr (warnings and errors still print)."""
    p.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (warnings and errors still print); --json "
                        "implies it")


def quiet(args) -> bool:
    """Whether a command's progress is silent: ``--quiet`` or ``--json``."""
    return bool(getattr(args, "quiet", False) or getattr(args, "json", False))


def info(message: str) -> None:
    """A status line on stderr (stdout stays clean for data)."""
    print(message, file=sys.stderr)


ROBOT_HELP = ("a catalog name (parallel-dyn list), a robot folder, or an MJCF .xml / "
              "Cassie .sdf file")


def add_robot_argument(p) -> None:
    """The positional ROBOT argument every robot command takes."""
    p.add_argument("robot", help=ROBOT_HELP)


def add_working_mode_argument(p) -> None:
    """The --working-mode option of the robot commands (default: the robot's first mode)."""
    p.add_argument("--working-mode", help="working mode name (default: the robot's first)")


def robot_command_parser(sub, name: str, *, help: str, description: str):
    """The parser of a robot command (``parallel-dyn NAME ROBOT ...``): the sub-command
    ``name`` of ``sub`` with its one-line ``help`` and its ``description``, and the
    positional ROBOT argument first. Returns the parser, for the command's own options."""
    p = sub.add_parser(name, help=help, description=description)
    add_robot_argument(p)
    return p


def add_json_argument(p, what: str = "a JSON summary (output folder, key figures)") -> None:
    """The --json flag of the stdout policy (see the module docstring)."""
    p.add_argument("--json", action="store_true", help=f"print {what} on stdout")


def emit_json(obj) -> None:
    """Print one strict JSON document on stdout (non-finite numbers as null)."""
    import json

    from ..report.tables import strict_json
    print(json.dumps(strict_json(obj), indent=2, allow_nan=False))


def emit_output_json(args, content: dict) -> None:
    """Under ``--json``: print ``{"output": DIR, **content}`` (:func:`emit_json`), the
    closing document of a command that writes an output folder; nothing otherwise."""
    if args.json:
        emit_json({"output": str(args.output), **content})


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


TORQUE_LIMIT_HELP = ("symmetric torque limit [N*m or N]: VALUE for every actuated joint of the "
                     "set, V1,V2,... one per joint of the set, or NAME=VALUE (repeatable); "
                     "default: the robot's limits")


def add_torque_limit_argument(p, what: str = TORQUE_LIMIT_HELP) -> None:
    """The --torque-limit option (VALUE, V1,V2,... or NAME=VALUE; repeatable) of the
    commands that distribute torques; parsed by :func:`torque_limits`."""
    p.add_argument("--torque-limit", action="append", default=[], metavar="VALUE|NAME=VALUE",
                   help=what)


def parse_limits(options: list[str], joints, what: str, unit: str, known=None) -> dict:
    """{joint: value} from VALUE, V1,V2,... or NAME=VALUE options (every value > 0) for
    ``joints``; a NAME may be any of ``known`` (default: joints), kept if in joints.

    Raises:
        InvalidArgumentError: a value that is not a positive finite number, a list of the
        wrong length, a name that is not one of ``known`` (each naming what is valid).
    """
    from ..errors import InvalidArgumentError
    from ..validation import strict_float
    out: dict = {}
    joints = list(joints)

    def number(text: str, who: str) -> float:
        v = strict_float(text.strip())
        if v is None or not v > 0 or v != v or v == float("inf"):
            raise InvalidArgumentError(f"--{what} {who}: {text!r} must be a positive finite "
                                       f"number [{unit}]")
        return v
    for opt in options:
        if "=" in opt:
            name, _, text = opt.partition("=")
            name = name.strip()
            allowed = list(known) if known is not None else joints
            if name not in allowed:
                raise InvalidArgumentError(f"--{what} {opt!r}: '{name}' is not one of the joints "
                                           f"{', '.join(allowed)}")
            value = number(text, name)
            if name in joints:
                out[name] = value
            continue
        parts = opt.split(",")
        if len(parts) == 1:
            out.update({j: number(parts[0], "VALUE") for j in joints})
        elif len(parts) == len(joints):
            out.update({j: number(t, j) for j, t in zip(joints, parts)})
        else:
            raise InvalidArgumentError(f"--{what} {opt!r}: {len(parts)} values for the "
                                       f"{len(joints)} joints {', '.join(joints)}; give one "
                                       "value, one per joint, or NAME=VALUE")
    return out


def torque_limits(robot, options: list[str], joints) -> dict:
    """{joint: (-v, v)} [N*m or N] of the --torque-limit options for the joints of one
    actuation set (a NAME may be any actuated joint of the robot: one of another set is
    accepted and ignored); {} without options."""
    known = list(dict.fromkeys(j for s in robot.actuation_sets.values() for j in s))
    return {j: (-v, v) for j, v in
            parse_limits(options, joints, "torque-limit", "N*m or N", known).items()}


def distribution_limits(robot, options: list[str], set_names) -> dict | None:
    """The limits the distribution of the pipeline takes (``limits=``): the robot's
    limits overridden by the --torque-limit options, parsed for each actuation set in
    ``set_names``; None (the robot's own) without options.

    Raises:
        InvalidArgumentError: as :func:`parse_limits`, or a V1,V2,... list that gives one
        joint two values in two of the sets.
    """
    from ..errors import InvalidArgumentError
    if not options:
        return None
    given: dict = {}
    for name in dict.fromkeys(set_names):
        for j, v in torque_limits(robot, options, robot.actuation(name)).items():
            if j in given and given[j] != v:
                raise InvalidArgumentError(f"--torque-limit {options}: '{j}' gets {given[j][1]:g} "
                                           f"in one actuation set and {v[1]:g} in another; name "
                                           "it (NAME=VALUE)")
            given[j] = v
    return {**dict(robot.limits), **given}


def replay_command(args, set_name: str, objective: str, trajectory: str, *,
                   trust_derivatives: bool = False) -> str:
    """The inverse-dynamics command line that replays a time-optimal output folder
    (the same robot, set, distribution, working mode and --torque-limit options;
    ``trust_derivatives``: the file does not pass the derivative check)."""
    import shlex
    words = ["parallel-dyn", "inverse-dynamics", args.robot, "--trajectory", trajectory]
    if trust_derivatives:
        words.append("--trust-derivatives")
    words += ["--distribution", objective, "--actuation", set_name]
    if getattr(args, "working_mode", None):
        words += ["--working-mode", args.working_mode]
    for opt in getattr(args, "torque_limit", []) or []:
        words += ["--torque-limit", opt]
    return " ".join(shlex.quote(str(w)) for w in words) + " -o REPLAY_DIR"
