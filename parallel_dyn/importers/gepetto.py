"""Gepetto "Extended URDF" robots: the reader of the format.

The Gepetto format (example-parallel-robots, arXiv 2504.04767) is an unchanged URDF
tree plus a ``robot.yaml`` beside it with parallel lists::

    closed_loop: [[frameA, frameB], ...]   # frames that coincide when assembled
    type: ['6d', ...]                      # '3d' (points coincide) or '6d' (frames weld)
    name_mot: [joint, ...]                 # actuated joints
    joint_name: [joint, ...]               # optional joint substitutions:
    joint_type: [SPHERICAL | FIXED | CARDAN, ...]

Optional keys of our own may be added to such a file: ``end_effector``
({frame, coordinates}, as in schema 1), ``gravity``, ``name``, ``description``,
``source``, ``license``.

This module reads the format (validation, joint substitutions, visuals) into an
:class:`~parallel_dyn.importers.reduction.ImportedModel`, whose cuts are assembled
from the neutral pose; the loop reduction and the default task are the shared step
of every importer (:mod:`parallel_dyn.importers.reduction`, docs/robot-library.md).
"""
from __future__ import annotations

import io
import warnings
from contextlib import redirect_stderr
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..model.closures import LoopClosure, LoopConstraints
from ..errors import RobotDescriptionError, choices_text
from ..model.frames import FrameBatch, log3_batch
from ..model.robot import ParallelRobot
from ..model.tasks import TaskMap
from .native import build_tree_model, read_yaml

#: Gepetto cut types and the full closure they declare.
GEPETTO_TYPES = {"3d": "point", "3D": "point", "6d": "frame", "6D": "frame"}
#: Joint substitutions of the Gepetto format.
JOINT_SUBSTITUTIONS = ("SPHERICAL", "FIXED", "CARDAN")
_GEPETTO_KEYS = ("closed_loop", "type", "name_mot", "joint_name", "joint_type")
_OUR_KEYS = ("end_effector", "gravity", "name", "description", "source", "license")


# -- the subspace closure ------------------------------------------------------------------

