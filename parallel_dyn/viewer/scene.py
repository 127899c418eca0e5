"""The Meshcat scene of a robot: its visuals, arrows, camera, poses and animations.

:class:`Scene` works on any ``meshcat.Visualizer``: one connected to a live server
(:mod:`parallel_dyn.viewer.live`) or one that records the commands in memory
(:mod:`parallel_dyn.viewer.export`). Meshcat and ``pinocchio.visualize`` are imported
when a scene is built, never when this module is.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ..errors import ViewerError
from ..model.robot import ParallelRobot
from .colors import BACKGROUND_RGB, BASE_RGB, END_EFFECTOR_RGB, TRUNK_RGB, rgb_int
from .geometry import (bounding_sphere, chain_colors, chains, description_visual_model,
                       joint_kinds, joint_list, joint_points, trunk, visual_colors, visual_model)
from .legend import Legend
from .motion import ViewerMotion
from .options import DEFAULT_MAX_FRAMES, DEFAULT_SPEED, FRAME_RATE
from .transforms import translation
from .arrows import ARC_SEGMENTS, ArrowScale, ArrowSet

#: Scene node of everything drawn, under /meshcat.
ROOT = "parallel_dyn"
#: Vertical field of view of the camera [deg].
FOV_DEG = 50.0


def meshcat():
    """The meshcat package (with its animation and geometry modules), imported on demand.

    Raises:
        ViewerError: meshcat is not installed (with the command that installs it).
    """
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports a deprecated zmq module
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat  # deferred: optional (the 'viewer' extra)
            import meshcat.animation
            import meshcat.geometry
    except ImportError as exc:
        raise ViewerError(f"the viewer needs meshcat ({exc}); install it with "
                          "pip install 'parallel-dyn[viewer]'") from None
    return meshcat


class Scene:
    """Loads a robot into a meshcat Visualizer and poses it (live or into an animation).

    Args:
        vis: a ``meshcat.Visualizer``; geometry: one of
            :data:`parallel_dyn.viewer.options.GEOMETRY_STYLES`.
    Attributes:
        visuals, style: the visual model drawn and its style ('primitives' or
        'description'); legend_chains: (label, rgb) per drawn chain; q0: the working
        mode's configuration; center, radius: bounding sphere of the framed motion [m];
        arrows: the :class:`ArrowSet` drawn, or None.
    """

    def __init__(self, vis, robot: ParallelRobot, geometry: str = "auto"):
        meshcat()
        from pinocchio.visualize import MeshcatVisualizer  # deferred: it imports meshcat

        self.vis = vis
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.visuals, self.style = visual_model(robot, geometry)
        self.gdata = pin.GeometryData(self.visuals)
        self.viz = MeshcatVisualizer(robot.model, None, self.visuals)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            self.viz.initViewer(viewer=vis)
            self.viz.loadViewerModel(rootNodeName=f"{ROOT}/robot")
        self.kinds = joint_kinds(robot)
        self.arrows: ArrowSet | None = None
        self.q0 = robot.working_mode().q_guess
        self.center, self.radius = bounding_sphere(joint_points(robot, self.q0))
        self.legend_chains = self._legend_chains()

    def _legend_chains(self) -> list[tuple[str, tuple]]:
        robot = self.robot
        if self.style == "description":  # the meshes keep their colours: the legend says which
            seen = visual_colors(robot, self.visuals)
            colors = [seen.get(k, BASE_RGB) for k in range(len(chains(robot)))]
        else:
            colors = chain_colors(robot, description_visual_model(robot))
        out = []
        if trunk(robot):
            rgb = TRUNK_RGB
            if self.style == "description":
                ids = {self.model.getJointId(n) for n in trunk(robot)}
                rgb = next((tuple(float(c) for c in g.meshColor[:3]) for g in self.visuals.geometryObjects
                            if g.parentJoint in ids), BASE_RGB)
            out.append((f"trunk: {joint_list(trunk(robot))}", rgb))
        for k, names in enumerate(chains(robot)):
            ids = {self.model.getJointId(n) for n in names}
            if any(g.parentJoint in ids and (self.style == "description" or g.name.startswith("link_"))
                   for g in self.visuals.geometryObjects):
                out.append((f"chain {k + 1}: {joint_list(names)}", colors[k]))
        out.append((f"end effector {robot.task.frame}", END_EFFECTOR_RGB))
        return out

    # -- framing ----------------------------------------------------------------------
    def frame(self, qs: np.ndarray | None = None) -> None:
        """Centre the scene on the robot (over ``qs``, shape (k, nq)) and place the camera
        from its size; hide the grid and axes, set the background."""
        qs = np.atleast_2d(self.q0 if qs is None else qs)
        pts = joint_points(self.robot, qs)
        self.center, self.radius = bounding_sphere(np.vstack([pts, self._geometry_points(qs)]))
        self.vis[ROOT].set_transform(translation(-self.center))
        self.vis["/Grid"].set_property("visible", False)
        self.vis["/Axes"].set_property("visible", False)
        self.vis["/Background"].set_property("top_color", list(BACKGROUND_RGB[0]))
        self.vis["/Background"].set_property("bottom_color", list(BACKGROUND_RGB[1]))
        direction = view_direction(pts - self.center)
        distance = 1.05 * self.radius / math.sin(math.radians(FOV_DEG / 2))
        offset = direction * distance
        cam = self.vis["/Cameras/default/rotated/<object>"]
        cam.set_property("fov", FOV_DEG)
        cam.set_property("near", max(distance / 100.0, 1e-4))
        cam.set_property("far", 100.0 * distance)
        # the camera node is rotated +90 deg about x: its (x, y, z) are world (x, z, -y)
        cam.set_property("position", [float(offset[0]), float(offset[2]), float(-offset[1])])

    def _geometry_points(self, qs: np.ndarray) -> np.ndarray:
        """World corners of every visual's bounding box over configurations, shape (k, 3) [m]."""
        if not hasattr(self, "_corners"):
            self._corners = []
            for i, g in enumerate(self.visuals.geometryObjects):
                try:
                    g.geometry.computeLocalAABB()
                    lo, hi = np.asarray(g.geometry.aabb_local.min_), np.asarray(g.geometry.aabb_local.max_)
                except (AttributeError, RuntimeError):
                    continue
                if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                    continue
                box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                for z in (lo[2], hi[2])]) * np.asarray(g.meshScale, float)
                self._corners.append((i, box))
        out = [np.zeros((0, 3))]
        for q in qs:
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateGeometryPlacements(self.model, self.data, self.visuals, self.gdata)
            for i, box in self._corners:
                M = self.gdata.oMg[i]
                out.append(box @ M.rotation.T + M.translation)
        return np.vstack(out)

    # -- arrows -------------------------------------------------------------------------
    def add_arrows(self, motion: ViewerMotion, *, force_scale: float | None = None,
                   torque_scale: float | None = None) -> list[ArrowScale]:
        """Create the arrow objects of a motion's forces and torques; return their scales.

        Straight arrows (reaction forces, prismatic actuator forces) share one scale
        [m/N]: by default the largest is drawn
        :data:`~parallel_dyn.viewer.arrows.ARROW_FRACTION` of the robot's bounding
        radius long. Curved torque arrows sweep ``torque_scale`` [deg/(N*m)]: by
        default the largest torque sweeps
        :data:`~parallel_dyn.viewer.arrows.TORQUE_SWEEP_DEG`.
        """
        mg = meshcat().geometry
        self.clear_arrows()
        self.arrows = ArrowSet(self.model, self.kinds, motion, self.radius,
                               force_scale=force_scale, torque_scale=torque_scale)
        rho = self.arrows.rho
        for a in self.arrows.scales:
            material = mg.MeshLambertMaterial(color=rgb_int(a.rgb))
            for j in a.joints:
                base = f"{ROOT}/{ArrowSet.node(a.kind, j)}"
                self.vis[f"{base}/head"].set_object(
                    mg.Cylinder(1.0, radiusTop=0.0, radiusBottom=2.4 * rho), material)
                if a.kind == "torque":
                    for i in range(ARC_SEGMENTS):
                        self.vis[f"{base}/arc{i}"].set_object(mg.Cylinder(1.0, rho), material)
                else:
                    self.vis[f"{base}/shaft"].set_object(mg.Cylinder(1.0, rho), material)
        return self.arrows.scales

    def clear_arrows(self) -> None:
        """Remove the arrows drawn by an earlier :meth:`add_arrows` (a live view that
        plays a second motion)."""
        if self.arrows is not None:
            self.vis[f"{ROOT}/arrows"].delete()
            self.arrows = None

    # -- posing ----------------------------------------------------------------------
    def _visual_poses(self, q: np.ndarray):
        """(node, 4x4 rigid transform, scale (3,)) of every visual at configuration q."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visuals, self.gdata)
        out = []
        for i, g in enumerate(self.visuals.geometryObjects):
            node = self.viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
            out.append((node, self.gdata.oMg[i].homogeneous, np.asarray(g.meshScale, float)))
        return out

    def _poses(self, motion: ViewerMotion | None, k: int, q: np.ndarray):
        """Visual poses at q, then (with a motion) the arrows' at its sample k."""
        poses = self._visual_poses(q)
        if motion is not None and self.arrows is not None:
            poses += [(f"{ROOT}/{node}", T, s) for node, T, s in self.arrows.poses(motion, k, self.data.oMi)]
        return poses

    def display(self, q: np.ndarray, motion: ViewerMotion | None = None, k: int = 0) -> None:
        """Pose the robot (and the arrows at sample k of ``motion``) in the viewer."""
        for node, T, scale in self._poses(motion, k, np.asarray(q, float)):
            self.vis[node].set_transform(T @ np.diag([*scale, 1.0]))

    def animation(self, motion: ViewerMotion, *, speed: float = DEFAULT_SPEED,
                  max_frames: int = DEFAULT_MAX_FRAMES,
                  progress: Callable[[int], None] | None = None):
        """A meshcat Animation of the motion played at ``speed`` (motion s per playback s),
        with at most ``max_frames`` key frames picked evenly among the samples."""
        mc = meshcat()
        n = len(motion.t)
        idx = np.unique(np.linspace(0, n - 1, min(max(int(max_frames), 2), n)).round().astype(int))
        anim = mc.animation.Animation(default_framerate=FRAME_RATE)
        t0 = float(motion.t[0])
        for count, k in enumerate(idx):
            frame_no = (float(motion.t[k]) - t0) / speed * FRAME_RATE
            frame = mc.animation.AnimationFrameVisualizer(anim, self.vis.path, frame_no)
            for node, T, scale in self._poses(motion, k, motion.q[k]):
                frame[node].set_transform(T)
                if not np.allclose(scale, 1.0):
                    frame[node].set_property("scale", "vector3", [float(c) for c in scale])
            if progress is not None:
                progress(count)
        return anim


