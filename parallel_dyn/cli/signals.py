"""SIGTERM and SIGINT honoured within about a second, even during a long native call.

Pinocchio's bindings hold the GIL for the whole of a native call (a large URDF keeps
``buildModelFromUrdf`` busy for seconds to minutes): no Python signal handler, in any
thread, runs until it returns. So the command runs in a child process (``os.fork``,
before any heavy import) and this process only supervises it:

- on SIGTERM or SIGINT it forwards SIGTERM to the child, whose handler turns it into
  a normal exit (SystemExit: staging folders are removed by their ``finally``) as
  soon as the child is back in Python code;
- the child's handler, the moment it runs, tells the supervisor so (a byte on a pipe):
  from then on the child is unwinding in Python (removing its staging folders,
  publishing what a resumable command keeps), and the supervisor waits for it to
  exit, however loaded the machine (bounded by :data:`CLEANUP_LIMIT` as a hang guard);
- if the handler has not run after :data:`GRACE` seconds (the child is inside a
  native call), the child is killed (SIGKILL), and this process removes the staging
  folders it left beside the outputs (their names carry the child's process id; see
  :func:`parallel_dyn.fileio.clean_stale_stages`);
- it exits with 128 + the signal number (143 for SIGTERM, 130 for SIGINT) and one
  line on stderr.

The child dies with its supervisor (Linux ``PR_SET_PDEATHSIG``), so even a SIGKILL of
the supervisor leaves no computation running; the next run into the same output
cleans what it left. Without ``os.fork`` (Windows), or when ``isolate`` is False (the
Python API ``parallel_dyn.cli.main([...])`` as used by tests, and the live viewer,
which waits in Python), the command runs in this process and SIGTERM becomes
SystemExit there.
"""
from __future__ import annotations

import os
import signal
import sys
import time

#: Seconds a child gets to show it is back in Python (its SIGTERM handler ran) before
#: it is killed as stuck inside a native call.
GRACE = 0.6
#: Seconds a child whose handler ran may take to unwind before it is killed anyway (a
#: hang guard: unwinding takes milliseconds on a quiet machine, seconds under load).
CLEANUP_LIMIT = 120.0
_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class _Interrupted(Exception):
    def __init__(self, signum: int):
        self.signum = signum


def _raise_interrupted(signum, frame):
    raise _Interrupted(signum)


def _exit_on_signal(signum, frame):  # in the command's process: unwind, run cleanups
    raise SystemExit(128 + signum)


def _acknowledging(fd: int):
    """The child's handler: tell the supervisor (one byte on ``fd``) that it runs, so in
    Python code, then unwind like :func:`_exit_on_signal`."""
    def handler(signum, frame):
        try:
            os.write(fd, b"!")
        except OSError:
            pass
        raise SystemExit(128 + signum)
    return handler


def _die_with_parent(parent: int) -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux only)."""
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before prctl
        os._exit(1)


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def run_in_process(work, *, name: str) -> int:
    """Run ``work()`` here; SIGTERM ends it like Ctrl-C, with its cleanups.

    SIGINT is Ctrl-C (KeyboardInterrupt) even when the process inherited it ignored (a
    command started in the background by a non-interactive shell has SIGINT set to
    SIG_IGN, and Python then installs no handler: ``kill -INT`` did nothing), as the
    supervisor of :func:`run_interruptible` does for its child."""
    previous = signal.signal(signal.SIGTERM, _exit_on_signal)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return work()
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:
        if isinstance(exc.code, int) and exc.code > 128:
            print(f"{name}: interrupted ({_signal_name(exc.code - 128)})", file=sys.stderr)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def run_interruptible(work, *, name: str, isolate: bool = True, outputs=()) -> int:
    """Run ``work() -> int`` so that SIGTERM and SIGINT stop it within about a second.

    Args:
        work: the command; its return value is the exit status.
        name: the command's name, for the message.
        isolate: run it in a supervised child process (see the module docstring);
            False, or no ``os.fork``: in this process.
        outputs: the output paths of the command, whose staging folders are removed
            when the child has to be killed.
    Returns:
        the exit status: the command's, or 128 + the signal number.
    """
    if not isolate or not hasattr(os, "fork"):
        return run_in_process(work, name=name)
    sys.stdout.flush()
    sys.stderr.flush()
    parent = os.getpid()
    ack_read, ack_write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the command
        os.close(ack_read)
        for s in _SIGNALS:
            signal.signal(s, _acknowledging(ack_write))
        _die_with_parent(parent)
        try:
            code = work()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:  # a bug: let Python print it, then exit 1
            import traceback
            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(int(code or 0) & 0xFF)
    os.close(ack_write)
    previous = {s: signal.signal(s, _raise_interrupted) for s in _SIGNALS}
    try:
        try:
            _, status = os.waitpid(pid, 0)
            return os.waitstatus_to_exitcode(status) if hasattr(os, "waitstatus_to_exitcode") \
                else (status >> 8)
        except _Interrupted as sig:
            for s in _SIGNALS:  # a second signal does not interrupt the cleanup
                signal.signal(s, signal.SIG_IGN)
            how = _stop(pid, ack_read)
            _clean(outputs)
            print(f"{name}: interrupted ({_signal_name(sig.signum)}{how})", file=sys.stderr)
            return 128 + sig.signum
    finally:
        os.close(ack_read)
        for s, h in previous.items():
            signal.signal(s, h)


def _stop(pid: int, ack_fd: int) -> str:
    """SIGTERM; then, if the child's handler does not answer on ``ack_fd`` within GRACE
    seconds (a native call holds it), SIGKILL; once it has answered, the child's own
    unwinding is waited for (up to CLEANUP_LIMIT). Reaps the child.

    Returns: "" when it exited by itself, else how it was stopped (for the message)."""
    import select
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    answered = False
    deadline = time.monotonic() + GRACE
    while True:
        done, _ = os.waitpid(pid, os.WNOHANG)
        if done:
            return ""
        if not answered and select.select([ack_fd], [], [], 0)[0]:
            answered = True  # in Python, unwinding: wait for it, not for the clock
            deadline = time.monotonic() + CLEANUP_LIMIT
        if time.monotonic() >= deadline:
            break
        time.sleep(0.02)
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    os.waitpid(pid, 0)
    if answered:
        return f"; killed after {CLEANUP_LIMIT:g} s of cleanup"
    return f"; stopped inside a native call after {GRACE} s"


def _clean(outputs) -> None:
    from ..fileio import clean_stale_stages
    for out in outputs:
        if out:
            clean_stale_stages(out)
