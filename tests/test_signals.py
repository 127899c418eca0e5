"""SIGTERM and SIGINT stop a command within about a second, even inside a long native
call, and leave no staging folder (issue 9, part 5).

Pinocchio holds the GIL during a native call, so no Python signal handler can run
then: the command runs in a supervised child process (parallel_dyn.cli.signals). The
long native call here is urdfdom parsing a URDF of 16,000 links (about 11 s, the
resource limits raised to allow it).

No test here depends on the machine's speed or load: each waits for an event (a line
the command writes, a staging folder appearing, processes appearing or gone) with a
generous bound as a hang guard only; that the supervisor stopped the command inside the
native call, instead of waiting for it to return, is read from its own message ("stopped
inside a native call after 0.6 s"), not from a stopwatch.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from parallel_dyn.importers.native import robots_dir

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the supervisor needs os.fork")


def big_urdf(path: Path, n: int = 16000) -> Path:
    """A URDF of n links welded in a binary tree: urdfdom takes about 11 s on 16,000."""
    parts = ['<robot name="big">', '<link name="l0"/>']
    for i in range(1, n):
        parts.append(f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="1" ixy="0" '
                     f'ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>')
        parts.append(f'<joint name="j{i}" type="fixed"><parent link="l{(i - 1) // 2}"/>'
                     f'<child link="l{i}"/><origin xyz="0.1 0 0"/></joint>')
    parts.append("</robot>")
    path.write_text("\n".join(parts))
    return path


@pytest.fixture(scope="module")
def big_robot(tmp_path_factory):
    folder = tmp_path_factory.mktemp("big") / "robot"
    shutil.copytree(robots_dir() / "3rrr", folder)
    big_urdf(folder / "robot.urdf")
    return folder


def processes_with(marker: str) -> list[int]:
    """Live processes whose command line contains ``marker``."""
    out = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                if marker in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace"):
                    out.append(int(pid))
            except OSError:
                pass
    return out


#: Hang guard [s] for any wait below (never reached on a working command, however loaded).
HANG_GUARD = 300.0


def wait_until(condition, what: str, timeout: float = HANG_GUARD) -> None:
    """Poll ``condition()`` until it is true; fail naming ``what`` after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"waited {timeout:g} s for {what}"
        time.sleep(0.05)


def start(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_sigterm_during_a_long_native_call_of_the_command(big_robot):
    """The command's own road (start-up, the Python checks of the URDF as written, then
    urdfdom's parse, a native call of several seconds at the end): the command logs the
    stage it enters (``PARALLEL_DYN_LOG=info``) just before the parse, and the signal
    goes 1 s later: the parse itself takes about 11 s on a quiet machine, longer under
    load, and the command needs microseconds of CPU to enter it."""
    proc = start("check", big_robot, "--no-physics", "--limit", "frames=1e6",
                 env={**os.environ, "PARALLEL_DYN_LOG": "info"})
    said = wait_for_line(proc.stderr, "building the Pinocchio model of", timeout=HANG_GUARD)
    assert said, f"the command never logged the parse: {said!r}"
    time.sleep(1.0)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=HANG_GUARD)
    assert proc.returncode == 143 and "Traceback" not in err
    # the supervisor's own account: it killed the command GRACE s after SIGTERM, inside
    # urdfdom, rather than waiting for the parse to return
    assert "interrupted (SIGTERM; stopped inside a native call after 0.6 s)" in err, err
    wait_until(lambda: processes_with(str(big_robot)) == [], "the command's child to be gone")


def wait_for_line(stream, text: str, *, timeout: float) -> str:
    """The first line of ``stream`` containing ``text`` ('' at its end or after timeout [s]);
    read by a thread, which stops at that line (the rest is left to communicate())."""
    import queue
    import threading
    lines: queue.Queue = queue.Queue()

    def read():
        for line in iter(stream.readline, ""):
            lines.put(line)
            if text in line:
                return
        lines.put("")
    threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + timeout
    while True:
        try:
            line = lines.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            return ""
        if not line or text in line:
            return line


SUPERVISED = """
import sys
from pathlib import Path
import pinocchio as pin
from parallel_dyn.cli.signals import run_interruptible
from parallel_dyn.fileio import output_directory
out, big = Path(sys.argv[1]), sys.argv[2]
def work():
    with output_directory(out) as stage:
        (stage / "half.csv").write_text("1,2")
        print("staged", flush=True)
        pin.buildModelFromUrdf(big)  # a long native call with a staging folder open
    return 0
sys.exit(run_interruptible(work, name="test", outputs=[out]))
"""


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_with_a_staging_folder_open_in_a_native_call(tmp_path, signum, code):
    big = big_urdf(tmp_path / "big.urdf")
    out = tmp_path / "work" / "out"
    out.parent.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(SUPERVISED), str(out), str(big)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "staged"
    assert any(p.name.startswith(".out.partial.") for p in out.parent.iterdir())
    time.sleep(1.0)  # inside buildModelFromUrdf now (the next statement; it parses for ~11 s)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=HANG_GUARD)
    assert proc.returncode == code and "stopped inside a native call after 0.6 s" in err, err
    assert signal.Signals(signum).name in err and "Traceback" not in err
    assert list(out.parent.iterdir()) == []  # no staging folder, no output


def test_sigterm_in_python_code_exits_cleanly_without_staging(tmp_path):
    """The paper study (a staging folder open from the start, mostly Python): the
    child unwinds on SIGTERM and removes its staging folder itself."""
    out = tmp_path / "paper"
    proc = start("paper", "-o", out, "--samples", "3000")
    wait_until(lambda: proc.poll() is not None or
               any(p.name.startswith(".paper.partial.") for p in tmp_path.iterdir()),
               "the paper study's staging folder")
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=HANG_GUARD)
    assert proc.returncode == 143 and "Traceback" not in err
    assert "native call" not in err  # it unwound by itself
    assert list(tmp_path.iterdir()) == []


def test_sigkill_of_the_supervisor_takes_the_command_with_it(big_robot):
    proc = start("check", big_robot, "--no-physics", "--limit", "frames=1e6")
    wait_until(lambda: len(processes_with(str(big_robot))) == 2, "the supervisor and its command")
    proc.kill()
    proc.communicate(timeout=HANG_GUARD)
    wait_until(lambda: processes_with(str(big_robot)) == [], "the command to die with its supervisor")