@dataclass
class SubspaceClosure(LoopClosure):
    """The independent rows of a point or weld closure, in frame A's axes.

    Rows ``phi = E^T e`` with ``e = R_a^T (p_b - p_a)`` (``parent_kind`` 'point',
    E shape (3, r)) or ``e = [R_a^T (p_b - p_a); log3(R_a^T R_b)]`` ('frame',
    E shape (6, r)); E has orthonormal columns fixed in frame A's axes.

    Exactness: phi and K are exact at every configuration; the drift gamma is
    exact on the constraint manifold for admissible velocities (K v = 0), where
    it is used (like the core 'frame' closure). The loop applies the wrench
    ``W lam`` on body a at frame A's origin, ``W = -[R_a E_lin; R_a E_rot]``.

    Attributes:
        basis: E (see above); parent_kind: 'point' or 'frame'.
    """

    basis: np.ndarray | None = None
    parent_kind: str = "frame"

    def __post_init__(self) -> None:
        if self.parent_kind not in ("point", "frame"):
            raise ValueError(f"parent_kind must be 'point' or 'frame', got {self.parent_kind!r}")
        dim = 3 if self.parent_kind == "point" else 6
        E = np.asarray(self.basis, float)
        if E.ndim != 2 or E.shape[0] != dim or E.shape[1] < 1:
            raise ValueError(f"basis must have shape ({dim}, r >= 1), got {E.shape}")
        self.basis = E
        self.rows = E.shape[1]
        self._E = None
        self._sampler = None

    @property
    def sampler(self):
        """The sampler of this closure's two frames (rotations needed)."""
        if self._sampler is None:
            from ..model.frames import FrameSampler
            self._sampler = FrameSampler([self.frame_a_id, self.frame_b_id], rotations=True,
                                         angular_velocity=False)
        return self._sampler

    def _parts(self, fb: FrameBatch):
        pa, pb = fb.col("p", self.frame_a_id), fb.col("p", self.frame_b_id)
        Ra, Rb = fb.col("R", self.frame_a_id), fb.col("R", self.frame_b_id)
        return pa, pb, Ra, Rb

    def error_batch(self, fb: FrameBatch) -> np.ndarray:
        """The full cut error e, shape (n, 3) or (n, 6) [m, rad]."""
        pa, pb, Ra, Rb = self._parts(fb)
        lin = np.einsum("nji,nj->ni", Ra, pb - pa)
        if self.parent_kind == "point":
            return lin
        return np.concatenate([lin, log3_batch(np.swapaxes(Ra, 1, 2) @ Rb)], axis=1)

    def residual_batch(self, fb: FrameBatch) -> np.ndarray:
        """phi, shape (n, rows)."""
        return self.error_batch(fb) @ self.basis

    def error_jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """de/dq (exact), shape (n, 3 or 6, nv)."""
        pa, pb, Ra, Rb = self._parts(fb)
        Ja, Jb = fb.col("J", self.frame_a_id), fb.col("J", self.frame_b_id)
        d = pb - pa
        # d/dt R_a^T d = R_a^T (d_dot + d x w_a)
        lin = Jb[:, :3] - Ja[:, :3] + np.cross(d[:, :, None], Ja[:, 3:], axis=1)
        lin = np.einsum("nji,njx->nix", Ra, lin)
        if self.parent_kind == "point":
            return lin
        Rrel = np.swapaxes(Ra, 1, 2) @ Rb
        Jl = np.array([pin.Jlog3(R) for R in Rrel]).reshape(len(Rrel), 3, 3)
        rot = Jl @ np.swapaxes(Rb, 1, 2) @ (Jb[:, 3:] - Ja[:, 3:])
        return np.concatenate([lin, rot], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        """K, shape (n, rows, nv)."""
        return np.einsum("ir,nix->nrx", self.basis, self.error_jacobian_batch(fb))

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        """gamma, shape (n, rows): on the manifold (d = 0, R_a = R_b, K v = 0)."""
        pa, pb, Ra, Rb = self._parts(fb)
        dacc = fb.col("acc", self.frame_b_id) - fb.col("acc", self.frame_a_id)
        lin = np.einsum("nji,nj->ni", Ra, dacc[:, :3])
        if self.parent_kind == "point":
            return lin @ self.basis
        rot = np.einsum("nji,nj->ni", Rb, dacc[:, 3:])
        return np.concatenate([lin, rot], axis=1) @ self.basis

    def wrench_map_batch(self, fb: FrameBatch) -> np.ndarray:
        """W, shape (n, 6, rows): lam -> (force, torque about frame A's origin) on body a."""
        Ra = fb.col("R", self.frame_a_id)
        n, r = Ra.shape[0], self.rows
        W = np.zeros((n, 6, r))
        W[:, :3] = -Ra @ self.basis[:3]
        if self.parent_kind == "frame":
            W[:, 3:] = -Ra @ self.basis[3:]
        return W

    def residual(self, data: pin.Data) -> np.ndarray:
        """phi(q), shape (rows,); needs frame placements of the current q."""
        return self.residual_batch(self.sampler.from_data(None, data))[0]

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """K, shape (rows, nv); needs computeJointJacobians and frame placements."""
        return self.jacobian_batch(self.sampler.from_data(model, data, jacobians=True))[0]

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """gamma, shape (rows,); needs forwardKinematics(q, v, 0) and placements."""
        return self.drift_batch(self.sampler.from_data(model, data, accelerations=True))[0]


class SubspaceConstraints(LoopConstraints):
    """LoopConstraints whose closures need frame rotations (subspace closures).

    Args:
        extra_frames: frame ids the robot's batches must also read (those of a
            :class:`MultiFrameTask` beyond its first frame).
    """

    def __init__(self, closures: list[LoopClosure], extra_frames=()):
        super().__init__(closures)
        self.rotational = True
        self.frame_ids = self.frame_ids + [int(f) for f in extra_frames]


class MultiFrameTask(TaskMap):
    """Task coordinates taken from several frames (e.g. both feet of a biped).

    Coordinates are named ``<frame>.<c>`` with c in x, y, z, rx, ry, rz (same
    meaning as :class:`~parallel_dyn.model.tasks.TaskMap`, frame by frame).

    Args:
        parts: [(frame name, frame id, [coordinates])], at least one.
    """

    def __init__(self, parts):
        self.parts = [(n, int(i), list(c)) for n, i, c in parts]
        name, fid, coords = self.parts[0]
        super().__init__(name, fid, coords)
        self.maps = [TaskMap(n, i, c) for n, i, c in self.parts]
        self.coordinates = [f"{n}.{c}" for n, _, cs in self.parts for c in cs]
        self.size = len(self.coordinates)
        self._has_rot = any(m.needs_rotation for m in self.maps)
        self.frame_ids = [i for _, i, _ in self.parts]

    def value_batch(self, fb: FrameBatch) -> np.ndarray:
        return np.concatenate([m.value_batch(fb) for m in self.maps], axis=1)

    def error_batch(self, fb: FrameBatch, target: np.ndarray) -> np.ndarray:
        cuts = np.cumsum([0] + [m.size for m in self.maps])
        return np.concatenate([m.error_batch(fb, target[:, a:b])
                               for m, a, b in zip(self.maps, cuts[:-1], cuts[1:])], axis=1)

    def jacobian_batch(self, fb: FrameBatch) -> np.ndarray:
        return np.concatenate([m.jacobian_batch(fb) for m in self.maps], axis=1)

    def drift_batch(self, fb: FrameBatch) -> np.ndarray:
        return np.concatenate([m.drift_batch(fb) for m in self.maps], axis=1)

    def value(self, data: pin.Data) -> np.ndarray:
        return np.concatenate([m.value(data) for m in self.maps])

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        return np.vstack([m.jacobian(model, data) for m in self.maps])

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        return np.concatenate([m.drift(model, data) for m in self.maps])


# -- joint substitutions of the Gepetto format ----------------------------------------------

def substitute_joints(model: pin.Model, substitutions: dict[str, str]) -> pin.Model:
    """A copy of the tree with joints replaced (Gepetto's joint_name / joint_type).

    SPHERICAL: a spherical joint (quaternion, 3 dofs) at the joint's placement;
    CARDAN: a universal joint, RX then RY (named ``<joint>_X``, ``<joint>_Y``); the
    bodies and frames of the joint move to ``<joint>_Y``; FIXED: the joint is locked
    at its neutral value. Bodies, inertias and frames are kept by name.
    """
    if not substitutions:
        return model
    new = pin.Model()
    new.name = model.name
    new.gravity = model.gravity
    new.inertias[0] = model.inertias[0]  # bodies fixed to the world
    names = {0: 0}
    for j in range(1, model.njoints):
        name, parent = model.names[j], names[model.parents[j]]
        place, jm = model.jointPlacements[j], model.joints[j]
        kind = substitutions.get(name)
        if kind == "SPHERICAL":
            jid = new.addJoint(parent, pin.JointModelSpherical(), place, name)
        elif kind == "CARDAN":
            jx = new.addJoint(parent, pin.JointModelRX(), place, name + "_X")
            jid = new.addJoint(jx, pin.JointModelRY(), pin.SE3.Identity(), name + "_Y")
        else:
            jid = new.addJoint(parent, jm, place, name)
        new.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
        names[j] = jid
    for f in list(model.frames)[1:]:
        parent = names[f.parentJoint]
        pf = new.getFrameId(model.frames[f.parentFrame].name)
        new.addFrame(pin.Frame(f.name, parent, pf if pf < new.nframes else 0, f.placement,
                               f.type, f.inertia), False)
    fixed = [new.getJointId(n) for n, k in substitutions.items() if k == "FIXED"]
    if fixed:
        new = pin.buildReducedModel(new, fixed, pin.neutral(new))
    return new


# -- validation of a Gepetto robot.yaml -------------------------------------------------------

def _list_of(value, kind, n=None):
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, kind) for v in value):
        return None
    if n is not None and len(value) != n:
        return None
    return list(value)


