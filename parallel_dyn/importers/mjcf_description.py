"""An MJCF file written by ``parallel-dyn export-mjcf``, read back as the same robot.

The export (:mod:`parallel_dyn.simulation.mjcf_description`) keeps in the file what
MuJoCo's elements alone would lose: the working modes as ``<keyframe>`` keys (the
assembled configurations, so the same assembly branch), the actuator limits as the
joints' ``actuatorfrcrange``, and in ``<custom><text name="parallel_dyn:robot">`` (JSON)
the closures as robot.yaml ``loops`` entries, the actuation sets, passive joints,
end effector, each mode's task point, branch requirement and guess, the closed-form
inverse kinematics, name and provenance. When that text is present,
:func:`load_described` builds the robot from it instead of guessing from the
equalities (no reduction, no chosen task):

- a body MuJoCo holds several joints in (the export merges massless bodies into their
  child) is one composite joint for Pinocchio's parser: it is split back into its
  joints with massless bodies between them, as in the original tree;
- the auxiliary sliding bodies the export adds for ``prismatic`` closures are removed
  and their share of the block's inertia given back to it;
- each closure and task frame gets back its own name (a frame at the site the export
  put there);
- the closures are rebuilt by type (the same rows as the original, not MuJoCo's
  equalities), every working mode from its key.

Whatever the text names that the file does not hold (a frame, a joint, a key) is a
problem of the file, listed with the others.
"""
from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
from lxml import etree

from ..errors import RobotDescriptionError, UnknownNameError
from ..model.closures import ClosureFrames, LoopConstraints, closure_type
from ..model.robot import ParallelRobot, WorkingMode
from .surgery import _Edit, _rebuild
from .default_task import parse_end_effector
from .native import assemble_working_modes
from .spec_values import analytic_problems

#: Name of the ``<custom><text>`` element holding the description.
DESCRIPTION_NAME = "parallel_dyn:robot"
#: Version of its JSON content.
DESCRIPTION_VERSION = 1
#: qpos size of each MuJoCo joint type.
_QPOS_SIZE = {"free": 7, "ball": 4, "hinge": 1, "slide": 1}


def read_description(tree: etree._ElementTree, source: str) -> dict | None:
    """The export's description in the file (a dict), or None when it has none.

    Raises:
        RobotDescriptionError: the text is there but not a description of this version.
    """
    for el in tree.getroot().iterfind("custom/text"):
        if el.get("name") != DESCRIPTION_NAME:
            continue
        try:
            desc = json.loads(el.get("data") or "")
        except (ValueError, RecursionError) as exc:
            raise RobotDescriptionError(source, [f"<custom><text name=\"{DESCRIPTION_NAME}\">: "
                                                 f"its data is not JSON ({exc})"]) from None
        if not isinstance(desc, dict) or desc.get("version") != DESCRIPTION_VERSION:
            raise RobotDescriptionError(source, [
                f"<custom><text name=\"{DESCRIPTION_NAME}\">: not a description of version "
                f"{DESCRIPTION_VERSION} (written by another parallel_dyn?)"])
        return desc
    return None


def mujoco_joints(tree: etree._ElementTree) -> dict[str, tuple[str, int]]:
    """{joint name: (MuJoCo type, qpos address)} in the file's order (MuJoCo's qpos)."""
    out, adr = {}, 0
    for el in tree.getroot().find("worldbody").iter("joint", "freejoint"):
        if el.tag == "joint" and el.getparent().tag != "body":
            continue
        kind = "free" if el.tag == "freejoint" else el.get("type", "hinge")
        out[el.get("name")] = (kind, adr)
        adr += _QPOS_SIZE.get(kind, 1)
    return out


def keyframes(tree: etree._ElementTree, problems: list[str]) -> dict[str, np.ndarray]:
    """{key name: qpos} of the ``<keyframe>`` keys (unnamed keys: key1, key2, ...)."""
    out = {}
    for k, key in enumerate(tree.getroot().iterfind("keyframe/key")):
        name = key.get("name") or f"key{k + 1}"
        try:
            out[name] = np.array([float(x) for x in (key.get("qpos") or "").split()])
        except ValueError:
            problems.append(f"<key name=\"{name}\">: qpos must be numbers")
    return out


