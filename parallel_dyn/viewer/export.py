"""Self-contained HTML views: the scene recorded in memory, written as one page.

No server is started: a stand-in for Meshcat's window records the scene commands
(as Meshcat's server would hold them), and :func:`parallel_dyn.viewer.pages.standalone_page`
inlines them with Meshcat's script and the legend. Append ``#t=0.25`` to the file's
URL to freeze the motion at t = 0.25 s (motion time).

Never destroy a user's file: :func:`export_html` refuses an existing file unless
``force`` is given, and never writes over one of the view's own inputs (the robot's
description files, the motion files being read), even with ``force``. The page is
written atomically: complete or absent.
"""
from __future__ import annotations

import base64
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from ..errors import ViewerError
from ..output_file import check_output_file, write_output_file
from ..model.robot import ParallelRobot
from .legend import Legend
from .motion import ViewerMotion
from .pages import standalone_page, viewer_js
from .options import DEFAULT_MAX_FRAMES, DEFAULT_SPEED, check_playback
from .scene import Scene, meshcat, prepare

#: Files of a folder that are a robot's description (when the folder is not a robot
#: folder of its own, e.g. the folder of an MJCF file).
DESCRIPTION_SUFFIXES = (".urdf", ".xacro", ".srdf", ".yaml", ".yml", ".xml", ".sdf", ".mjcf")
_MAX_LISTED = 10_000  # files listed from one robot folder


