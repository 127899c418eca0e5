"""The live viewer: a Meshcat server in a child process that never outlives this one.

:class:`LiveViewer` starts the server (``server_boot.py``) on a temporary folder that
holds the live page (``templates/live.html``) and a copy of Meshcat's script, sends
the scene to it, and writes the legend to ``legend.json`` there, which the page
polls. The server is terminated by :meth:`LiveViewer.close` (also on exit, Ctrl-C and
SIGTERM), and on Linux the kernel sends it SIGTERM if this process dies anyway.
"""
from __future__ import annotations

import atexit
import io
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import webbrowser
from collections.abc import Callable
from contextlib import redirect_stdout
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import ViewerError
from ..fileio import atomic_write_text
from ..model.robot import ParallelRobot
from .legend import Legend
from .motion import ViewerMotion
from .pages import live_page, meshcat_script
from .options import DEFAULT_MAX_FRAMES, DEFAULT_SPEED, check_playback
from .scene import Scene, meshcat, prepare

#: Seconds the Meshcat server gets to exit on SIGTERM before it is killed (it exits in
#: about 0.7 s through its IO loop; nothing of it needs saving).
SERVER_GRACE = 0.2


class LiveViewer:
    """A live Meshcat view of a robot in the browser; use it as a context manager.

    The Meshcat server runs in a child process owned by this object. It is stopped by
    :meth:`close` -- called by ``with``, at interpreter exit, and on SIGTERM (while the
    viewer is open and no other SIGTERM handler is installed, SIGTERM is turned into
    ``SystemExit``) -- and, on Linux, killed by the kernel if this process dies.
    meshcat's own messages never reach stdout.

    Example::

        with LiveViewer(robot) as viewer:
            print(viewer.url, file=sys.stderr)
            viewer.play(ViewerMotion.from_result(result))
            viewer.wait()          # until Ctrl-C / SIGTERM

    Attributes:
        url: the page to open; server_pid: the server's process id; legend: the last
        legend shown (None before :meth:`display` or :meth:`play`).
    """

    def __init__(self, robot: ParallelRobot, *, geometry: str = "auto", open_browser: bool = False,
                 startup_timeout: float = 30.0):
        mc = meshcat()
        self.robot = robot
        self.legend: Legend | None = None
        self._proc: subprocess.Popen | None = None
        self._log = tempfile.TemporaryFile()
        self._root: Path | None = None
        self._old_sigterm = None
        self._closed = False
        atexit.register(self.close)
        try:
            self._install_sigterm()
            self._start_server(startup_timeout)
            with redirect_stdout(io.StringIO()):
                self.vis = mc.Visualizer(zmq_url=self.zmq_url)
            self.scene = Scene(self.vis, robot, geometry)
            self.display(self.scene.q0)
            if open_browser:
                webbrowser.open(self.url, new=2)
        except BaseException:
            self.close()
            raise

    # -- server process -------------------------------------------------------------
    def _start_server(self, timeout: float) -> None:
        mc = meshcat()
        boot = resources.files(__package__).joinpath("server_boot.py").read_text(encoding="utf-8")
        self._root = Path(tempfile.mkdtemp(prefix="parallel_dyn_view_"))
        shutil.copy(meshcat_script(), self._root)
        (self._root / "index.html").write_text(
            live_page(title=f"parallel_dyn: {self.robot.name}"), encoding="utf-8")
        env = dict(os.environ)
        site = str(Path(mc.__file__).resolve().parent.parent)
        env["PYTHONPATH"] = site + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-c", boot, str(os.getpid()), str(self._root),
             "meshcat.servers.zmqserver"],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log, env=env,
            start_new_session=True)
        # a thread reads the server's stdout (the two URL lines, then drains it) so that
        # the wait below can time out; select() on a buffered pipe would miss lines
        lines: queue.Queue = queue.Queue()
        stream = self._proc.stdout

        def _reader():
            for raw in stream:
                lines.put(raw.decode("utf-8", "replace").strip())
            lines.put(None)

        threading.Thread(target=_reader, daemon=True).start()
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        while len(urls) < 2:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                line = lines.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            if line is None:
                break
            for key in ("zmq_url", "web_url"):
                if line.startswith(key + "="):
                    urls[key] = line[len(key) + 1:]
        if len(urls) < 2:
            self._log.seek(0)
            tail = self._log.read().decode("utf-8", "replace")[-800:]
            self._stop_server()
            raise ViewerError(f"the Meshcat server did not start within {timeout:g} s"
                              + (f": {tail.strip()}" if tail.strip() else ""))
        self.zmq_url, self.url = urls["zmq_url"], urls["web_url"]

    @property
    def server_pid(self) -> int | None:
        """Process id of the Meshcat server (None once closed)."""
        return None if self._proc is None else self._proc.pid

    def alive(self) -> bool:
        """Whether the Meshcat server is running."""
        return self._proc is not None and self._proc.poll() is None

    def _stop_server(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.poll() is None:  # a short grace, then SIGKILL: a view ends within a second
            proc.terminate()        # (close() removes the server's folder itself)
            try:
                proc.wait(timeout=SERVER_GRACE)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()

    def _install_sigterm(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
            def _exit(signum, frame):
                raise SystemExit(128 + signum)
            self._old_sigterm = signal.signal(signal.SIGTERM, _exit)

    def close(self) -> None:
        """Stop the Meshcat server and release everything (idempotent)."""
        if self._closed:
            return
        self._closed = True
        vis = getattr(self, "vis", None)
        if vis is not None:
            try:
                vis.window.zmq_socket.close(linger=0)
            except AttributeError:
                pass
        self._stop_server()
        self._log.close()
        if self._root is not None:
            shutil.rmtree(self._root, ignore_errors=True)
            self._root = None
        atexit.unregister(self.close)
        if self._old_sigterm is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._old_sigterm)
            self._old_sigterm = None

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- showing -----------------------------------------------------------------------
    def _require_open(self) -> None:
        if self._closed or not self.alive():
            raise ViewerError("the Meshcat server is not running (viewer closed or server exited)")

    def display(self, q: np.ndarray) -> Legend:
        """Show the robot at configuration q, shape (nq,), framed by the camera."""
        self._require_open()
        self.legend = prepare(self.scene, None, q=q, arrows=False, speed=DEFAULT_SPEED)
        self._publish_legend()
        return self.legend

    def play(self, motion: ViewerMotion, *, arrows: bool = True, speed: float = DEFAULT_SPEED,
             max_frames: int = DEFAULT_MAX_FRAMES, force_scale: float | None = None,
             torque_scale: float | None = None,
             progress: Callable[[int], None] | None = None) -> Legend:
        """Send the motion as an animation that the browser plays and loops.

        Arguments as in :func:`parallel_dyn.viewer.export.export_html`. Returns the legend (also on ``self.legend``).
        """
        self._require_open()
        check_playback(speed, max_frames)
        self.legend = prepare(self.scene, motion, arrows=arrows, force_scale=force_scale,
                              torque_scale=torque_scale, speed=speed)
        if len(motion.t) > 1:
            anim = self.scene.animation(motion, speed=speed, max_frames=max_frames, progress=progress)
            self.vis.set_animation(anim, play=True, repetitions=float("inf"))
        self._publish_legend()
        return self.legend

    def _publish_legend(self) -> None:
        """Write legend.json, which the live page polls."""
        if self._root is not None and self.legend is not None:
            atomic_write_text(self._root / "legend.json", json.dumps(
                {"html": self.legend.html(), "t0": self.legend.t0, "speed": self.legend.speed}))

    def wait(self, timeout: float | None = None) -> None:
        """Block until the timeout [s] (None: forever), Ctrl-C, SIGTERM, or the server exits.

        Raises:
            ViewerError: the server exited on its own.
        """
        end = None if timeout is None else time.monotonic() + timeout
        while end is None or time.monotonic() < end:
            if not self.alive():
                raise ViewerError("the Meshcat server exited")
            time.sleep(0.2)