def split_composites(model: pin.Model, composite: dict[str, list[str]]) -> pin.Model:
    """The model with each composite joint (several MuJoCo joints in one body) replaced by
    its joints in a chain, massless bodies between them (the body on the last)."""
    edits = {}
    for cname, names in composite.items():
        if not model.existJointName(cname):
            continue
        j = model.getJointId(cname)
        jm = model.joints[j]
        subs, places = list(jm.extract().joints), list(jm.extract().jointPlacements)
        chain = []
        for k, (name, sub, place) in enumerate(zip(names, subs, places)):
            X = model.jointPlacements[j] * place if k == 0 else place
            chain.append((name, sub, X, pin.neutral(_one_joint_model(sub))))
        edits[j] = _Edit(chain)
    if not edits:
        return model
    new, _ = _rebuild(model, pin.neutral(model), edits, {})
    return new


def _one_joint_model(jm) -> pin.Model:
    m = pin.Model()
    m.addJoint(0, jm, pin.SE3.Identity(), "j")
    return m


def remove_auxiliary(model: pin.Model, auxiliary: dict[str, str], loops: list[dict],
                     frames: dict[str, str], problems: list[str]) -> pin.Model:
    """The model without the export's auxiliary sliding bodies (``prismatic`` closures):
    each one's inertia (in frame B's axes, where it sits on the manifold) goes back to
    the body of its closure's frame B (``frames``: {frame: the site that carries it})."""
    specs = {lp.get("name"): lp for lp in loops if isinstance(lp, dict)}
    lock = []
    for joint, closure in auxiliary.items():
        spec = specs.get(closure)
        site = frames.get(str((spec or {}).get("frame_b")), "")
        if not model.existJointName(joint) or spec is None or not model.existFrame(site):
            problems.append(f"auxiliary joint '{joint}' of loop '{closure}': not in the file")
            continue
        a = model.getJointId(joint)
        fb = model.frames[model.getFrameId(site)]
        model.inertias[fb.parentJoint] = model.inertias[fb.parentJoint] + \
            fb.placement.act(model.inertias[a])
        model.inertias[a] = pin.Inertia.Zero()
        lock.append(a)
    if lock:
        model = pin.buildReducedModel(model, lock, pin.neutral(model))
    return model


def world_sites(tree: etree._ElementTree) -> dict[str, pin.SE3]:
    """{name: placement} of the sites directly in ``<worldbody>`` (Pinocchio's parser skips
    them): frames on the world."""
    out = {}
    for el in tree.getroot().find("worldbody"):
        if isinstance(el.tag, str) and el.tag == "site" and el.get("name"):
            pos = np.array([float(x) for x in (el.get("pos") or "0 0 0").split()])
            w, x, y, z = (float(v) for v in (el.get("quat") or "1 0 0 0").split())
            out[el.get("name")] = pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), pos)
    return out


def restore_frames(model: pin.Model, frames: dict[str, str], world: dict[str, pin.SE3],
                   problems: list[str]) -> None:
    """Add each original frame name at the site that carries it (in place); ``world``:
    the sites on the world (:func:`world_sites`), added first."""
    for site, X in world.items():
        if not model.existFrame(site):
            model.addFrame(pin.Frame(site, 0, 0, X, pin.FrameType.OP_FRAME), False)
    for name, site in frames.items():
        if not model.existFrame(site):
            problems.append(f"frame '{name}': its site '{site}' is not in the file")
            continue
        f = model.frames[model.getFrameId(site)]
        if name == site:
            continue
        if model.existFrame(name):
            g = model.frames[model.getFrameId(name)]
            if g.parentJoint != f.parentJoint or not g.placement.isApprox(f.placement, 1e-12):
                problems.append(f"frame '{name}': the file has another frame of that name than "
                                f"the site '{site}'")
            continue
        model.addFrame(pin.Frame(name, f.parentJoint, model.getFrameId(site), f.placement,
                                 pin.FrameType.OP_FRAME), False)