def parse_gepetto_spec(spec: dict, model: pin.Model, source: str) -> tuple[dict, list[str]]:
    """Validate a Gepetto robot.yaml against its tree; every problem is listed.

    Returns:
        (parts, problems) with parts: cuts (list of Cut), actuated (tuple),
        substitutions ({joint: type}).
    """
    problems: list[str] = []
    valid_keys = _GEPETTO_KEYS + _OUR_KEYS
    unknown = sorted(set(spec) - set(valid_keys))
    if unknown:
        problems.append(f"unknown keys {unknown}; valid keys of a Gepetto robot.yaml: "
                        f"{', '.join(valid_keys)}")
    frames = [f.name for f in model.frames]
    joints = list(model.names[1:])
    loops = spec.get("closed_loop")
    pairs = []
    if not isinstance(loops, list) or not all(
            isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(x, str) for x in p)
            for p in loops):
        problems.append("'closed_loop' must be a list of [frame_a, frame_b] name pairs")
    else:
        pairs = [tuple(p) for p in loops]
    types = spec.get("type", ["6d"] * len(pairs))
    if not isinstance(types, list) or len(types) != len(pairs):
        problems.append(f"'type' must be a list with one entry per closed_loop pair "
                        f"({len(pairs)}), got {types!r}")
        types = ["6d"] * len(pairs)
    from .cuts import Cut  # at function level while SubspaceClosure is defined here
    cuts = []
    for k, ((fa, fb), t) in enumerate(zip(pairs, types)):
        where = f"closed_loop[{k}] ({fa}, {fb})"
        ok = True
        if t not in GEPETTO_TYPES:
            problems.append(f"{where}: unknown closure type {t!r}; valid types: "
                            f"{', '.join(GEPETTO_TYPES)}")
            ok = False
        for f in (fa, fb):
            if f not in frames:
                problems.append(f"{where}: unknown frame '{f}'; frames: {choices_text(frames)}")
                ok = False
        if ok:
            ja = model.frames[model.getFrameId(fa)].parentJoint
            jb = model.frames[model.getFrameId(fb)].parentJoint
            if ja == jb:
                problems.append(f"{where}: both frames are on the same body (joint "
                                f"'{model.names[ja]}'): a loop must join two bodies")
                ok = False
        if ok:
            cuts.append(Cut(f"loop{k + 1}", fa, fb, GEPETTO_TYPES[t]))
    act = _list_of(spec.get("name_mot"), str)
    if not act:
        problems.append("'name_mot' must be a non-empty list of actuated joint names")
        act = []
    for j in act:
        if j not in joints:
            problems.append(f"name_mot: unknown joint '{j}'; joints: {choices_text(joints)}")
        elif model.joints[model.getJointId(j)].nv != 1:
            problems.append(f"name_mot: joint '{j}' has {model.joints[model.getJointId(j)].nv} "
                            "dofs; actuated joints must have one")
    if len(set(act)) != len(act):
        problems.append("name_mot names a joint twice")
    subs = {}
    jn, jt = spec.get("joint_name"), spec.get("joint_type")
    if jn is not None or jt is not None:
        jn_l, jt_l = _list_of(jn or [], str), _list_of(jt or [], str)
        if jn_l is None or jt_l is None or len(jn_l) != len(jt_l):
            problems.append("'joint_name' and 'joint_type' must be lists of the same length")
        else:
            for j, t in zip(jn_l, jt_l):
                if j not in joints:
                    problems.append(f"joint_name: unknown joint '{j}'; joints: {choices_text(joints)}")
                elif t not in JOINT_SUBSTITUTIONS:
                    problems.append(f"joint_type of '{j}': unknown type {t!r}; valid types: "
                                    f"{', '.join(JOINT_SUBSTITUTIONS)}")
                elif j in act:
                    problems.append(f"joint '{j}' is actuated and cannot be substituted")
                else:
                    subs[j] = t
    return {"cuts": cuts, "actuated": tuple(act), "substitutions": subs}, problems


