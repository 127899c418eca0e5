"""The ``parallel-dyn`` command line: thin wrappers that parse, call the library, write files.

Each sub-command is a module of this package with ``add_parser(subparsers)`` and
``run(args) -> int``. Exit status: 0 success; 2 a user error (a
:class:`ParallelDynError` or an unreadable/unwritable file: one message on
stderr, no traceback, no partial output); 3 the command ran but its verdict is
negative (``check`` found problems, ``verify`` or ``paper`` missed a target).
"""
from __future__ import annotations

import argparse
import importlib
import signal
import sys

#: Sub-command modules, in the order ``--help`` lists them.
COMMANDS = ("paper", "inverse_dynamics", "simulate", "verify", "view", "workspace",
            "list_robots", "info", "check", "generate", "export_mjcf", "bench")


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
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line on stderr, without the library's source line."""
    print(f"parallel-dyn: warning: {message}", file=sys.stderr)


def _terminate(signum, frame):  # SIGTERM -> normal exit, so cleanups run
    raise SystemExit(128 + signum)


def main(argv=None) -> int:
    """Entry point of ``parallel-dyn`` and ``python -m parallel_dyn``."""
    import warnings

    from ..errors import ParallelDynError
    signal.signal(signal.SIGTERM, _terminate)
    warnings.showwarning = _show_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except ParallelDynError as exc:
        print(f"parallel-dyn {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file the user named cannot be read or written
        print(f"parallel-dyn {args.command}: error: {exc.strerror or exc}: "
              f"{exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"parallel-dyn {args.command}: interrupted", file=sys.stderr)
        return 130