def configuration(model: pin.Model, qpos: np.ndarray, joints: dict[str, tuple[str, int]],
                  where: str, problems: list[str]) -> np.ndarray | None:
    """Pinocchio's q (nq,) of a MuJoCo qpos, joint by joint by name (free joints: the
    placement of the body, MuJoCo's qpos, relative to the joint's placement)."""
    size = sum(_QPOS_SIZE.get(k, 1) for k, _ in joints.values())
    if qpos.size != size:
        problems.append(f"{where}: qpos has {qpos.size} numbers, the model {size}")
        return None
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        jm, name = model.joints[j], model.names[j]
        if name not in joints:
            problems.append(f"{where}: joint '{name}' has no coordinates in qpos")
            continue
        _, a = joints[name]
        s = slice(jm.idx_q, jm.idx_q + jm.nq)
        if jm.shortname() == "JointModelFreeFlyer":
            w, x, y, z = qpos[a + 3: a + 7]
            M = pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), qpos[a: a + 3].copy())
            q[s] = pin.SE3ToXYZQUAT(model.jointPlacements[j].inverse() * M)
        elif jm.nq == 4:
            w, x, y, z = qpos[a: a + 4]
            q[s] = [x, y, z, w]
        elif jm.nq == 2:
            q[s] = [np.cos(qpos[a]), np.sin(qpos[a])]
        else:
            q[s] = qpos[a]
    return q


def _guess(model: pin.Model, values, where: str, problems: list[str]) -> np.ndarray | None:
    if values is None:
        return None
    q = pin.neutral(model)
    for name, coords in values.items():
        if not model.existJointName(name) or \
                len(coords) != model.joints[model.getJointId(name)].nq:
            problems.append(f"{where}: guess of joint '{name}' does not fit the model")
            return None
        jm = model.joints[model.getJointId(name)]
        q[jm.idx_q: jm.idx_q + jm.nq] = coords
    return q


def _closures(model: pin.Model, loops, problems: list[str]) -> list:
    out = []
    for k, lp in enumerate(loops if isinstance(loops, list) else []):
        if not isinstance(lp, dict):
            problems.append(f"loops[{k}]: not a loop entry")
            continue
        where = f"loop '{lp.get('name')}'"
        try:
            cls = closure_type(lp.get("type"))
        except UnknownNameError as exc:
            problems.append(f"{where}: {exc}")
            continue
        fa, fb = (str(lp.get(key)) for key in ("frame_a", "frame_b"))
        if not (model.existFrame(fa) and model.existFrame(fb)):
            problems.append(f"{where}: frame '{fa}' or '{fb}' is not in the file")
            continue
        ia, ib = model.getFrameId(fa), model.getFrameId(fb)
        common = ClosureFrames(str(lp.get("name")), fa, fb, ia, ib, model.frames[ia].parentJoint,
                               model.frames[ib].parentJoint)
        closure, found = cls.from_spec(lp, common)
        problems += found
        if closure is not None:
            out.append(closure)
    return out


def joint_limits(tree: etree._ElementTree, actuated: set[str], problems: list[str]
                 ) -> dict[str, tuple[float, float]]:
    """{joint: (lower, upper)} [N*m or N] of the joints' ``actuatorfrcrange`` (else their
    motors' ``forcerange``)."""
    root = tree.getroot()
    out = {}
    for el in root.find("worldbody").iter("joint"):
        if el.get("actuatorfrcrange") is not None:
            out[el.get("name")] = el.get("actuatorfrcrange")
    for el in root.iterfind("actuator/*"):
        if isinstance(el.tag, str) and el.get("forcerange") is not None:
            out.setdefault(el.get("joint"), el.get("forcerange"))
    limits = {}
    for joint, text in out.items():
        try:
            lo, hi = (float(x) for x in text.split())
        except ValueError:
            problems.append(f"joint '{joint}': its force range {text!r} must be two numbers")
            continue
        if joint not in actuated:
            problems.append(f"joint '{joint}' has a force range but no actuation set drives it")
        elif not lo < hi:
            problems.append(f"joint '{joint}': force range lower {lo} must be below upper {hi}")
        else:
            limits[joint] = (lo, hi)
    return limits


