"""The ``parallel-dyn`` command line: thin wrappers that parse, call the library, write files.

Each sub-command is a module of this package with ``add_parser(subparsers)`` and
``run(args) -> int``. Exit status: 0 success; 2 a user error (a
:class:`ParallelDynError`, an unreadable/unwritable file, or a computation too large
for the memory: one message on stderr, no traceback, no partial output); 3 the
command ran but its verdict is negative (``check`` found problems, ``verify`` or
``paper`` missed a target); 128 + N after signal N (SIGTERM, SIGINT: 130 for Ctrl-C).
A closed stdout (``parallel-dyn list | head -1``) ends the command quietly with 0: the
reader has what it wanted.

Every sub-command also takes ``--limit NAME=VALUE`` (repeatable) to raise a
resource limit of :mod:`parallel_dyn.resources`. Numeric options accept negative
numbers in scientific notation (``--u-range -1e-1 0.1``).

``PARALLEL_DYN_LOG=LEVEL`` (``info`` or ``debug``) writes the library's stage messages
(Python's :mod:`logging`, logger ``parallel_dyn``) to stderr, one line each, prefixed
``parallel_dyn:``; unset, nothing is logged. Every ``PARALLEL_DYN_*`` variable is checked
before a command runs (:mod:`parallel_dyn.cli.environment`): a wrong value is an error
naming it and its valid values (exit status 2).
"""
from __future__ import annotations

import argparse
import importlib
import re
import sys

#: Sub-command modules, in the order ``--help`` lists them.
COMMANDS = ("paper", "inverse_dynamics", "simulate", "verify", "view", "workspace",
            "list_robots", "info", "check", "generate", "export_mjcf", "bench", "design",
            "compare_outputs", "time_optimal", "identify", "excite")

#: What argparse must read as a negative number rather than an option: -1, -.5,
#: -1e-1, -2.5E+3 (its own pattern misses the scientific notation).
_NEGATIVE_NUMBER = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?$")


def _no_separators(kind):
    """int or float as an option's type, refusing Python's digit separators ('0_0.5' is
    0.5 to float(): a typo read as a number)."""
    def convert(text: str):
        if "_" in text:
            raise argparse.ArgumentTypeError(f"{text!r} is written with '_'; give digits only")
        try:
            return kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'a whole number' if kind is int else 'a number'}"
                                             f", got {text!r}") from None
    convert.__name__ = kind.__name__
    return convert


_STRICT = {int: _no_separators(int), float: _no_separators(float)}


def _harden(parser: argparse.ArgumentParser) -> None:
    """Negative numbers in scientific notation are values, not options, for every option
    (each command checks its own numbers: nan, inf, ranges); numbers with '_' refused."""
    parser._negative_number_matcher = _NEGATIVE_NUMBER
    for action in parser._actions:
        if action.type in _STRICT:
            action.type = _STRICT[action.type]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    from .. import __version__
    parser = argparse.ArgumentParser(
        prog="parallel-dyn",
        description="Kinematics and dynamics of parallel (closed-loop) robots on Pinocchio.")
    parser.add_argument("--version", action="version", version=f"parallel-dyn {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"{__name__}.{name}")
        p = module.add_parser(sub)
        p.set_defaults(_run=module.run)
        p.add_argument("--limit", action="append", default=[], metavar="NAME=VALUE",
                       help="raise a resource limit, e.g. steps=5e7, memory_gb=16, file_mb=64 "
                            "(repeatable; see docs/robustness.md)")
        _harden(p)
    _harden(parser)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line on stderr, without the library's source line."""
    print(f"parallel-dyn: warning: {message}", file=sys.stderr)


#: Arguments that name files or folders the command reads.
_INPUT_ARGS = ("robot", "trajectory", "torques", "motion", "path", "suite", "study")


def _prepare(args) -> None:
    """Before any work: record the inputs named on the command line (an
    output folder that contains one is refused, never replaced) and check the output
    folder."""
    import os

    from ..fileio import check_output_directory, note_input
    for name in _INPUT_ARGS:
        value = getattr(args, name, None)
        if isinstance(value, str) and value and os.path.exists(value):
            note_input(value)
    if isinstance(getattr(args, "output", None), str):
        check_output_directory(args.output)


def _stdout_closed() -> bool:
    """Whether stdout is a pipe (or socket) whose reading end is closed."""
    import select
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll(), no file descriptor
        return False


def _quiet_stdout() -> None:
    """Send what is left of stdout to the null device (Python's documented handling of
    SIGPIPE: the interpreter's last flush then has nowhere to fail)."""
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


def _run(args) -> int:
    """The command itself, its user errors as one line on stderr and exit status 2."""
    from ..errors import ParallelDynError
    from ..resources import limits, parse_limit_option
    try:
        try:
            raised = dict(parse_limit_option(t) for t in getattr(args, "limit", []) or [])
            with limits(**raised):  # for this command only (main() may run in a longer process)
                _prepare(args)
                code = int(args._run(args) or 0)
            sys.stdout.flush()  # here, so that a closed pipe is seen below
            return code
        except BrokenPipeError:
            if not _stdout_closed():
                raise  # another pipe than stdout: an OSError of the command (below)
            _quiet_stdout()  # `| head`: the reader stopped reading, which is not an error
            return 0
    except ParallelDynError as exc:
        print(f"parallel-dyn {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file the user named cannot be read or written
        print(f"parallel-dyn {args.command}: error: {exc.strerror or exc}: "
              f"{exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except MemoryError:
        print(f"parallel-dyn {args.command}: error: out of memory: the input is too large for "
              "this machine; reduce it (fewer samples, a larger --dt, a smaller model)",
              file=sys.stderr)
        return 2
    except RecursionError:
        print(f"parallel-dyn {args.command}: error: the input is nested too deeply",
              file=sys.stderr)
        return 2


def _configure_logging() -> None:
    """Stage messages on stderr when ``$PARALLEL_DYN_LOG`` names a level (module docstring)."""
    import logging
    import os
    level = os.environ.get("PARALLEL_DYN_LOG", "").strip().upper()
    if level not in ("DEBUG", "INFO", "WARNING", "ERROR"):  # unset (a wrong value is refused
        return                                              # before: cli.environment)
    logger = logging.getLogger("parallel_dyn")
    if not logger.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("parallel_dyn: %(message)s"))
        logger.addHandler(handler)
    logger.setLevel(level)


def main(argv=None) -> int:
    """Entry point of ``parallel-dyn`` and ``python -m parallel_dyn``.

    Args:
        argv: the arguments (default: the command line, and then the command runs in a
            supervised child process, see :mod:`parallel_dyn.cli.signals`).
    Returns:
        the exit status (see the module docstring).
    """
    import warnings

    from .signals import run_interruptible
    from ..errors import SettingError
    from .environment import check_environment
    warnings.showwarning = _show_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    try:  # every PARALLEL_DYN_* variable, before any work (cli.environment)
        check_environment()
    except SettingError as exc:
        print(f"parallel-dyn {args.command}: error: {exc}", file=sys.stderr)
        return 2
    _configure_logging()
    # As the program (argv from the command line), the command runs in a supervised
    # child so that a signal stops it even inside a native call (cli.signals); the live
    # viewer waits in Python and stops its server itself, so it runs here.
    isolate = argv is None and args.command != "view"
    outputs = [getattr(args, "output", None), getattr(args, "html", None)]
    return run_interruptible(lambda: _run(args), name=f"parallel-dyn {args.command}",
                             isolate=isolate, outputs=[o for o in outputs if isinstance(o, str)])