# -- visuals ----------------------------------------------------------------------------------

def load_visuals(model: pin.Model, urdf: Path, package_dirs) -> object | None:
    """The URDF's visual GeometryModel, or None with a ModelWarning (missing meshes...)."""
    from .reduction import ModelWarning  # see parse_gepetto_spec
    err = io.StringIO()
    try:
        with redirect_stderr(err):
            return pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL,
                                         package_dirs=[str(d) for d in package_dirs])
    except (ValueError, RuntimeError, OSError) as exc:
        warnings.warn(f"{urdf}: visuals not loaded ({exc}); the robot has no visual model, "
                      "its dynamics are unaffected", ModelWarning, stacklevel=3)
        return None


# -- the loader -------------------------------------------------------------------------------

def load_gepetto(folder: str | Path, spec: dict | None = None) -> ParallelRobot:
    """Load a Gepetto Extended-URDF robot folder (robot.urdf + robot.yaml).

    Steps: validate the YAML against the tree (every problem at once), substitute
    joints, then the shared step of every importer from the neutral pose
    (:func:`~parallel_dyn.importers.reduction.build_reduced_robot`: assembly, loop
    reduction, task, mobility check). Missing meshes give a ``ModelWarning`` and no
    visual model.

    Args:
        folder: the robot folder; spec: its parsed robot.yaml (read when None).
    Raises:
        RobotDescriptionError: every problem of the description.
        AssemblyError: the cuts cannot be closed from the neutral pose.
    """
    from .reduction import ImportedModel, build_reduced_robot  # see parse_gepetto_spec
    folder = Path(folder)
    spec = read_yaml(folder / "robot.yaml") if spec is None else spec
    urdf = folder / "robot.urdf"
    if not urdf.is_file():
        raise RobotDescriptionError(str(folder), [f"URDF file 'robot.urdf' not found in {folder}"])
    model = build_tree_model(urdf)
    parts, problems = parse_gepetto_spec(spec, model, str(folder))
    g = spec.get("gravity", [0.0, 0.0, -9.81])
    try:
        gravity = np.asarray(g, float).reshape(3)
    except (TypeError, ValueError):
        problems.append(f"'gravity' must be 3 numbers [m/s^2], got {g!r}")
        gravity = np.array([0.0, 0.0, -9.81])
    if problems:
        raise RobotDescriptionError(str(folder), problems)
    model = substitute_joints(model, parts["substitutions"])
    imported = ImportedModel(model=model, cuts=parts["cuts"], q0=pin.neutral(model),
                             start="neutral pose", actuation_sets={"name_mot": parts["actuated"]},
                             gravity=gravity, source=str(folder))
    return build_reduced_robot(
        imported, name=str(spec.get("name", folder.name)), mode="neutral", folder=folder,
        end_effector=spec.get("end_effector"),
        visuals=lambda reduced: load_visuals(reduced, urdf, [folder]),
        meta={"description": spec.get("description", f"Gepetto Extended-URDF robot {folder.name}"),
              "source": spec.get("source", "Gepetto example-parallel-robots"),
              "license": spec.get("license", ""),
              "format": "gepetto"})


__all__ = ["GEPETTO_TYPES", "JOINT_SUBSTITUTIONS", "MultiFrameTask", "SubspaceClosure",
           "SubspaceConstraints", "load_gepetto", "load_visuals", "parse_gepetto_spec",
           "substitute_joints"]