def load_described(path, tree: etree._ElementTree, facts: dict, model: pin.Model,
                   desc: dict, notes: dict) -> ParallelRobot:
    """The robot of an exported MJCF file (module docstring).

    Args:
        path: the file; tree: its XML; facts: :func:`~.mjcf.read_mjcf_facts`; model:
        Pinocchio's tree of it (gravity and inertias set); desc: its description
        (:func:`read_description`); notes: what the importer reports in meta['mjcf'].
    Raises:
        RobotDescriptionError: every problem found; AssemblyError: a mode cannot close.
    """
    source = str(path)
    problems: list[str] = []
    gravity = model.gravity
    model = split_composites(model, facts["composite"])
    model = remove_auxiliary(model, desc.get("auxiliary") or {}, desc.get("loops") or [],
                             desc.get("frames") or {}, problems)
    model.gravity = gravity
    restore_frames(model, desc.get("frames") or {}, world_sites(tree), problems)
    closures = _closures(model, desc.get("loops"), problems)
    joints = list(model.names[1:])
    sets = {}
    for sname, js in (desc.get("actuation") or {}).items():
        bad = [j for j in js if j not in joints or model.joints[model.getJointId(j)].nv != 1]
        if bad:
            problems.append(f"actuation set '{sname}': {bad} are not one-dof joints of the file")
        sets[sname] = tuple(js)
    if not sets:
        problems.append("the description names no actuation set")
    passive = tuple(desc.get("passive_joints") or ())
    if any(j not in joints for j in passive):
        problems.append(f"passive joints {[j for j in passive if j not in joints]} are not in "
                        "the file")
    task = parse_end_effector(desc.get("end_effector"), model, problems)
    actuated = {j for v in sets.values() for j in v}
    limits = joint_limits(tree, actuated, problems)
    analytic = desc.get("analytic_ik")
    if analytic is not None:
        problems += analytic_problems(analytic, joints)
    mj_joints = mujoco_joints(tree)
    keys = keyframes(tree, problems)
    extra = desc.get("working_modes") or {}
    modes = {}
    for name, qpos in keys.items():
        where = f"working mode '{name}' (<key name=\"{name}\">)"
        q = configuration(model, qpos, mj_joints, where, problems)
        info = extra.get(name) or {}
        task_point = info.get("task")
        if q is not None:
            modes[name] = WorkingMode(name, q, None if task_point is None
                                      else np.asarray(task_point, float),
                                      guess=_guess(model, info.get("guess"), where, problems),
                                      branch=info.get("branch"))
    missing = [m for m in extra if m not in keys]
    if missing:
        problems.append(f"working modes {missing} have no <keyframe> key in the file")
    if not modes and not problems:
        problems.append("the file has no <keyframe> key: no working mode")
    if problems or task is None:
        raise RobotDescriptionError(source, problems or ["no end effector"])
    robot = ParallelRobot(
        name=str(desc.get("name") or path.stem), model=model,
        loops=LoopConstraints(closures, list(getattr(task, "frame_ids", [task.frame_id]))[1:]),
        actuation_sets=sets, passive_joints=passive or tuple(j for j in joints
                                                             if j not in actuated),
        task=task, working_modes=modes, limits=limits, analytic_ik=analytic,
        folder=path.parent,
        meta={"description": str(desc.get("description", "")),
              "source": str(desc.get("source", "")), "license": str(desc.get("license", "")),
              "format": "mjcf", "mjcf": {**notes, "described": True},
              "limit_sources": {j: "mjcf" for j in limits}})
    robot, problems = assemble_working_modes(robot)
    if problems:
        raise RobotDescriptionError(source, problems)
    return robot