class RecordingWindow:
    """Stands in for meshcat's ViewerWindow: keeps the scene tree in memory.

    It applies the commands the way meshcat's server does (set_object resets the
    node's properties, delete removes a subtree), so :meth:`commands` is the scene a
    browser would receive, in order, with the animation last.
    """

    def __init__(self):
        from meshcat.servers.tree import SceneTree  # deferred: optional (the 'viewer' extra)
        self._tree_factory = SceneTree
        self.tree = SceneTree()
        self.animation: bytes | None = None

    def _node(self, path: list[str]):
        node = self.tree
        for p in path:
            node = node[p]
        return node

    def send(self, command) -> None:
        """Apply one Meshcat command to the recorded tree."""
        import umsgpack  # deferred: meshcat's dependency (the 'viewer' extra)
        cmd = command.lower()
        data = umsgpack.packb(cmd)
        kind = cmd["type"]
        path = [p for p in str(cmd.get("path", "")).split("/") if p]
        if kind == "set_animation":
            self.animation = data
        elif kind == "set_object":
            node = self._node(path)
            node.object = data
            node.properties = []
        elif kind == "set_transform":
            self._node(path).transform = data
        elif kind == "set_property":
            self._node(path).properties.append(data)
        elif kind == "delete":
            if path:
                parent = self._node(path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = self._tree_factory()

    def commands(self) -> list[bytes]:
        """The scene as msgpack commands, tree order, the animation last."""
        from meshcat.servers.tree import walk  # deferred: optional (the 'viewer' extra)
        out = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out


def scene_html(robot: ParallelRobot, *, motion: ViewerMotion | None = None, q: np.ndarray | None = None,
               arrows: bool = True, speed: float = DEFAULT_SPEED, max_frames: int = DEFAULT_MAX_FRAMES,
               force_scale: float | None = None, torque_scale: float | None = None,
               geometry: str = "auto", title: str | None = None,
               progress: Callable[[int], None] | None = None) -> tuple[str, Legend]:
    """The self-contained HTML page of a view, and its legend (arguments of :func:`export_html`)."""
    check_playback(speed, max_frames)
    mc = meshcat()
    window = RecordingWindow()
    vis = mc.Visualizer(window=window)
    scene = Scene(vis, robot, geometry)
    legend = prepare(scene, motion, q=q, arrows=arrows, force_scale=force_scale,
                     torque_scale=torque_scale, speed=speed)
    if motion is not None and len(motion.t) > 1:
        anim = scene.animation(motion, speed=speed, max_frames=max_frames, progress=progress)
        vis.set_animation(anim, play=True, repetitions=float("inf"))
    blobs = [base64.b64encode(b).decode("ascii") for b in window.commands()]
    page = standalone_page(title=title or f"parallel_dyn: {robot.name}", legend_html=legend.html(),
                           viewer_js=viewer_js(), commands_json=json.dumps(blobs), t0=legend.t0,
                           speed=speed)
    return page, legend


# --------------------------------------------------------------------------------------
# The target file: checked before the work, never a file the view reads
# --------------------------------------------------------------------------------------
def folder_inputs(folder: str | Path, what: str) -> dict[Path, str]:
    """The files of a robot's folder that are its description, {path: role}.

    A robot folder (holding ``robot.yaml``) belongs to its robot as a whole: every
    file under it (up to 10,000). Any other folder (the folder of an MJCF or SDF
    file) contributes its description files (:data:`DESCRIPTION_SUFFIXES`).
    """
    folder = Path(folder)
    out: dict[Path, str] = {}
    if not folder.is_dir():
        return out
    if (folder / "robot.yaml").is_file():
        for root, _, names in os.walk(folder):
            for n in names:
                out[Path(root) / n] = f"one of the files of {what} (folder {folder})"
                if len(out) >= _MAX_LISTED:
                    return out
        return out
    for p in folder.iterdir():
        if p.suffix.lower() in DESCRIPTION_SUFFIXES and p.is_file():
            out[p] = f"a description file of {what}"
    return out


def protected_inputs(robot: ParallelRobot | None = None,
                     motion: ViewerMotion | None = None) -> dict[Path, str]:
    """The files a view reads and an export never writes over, {path: role}: the robot's
    description (:func:`folder_inputs` of its folder, its meshes, its source file) and
    the files the motion was read from (:attr:`ViewerMotion.sources`)."""
    out: dict[Path, str] = {}
    if robot is not None:
        what = f"robot '{robot.name}'"
        if robot.folder is not None:
            out.update(folder_inputs(robot.folder, what))
        geoms = getattr(robot.visual_model, "geometryObjects", ())
        for g in geoms:
            mesh = Path(str(getattr(g, "meshPath", "")))
            if mesh.name and mesh.is_file():
                out.setdefault(mesh, f"a mesh of {what}")
        source = Path(str(robot.meta.get("source", "")))
        if source.name and source.is_file():
            out.setdefault(source, f"the description file of {what}")
    if motion is not None:
        for p in motion.sources:
            out.setdefault(Path(p), "a motion file being read")
    return out


def check_html_path(path: str | Path, *, force: bool = False,
                    inputs: Mapping[Path, str] | None = None) -> Path:
    """Validate the target of :func:`export_html` before any work: the one-file output
    guard of every command (:func:`parallel_dyn.output_file.check_output_file`).

    It must be a file path in an existing, writable folder; an existing file only
    with ``force``, and never one of ``inputs`` (see :func:`protected_inputs`) or a
    file this run reads, even with ``force``.

    Returns:
        the path (``~`` expanded).
    Raises:
        ViewerError: naming the file, the problem and what to give instead.
    """
    return check_output_file(path, force=force, inputs=inputs, what="the HTML view",
                             error=ViewerError)


def export_html(robot: ParallelRobot, path: str | Path, *, motion: ViewerMotion | None = None,
                q: np.ndarray | None = None, arrows: bool = True, speed: float = DEFAULT_SPEED,
                max_frames: int = DEFAULT_MAX_FRAMES, force_scale: float | None = None,
                torque_scale: float | None = None, geometry: str = "auto", title: str | None = None,
                force: bool = False, progress: Callable[[int], None] | None = None) -> Legend:
    """Write a self-contained HTML view of the robot (offline; no server is started).

    Args:
        path: the HTML file to write (atomically: complete or absent).
        motion: a motion to animate (plays and loops on open); ``#t=T`` appended to the
            URL freezes it at motion time T [s]. Without it the robot is shown at ``q``.
        q: configuration, shape (nq,), when there is no motion (default: the working mode).
        arrows: draw force and torque arrows when the motion carries them.
        speed: playback speed (motion seconds per playback second), > 0.
        max_frames: most key frames of the animation (samples are picked evenly; the
            browser interpolates between them).
        force_scale: straight arrow length per newton [m/N]; default: the largest force
            is drawn half as long as the robot's bounding radius.
        torque_scale: angle swept by curved torque arrows per N*m [deg/(N*m)]; default:
            the largest torque sweeps 270 deg. Give the scales of one export
            (``legend.force_scale``, ``legend.torque_scale``) to another to compare motions.
        geometry: one of :data:`~parallel_dyn.viewer.options.GEOMETRY_STYLES`.
        title: the page title (default ``parallel_dyn: <robot>``).
        force: replace an existing file (never one of the view's inputs).
        progress: optional callable(k) after each animation frame.
    Returns:
        the :class:`~parallel_dyn.viewer.legend.Legend` (chains, arrow scales) of the page.
    Raises:
        ViewerError: ``path`` is a folder, is in a missing or read-only folder, exists
        (without ``force``), or is one of the view's inputs (:func:`check_html_path`,
        checked before the page is built).
    """
    inputs = protected_inputs(robot, motion)
    path = check_html_path(path, force=force, inputs=inputs)
    page, legend = scene_html(robot, motion=motion, q=q, arrows=arrows, speed=speed,
                              max_frames=max_frames, force_scale=force_scale,
                              torque_scale=torque_scale, geometry=geometry, title=title,
                              progress=progress)
    write_output_file(path, page, force=force, inputs=inputs, what="the HTML view",
                      error=ViewerError)
    return legend
