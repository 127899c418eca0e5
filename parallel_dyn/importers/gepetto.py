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
from pathlib import Path

import pinocchio as pin

from ..errors import RobotDescriptionError, choices_text
from ..model.robot import ParallelRobot
from .cuts import Cut
from .native import build_tree_model, read_yaml
from .reduction import ImportedModel, ModelWarning, build_reduced_robot
from .spec_values import gravity_vector

#: Gepetto cut types and the full closure they declare.
GEPETTO_TYPES = {"3d": "point", "3D": "point", "6d": "frame", "6D": "frame"}
#: Joint substitutions of the Gepetto format.
JOINT_SUBSTITUTIONS = ("SPHERICAL", "FIXED", "CARDAN")
_GEPETTO_KEYS = ("closed_loop", "type", "name_mot", "joint_name", "joint_type")
_OUR_KEYS = ("end_effector", "gravity", "name", "description", "source", "license")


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
    folder = Path(folder)
    spec = read_yaml(folder / "robot.yaml") if spec is None else spec
    urdf = folder / "robot.urdf"
    if not urdf.is_file():
        raise RobotDescriptionError(str(folder), [f"URDF file 'robot.urdf' not found in {folder}"])
    model = build_tree_model(urdf)
    parts, problems = parse_gepetto_spec(spec, model, str(folder))
    gravity = gravity_vector(spec, problems)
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


__all__ = ["GEPETTO_TYPES", "JOINT_SUBSTITUTIONS", "ModelWarning", "load_gepetto",
           "load_visuals", "parse_gepetto_spec", "substitute_joints"]
