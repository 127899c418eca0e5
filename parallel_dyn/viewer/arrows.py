"""Force and torque arrows: one scale per kind for a whole motion, and their poses.

Straight arrows show the reaction force at each passive joint [N] (the force the joint
transmits to its child body) and prismatic actuator forces [N]; curved arrows show
revolute actuator torques [N*m], turning about the joint axis in the torque's sense
through an angle proportional to it. Every arrow is made of unit three.js cylinders
(axis y): a cone head, and a shaft or :data:`ARC_SEGMENTS` arc pieces, each posed by a
rigid transform and a scale. Nothing here talks to Meshcat: :class:`ArrowSet` gives
node names and poses that the scene sends.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..units import EFFORT_UNITS
from .colors import FORCE_RGB, TORQUE_RGB
from .transforms import rigid, rotation_y_to, rotation_z_to, translation

#: Longest straight arrow, as a fraction of the radius of the sphere that bounds the robot.
ARROW_FRACTION = 0.5
#: Angle swept by the curved arrow of the largest torque [deg].
TORQUE_SWEEP_DEG = 270.0
#: Curved arrows never close the circle: they stop at this angle [deg].
MAX_SWEEP_DEG = 345.0
#: Cylinder pieces of a curved arrow.
ARC_SEGMENTS = 24


@dataclass
class ArrowScale:
    """One kind of arrow: colour, scale and range.

    Attributes:
        kind: 'force' (reaction force at passive joints, straight), 'torque' (revolute
            actuator torque, a curved arrow turning about the joint axis) or
            'actuator_force' (prismatic actuator force, straight along the axis);
        joints: the joints that carry one;
        scale: [m/N] for straight arrows (length per newton), [deg/(N*m)] for curved
            ones (swept angle per N*m); peak: largest magnitude along the motion [N or N*m];
        unit: 'N' or 'N*m'; rgb: colour.
    """

    kind: str
    joints: tuple[str, ...]
    scale: float
    peak: float
    unit: str
    rgb: tuple

    def describe(self) -> str:
        """One line: what the arrows show and their scale."""
        joints = ", ".join(self.joints)
        what = {"force": f"reaction force at {joints} (on the child link)",
                "torque": f"actuator torque at {joints} (curved arrow: turning sense, swept angle)",
                "actuator_force": f"actuator force at {joints} (along the joint axis)"}[self.kind]
        if self.scale <= 0:
            return f"{what}: zero along the motion"
        if self.kind == "torque":
            clip = (f" (arcs stop at {MAX_SWEEP_DEG:g} deg = {MAX_SWEEP_DEG / self.scale:.3g} "
                    f"{self.unit})") if self.clipped else ""
            return (f"{what}: 90 deg = {90.0 / self.scale:.3g} {self.unit}, "
                    f"peak {self.peak:.3g} {self.unit}{clip}")
        ref = nice_length(self.peak * self.scale)
        return (f"{what}: {ref * 100:.3g} cm = {ref / self.scale:.3g} {self.unit}, "
                f"peak {self.peak:.3g} {self.unit}")

    @property
    def clipped(self) -> bool:
        """Whether the largest value exceeds what a curved arrow can sweep."""
        return self.kind == "torque" and self.peak * self.scale > MAX_SWEEP_DEG


def nice_length(x: float) -> float:
    """A round length near x (1, 2 or 5 times a power of ten) [m]."""
    if x <= 0:
        return 0.01
    e = math.floor(math.log10(x))
    for m in (5, 2, 1):
        if m * 10**e <= x:
            return m * 10**e
    return 10**e


class ArrowSet:
    """The arrows of one motion on one robot: their scales, parts and poses.

    Args:
        model: the robot's Pinocchio model; kinds: {joint id: (kind, unit axis in the
            joint frame)} as :func:`parallel_dyn.viewer.geometry.joint_kinds` gives;
        motion: a :class:`~parallel_dyn.viewer.motion.ViewerMotion`;
        radius: radius of the sphere bounding the robot [m] (sets sizes and default scales);
        force_scale: straight arrow length per newton [m/N]; default: the largest
            force is :data:`ARROW_FRACTION` of ``radius`` long;
        torque_scale: curved arrow sweep per N*m [deg/(N*m)]; default: the largest
            torque sweeps :data:`TORQUE_SWEEP_DEG`.
    Attributes:
        scales: the :class:`ArrowScale` of each kind drawn; rho: shaft radius [m].
    """

    def __init__(self, model: pin.Model, kinds: dict, motion, radius: float, *,
                 force_scale: float | None = None, torque_scale: float | None = None):
        self.model = model
        self.kinds = kinds
        self.radius = radius
        self.scales: list[ArrowScale] = []
        kind_of = {j: kinds.get(model.getJointId(j), ("other",))[0] for j in motion.actuated}
        tau = motion.tau
        forces = tuple(j for j in motion.joint_forces if model.existJointName(j))
        linear = tuple(j for j in motion.actuated if kind_of[j] == "prismatic") if tau is not None else ()
        rotary = tuple(j for j in motion.actuated if kind_of[j] == "revolute") if tau is not None else ()
        peaks = [float(np.linalg.norm(motion.joint_forces[j], axis=1).max()) for j in forces]
        peaks += [float(np.abs(tau[:, motion.actuated.index(j)]).max()) for j in linear]
        f_peak = max(peaks, default=0.0)
        f_scale = force_scale if force_scale is not None else \
            (ARROW_FRACTION * radius / f_peak if f_peak > 0 else 0.0)
        if forces:
            peak = max(peaks[:len(forces)])
            self.scales.append(ArrowScale("force", forces, f_scale, peak, "N", FORCE_RGB))
        if linear:
            peak = max(peaks[len(forces):])
            self.scales.append(ArrowScale("actuator_force", linear, f_scale, peak,
                                          EFFORT_UNITS["prismatic"], TORQUE_RGB))
        if rotary:
            peak = float(np.abs(tau[:, [motion.actuated.index(j) for j in rotary]]).max())
            t_scale = torque_scale if torque_scale is not None else \
                (TORQUE_SWEEP_DEG / peak if peak > 0 else 0.0)
            self.scales.append(ArrowScale("torque", rotary, t_scale, peak,
                                          EFFORT_UNITS["revolute"], TORQUE_RGB))

        self.rho = 0.012 * radius           # shaft radius [m]
        self.arc_radius = 0.1 * radius      # curved arrows' radius [m]
        self.arc_lift = 0.05 * radius       # curved arrows sit above the joint [m]
        self._arc_ref = {j: self._arc_reference(model.getJointId(j))
                         for a in self.scales if a.kind == "torque" for j in a.joints}

    @staticmethod
    def node(kind: str, joint: str) -> str:
        """The scene node (relative to the scene root) of one arrow."""
        return f"arrows/{kind}_{joint}"

    def _arc_reference(self, jid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(axis, e1, e2) in the joint frame: e1 points along the child link when it can."""
        axis = self.kinds[jid][1]
        targets = [self.model.jointPlacements[c].translation for c in range(jid + 1, self.model.njoints)
                   if self.model.parents[c] == jid]
        targets += [f.placement.translation for f in self.model.frames if f.parentJoint == jid]
        e1 = None
        for p in targets:
            v = p - (p @ axis) * axis
            if np.linalg.norm(v) > 1e-9:
                e1 = v / np.linalg.norm(v)
                break
        if e1 is None:
            e1 = rotation_z_to(axis)[:, 0]
        return axis, e1, np.cross(axis, e1)

    def poses(self, motion, k: int, oMi) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(node, 4x4 rigid transform, scale (3,)) of every arrow part at sample k.

        Args:
            oMi: joint placements at sample k (``data.oMi`` after forward kinematics).
        """
        out = []
        tiny = np.full(3, 1e-6)
        for a in self.scales:
            for j in a.joints:
                jid = self.model.getJointId(j)
                M = oMi[jid]
                base = self.node(a.kind, j)
                if a.kind == "torque":
                    out += self._arc_poses(base, M, self._arc_ref[j],
                                           motion.tau[k, motion.actuated.index(j)] * a.scale)
                    continue
                if a.kind == "force":
                    vec = motion.joint_forces[j][k]
                else:
                    vec = motion.tau[k, motion.actuated.index(j)] * (M.rotation @ self.kinds[jid][1])
                length = float(np.linalg.norm(vec)) * a.scale
                if length < 1e-6 * self.radius:
                    out += [(f"{base}/shaft", translation(M.translation), tiny),
                            (f"{base}/head", translation(M.translation), tiny)]
                    continue
                d = vec / np.linalg.norm(vec)
                R = rotation_y_to(d)
                head_len = 6.0 * self.rho
                h = min(head_len, 0.4 * length)
                s = length - h
                w = h / head_len
                out += [(f"{base}/shaft", rigid(R, M.translation + d * (0.5 * s)), np.array([1.0, s, 1.0])),
                        (f"{base}/head", rigid(R, M.translation + d * (s + 0.5 * h)), np.array([w, h, w]))]
        return out

    def _arc_poses(self, base: str, M: pin.SE3, ref, sweep_deg: float):
        """Poses of a curved arrow that turns ``sweep_deg`` about the joint axis (sign: sense)."""
        axis, e1, e2 = (M.rotation @ v for v in ref)
        centre = M.translation + self.arc_lift * axis
        rho_a = self.arc_radius
        sense = 1.0 if sweep_deg >= 0 else -1.0
        phi = math.radians(min(abs(sweep_deg), MAX_SWEEP_DEG))
        head_len = 4.0 * self.rho
        head_angle = head_len / rho_a
        body = max(phi - head_angle, 0.0)
        w = min(1.0, phi / head_angle) if head_angle > 0 else 1.0

        def point(psi):
            th = sense * psi
            return centre + rho_a * (math.cos(th) * e1 + math.sin(th) * e2)

        # Segment i always lies on its own stretch [i, i+1] * step of the circle and
        # grows from its start, so that the browser's interpolation between key frames
        # keeps every piece on the arc (a hidden piece is a dot at its start).
        out = []
        step = math.radians(MAX_SWEEP_DEG) / ARC_SEGMENTS
        tiny = np.full(3, 1e-6)
        for i in range(ARC_SEGMENTS):
            lo = i * step
            hi = min(lo + step, body)
            pa = point(lo)
            nominal = point(lo + step) - pa
            if hi <= lo + 1e-9:
                out.append((f"{base}/arc{i}", rigid(rotation_y_to(nominal), pa), tiny))
                continue
            pb = point(hi)
            chord = pb - pa
            length = float(np.linalg.norm(chord)) + self.rho * math.tan(0.5 * (hi - lo))
            out.append((f"{base}/arc{i}", rigid(rotation_y_to(chord), 0.5 * (pa + pb)),
                        np.array([1.0, length, 1.0])))
        if phi < 1e-6:
            out.append((f"{base}/head", translation(point(0.0)), tiny))
        else:
            th = sense * body
            tangent = sense * (-math.sin(th) * e1 + math.cos(th) * e2)
            h = head_len * w
            out.append((f"{base}/head", rigid(rotation_y_to(tangent), point(body) + 0.5 * h * tangent),
                        np.array([w, h, w])))
        return out