def view_direction(points: np.ndarray) -> np.ndarray:
    """Unit vector from the robot towards the camera, from points (k, 3) centred on the robot.

    A planar robot is seen from the side of its plane's normal closest to +z, tilted
    by about 40 deg towards -y (or +z for a vertical plane) so that arrows normal to
    the plane stay visible; other robots from (1, -1.2, 0.9).
    """
    if len(points) >= 3:
        _, s, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
        if s[0] > 0 and s[-1] < 1e-6 * s[0]:
            n = vt[-1]
            ref_up = np.array([0.0, -0.5, 1.0])
            if n @ ref_up < 0:
                n = -n
            ref = np.array([0.0, -1.0, 0.0]) if abs(n[2]) > 0.7 else np.array([0.0, 0.0, 1.0])
            w = ref - (ref @ n) * n
            w = w / np.linalg.norm(w) if np.linalg.norm(w) > 1e-9 else np.zeros(3)
            d = n + 0.85 * w
            return d / np.linalg.norm(d)
    d = np.array([1.0, -1.2, 0.9])
    return d / np.linalg.norm(d)


def prepare(scene: Scene, motion: ViewerMotion | None, *, q: np.ndarray | None = None,
            arrows: bool = True, force_scale: float | None = None,
            torque_scale: float | None = None, speed: float = DEFAULT_SPEED) -> Legend:
    """Frame the scene, draw the arrows and the first pose; return the view's legend.

    With a motion: framed over it, its arrows drawn (when ``arrows``) and posed at its
    first sample. Without: framed on and posed at ``q`` (default: the working mode).
    """
    legend = Legend(scene.robot.name, scene.legend_chains, speed=speed)
    if motion is not None:
        scene.frame(motion.q[:: max(1, len(motion.t) // 50)])
        if arrows:
            legend.arrows = scene.add_arrows(motion, force_scale=force_scale, torque_scale=torque_scale)
        else:
            scene.clear_arrows()
        duration = float(motion.t[-1] - motion.t[0])
        label = f" ({motion.label})" if motion.label else ""
        legend.motion = (f"motion{label}: {duration:.3g} s played at {speed:g}x "
                         f"({duration / speed:.3g} s, looping)")
        legend.t0 = float(motion.t[0])
        scene.display(motion.q[0], motion, 0)
    else:
        scene.clear_arrows()
        qq = scene.q0 if q is None else np.asarray(q, float)
        scene.frame(qq)
        scene.display(qq)
    return legend
