"""Cassie from example-robot-data's ``cassie_v2.sdf``, read by our own SDF reader.

The PyPI Pinocchio has no SDFormat reader (``pin.WITH_SDFORMAT`` is False), so
:func:`build_sdf_tree` reads the subset of SDF 1.6 these files use:

- ``<link>`` poses are in the model frame (the modelled, assembled configuration
  is q = 0); ``<inertial><pose>`` is in the link frame;
- a ``<joint>``'s pose is in its child link's frame and its ``<axis><xyz>`` in the
  joint frame (``use_parent_model_frame`` true: in the model frame);
- joint types revolute, prismatic, fixed and ball.

A link with two parent joints closes a loop. The tree keeps, for every link, its
one non-ball parent joint; every other joint is a cut: a ball joint becomes a
``point`` cut at the joint's position (both links' points coincide at q = 0), a
revolute one a ``frame`` cut that turns about the axis. Cassie closes each leg with
two ball joints: the achilles rod at the hip (``*-pitch-rod-joint``) and the
plantar rod at the foot (``*-plantar-foot-joint``). The cuts then go down the same
road as every imported model (:func:`parallel_dyn.importers.gepetto.reduce_mechanism`).

Modelling choices for :func:`load_cassie` (see docs/robot-library.md):
- the pelvis is fixed to the world (legs in the air, as on a test stand);
- the leaf springs (joints with a ``spring_stiffness``: knee-shin and
  tarsus/heel) are locked at their reference: the standard rigid Cassie model;
- the achilles rods' heel-end revolutes are read as ball joints (see load_cassie);
- the actuated joints are the ten motor outputs ``*-op`` (hip roll, yaw, pitch,
  knee, foot of each leg); the task is both feet (greedy rows, 5 per foot).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from ..errors import RobotDescriptionError
from .gepetto import (Cut, ModelWarning, SubspaceConstraints, assemble_cuts, choose_task,
                      finish_reduced_robot, reduce_mechanism)
from ..model.robot import ParallelRobot, WorkingMode

SDF_JOINT_TYPES = ("revolute", "prismatic", "fixed", "ball")


def cassie_sdf_path() -> Path | None:
    """example-robot-data's cassie_v2.sdf, or None when the package is not installed."""
    import sys
    for base in [Path(p) for p in sys.path if p]:
        cand = (base / "cmeel.prefix" / "share" / "example-robot-data" / "robots" /
                "cassie_description" / "robots" / "cassie_v2.sdf")
        if cand.is_file():
            return cand
    return None


def _pose(text: str | None, where: str, problems: list[str]) -> pin.SE3:
    if text is None or not text.strip():
        return pin.SE3.Identity()
    try:
        v = [float(x) for x in text.split()]
        if len(v) != 6:
            raise ValueError
    except ValueError:
        problems.append(f"{where}: <pose> must be 6 numbers 'x y z roll pitch yaw', got {text!r}")
        return pin.SE3.Identity()
    return pin.SE3(pin.rpy.rpyToMatrix(*v[3:]), np.array(v[:3]))


def _float(el, tag: str, default: float = 0.0) -> float:
    t = el.findtext(tag) if el is not None else None
    return float(t) if t is not None and t.strip() else default


def read_sdf(path: Path) -> tuple[dict, list[str]]:
    """Links and joints of the first <model> of an SDF file.

    Returns:
        ({'name', 'links': {name: {'pose', 'inertia'}}, 'joints': [dict]}, problems);
        a joint dict has name, type, parent, child, pose (in the child frame), axis
        (joint frame), stiffness [N*m/rad] (0 when absent).
    """
    problems: list[str] = []
    try:
        root = etree.parse(str(path)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        return {}, [f"{path}: cannot read the SDF file ({exc})"]
    model = root.find("model")
    if root.tag != "sdf" or model is None:
        return {}, [f"{path}: expected <sdf><model>...</model></sdf>"]
    links = {}
    for link in model.findall("link"):
        name = link.get("name")
        pose_el = link.find("pose")
        if pose_el is not None and pose_el.get("frame") or (
                pose_el is not None and pose_el.get("relative_to")):
            problems.append(f"link '{name}': poses relative to other frames are not supported")
        pose = _pose(link.findtext("pose"), f"link '{name}'", problems)
        iner = link.find("inertial")
        if iner is None:
            inertia = pin.Inertia.Zero()
        else:
            ip = _pose(iner.findtext("pose"), f"link '{name}' inertial", problems)
            I_el = iner.find("inertia")
            vals = {k: _float(I_el, k) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
            I = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]],
                          [vals["ixy"], vals["iyy"], vals["iyz"]],
                          [vals["ixz"], vals["iyz"], vals["izz"]]])
            inertia = ip.act(pin.Inertia(_float(iner, "mass"), np.zeros(3), I))
        visuals = []
        for k, vis in enumerate(link.findall("visual")):
            uri = vis.findtext("geometry/mesh/uri")
            if uri:
                color = vis.findtext("material/ambient")
                visuals.append({"name": vis.get("name") or f"{name}_visual{k}", "uri": uri.strip(),
                                "pose": _pose(vis.findtext("pose"), f"link '{name}' visual",
                                              problems),
                                "rgba": [float(c) for c in color.split()] if color else None})
        links[name] = {"pose": pose, "inertia": inertia, "visuals": visuals}
    joints = []
    for j in model.findall("joint"):
        name, jtype = j.get("name"), j.get("type")
        where = f"joint '{name}'"
        if jtype not in SDF_JOINT_TYPES:
            problems.append(f"{where}: type '{jtype}' is not supported; valid: "
                            f"{', '.join(SDF_JOINT_TYPES)}")
            continue
        parent, child = j.findtext("parent"), j.findtext("child")
        for role, link in (("parent", parent), ("child", child)):
            if link not in links and not (role == "parent" and link == "world"):
                problems.append(f"{where}: {role} link '{link}' is not defined")
        axis_el = j.find("axis")
        axis = np.array([0.0, 0.0, 1.0])
        if axis_el is not None and axis_el.findtext("xyz"):
            axis = np.array([float(x) for x in axis_el.findtext("xyz").split()])
            axis /= np.linalg.norm(axis)
        upm = axis_el is not None and (axis_el.findtext("use_parent_model_frame") or "").strip() \
            in ("1", "true")
        dyn = axis_el.find("dynamics") if axis_el is not None else None
        joints.append({"name": name, "type": jtype, "parent": parent, "child": child,
                       "pose": _pose(j.findtext("pose"), where, problems), "axis": axis,
                       "axis_in_model": upm, "stiffness": _float(dyn, "spring_stiffness")})
    return {"name": model.get("name", path.stem), "links": links, "joints": joints}, problems


def _resolve_uri(uri: str, sdf_path: Path) -> Path | None:
    """A mesh file for an SDF ``model://`` or relative URI (searched upwards from the file)."""
    rel = uri.split("://", 1)[1] if "://" in uri else uri
    for base in [sdf_path.parent, *sdf_path.parents]:
        cand = base / rel
        if cand.is_file():
            return cand
    return None


def sdf_visuals(model: pin.Model, sdf: dict, sdf_path: Path):
    """The meshes of the SDF's links as a Pinocchio GeometryModel on ``model``.

    Each link's BODY frame (kept by name through every reduction) carries its
    meshes. Returns None with a ModelWarning when a mesh is missing or unreadable.
    """
    try:
        import coal
    except ImportError:
        return None
    geom = pin.GeometryModel()
    loader = coal.MeshLoader()
    for lname, link in sdf["links"].items():
        fid = model.getFrameId(lname, pin.FrameType.BODY)
        if fid >= model.nframes or not link["visuals"]:
            continue
        f = model.frames[fid]
        for v in link["visuals"]:
            path = _resolve_uri(v["uri"], sdf_path)
            if path is None:
                warnings.warn(f"{sdf_path.name}: mesh {v['uri']} not found; the robot has no "
                              "visual model, its dynamics are unaffected", ModelWarning,
                              stacklevel=3)
                return None
            try:
                shape = loader.load(str(path), np.ones(3))
            except (RuntimeError, ValueError) as exc:
                warnings.warn(f"{sdf_path.name}: mesh {path} unreadable ({exc}); no visual "
                              "model", ModelWarning, stacklevel=3)
                return None
            obj = pin.GeometryObject(v["name"], f.parentJoint, fid, f.placement * v["pose"],
                                     shape, str(path), np.ones(3))
            if v["rgba"] is not None and len(v["rgba"]) == 4:
                obj.meshColor = np.array(v["rgba"])
                obj.overrideMaterial = True
            geom.addGeometryObject(obj)
    return geom


def _joint_model(jtype: str, axis: np.ndarray):
    if jtype == "ball":
        return pin.JointModelSpherical()
    if jtype == "prismatic":
        return pin.JointModelPrismaticUnaligned(*axis)
    for k, tag in enumerate("XYZ"):
        if abs(axis[k] - 1.0) < 1e-12:
            return getattr(pin, f"JointModelR{tag}")()
    return pin.JointModelRevoluteUnaligned(*axis)


def build_sdf_tree(sdf: dict, source: str, *, root: str | None = None) -> tuple[pin.Model, list[Cut]]:
    """The Pinocchio tree of an SDF model (root link fixed to the world) and its cuts.

    Raises:
        RobotDescriptionError: a link with several non-ball parent joints, links not
        connected to the root, or a cycle in the non-ball joints.
    """
    links, joints = sdf["links"], sdf["joints"]
    problems = []
    parents: dict[str, list[dict]] = {}
    for j in joints:
        parents.setdefault(j["child"], []).append(j)
    roots = [n for n in links if n not in parents]
    root = root or (roots[0] if len(roots) == 1 else None)
    if root is None:
        raise RobotDescriptionError(source, [f"the model has {len(roots)} root links "
                                             f"({', '.join(roots)}); name one"])
    tree_joint: dict[str, dict] = {}
    cut_joints: list[dict] = []
    for child, js in parents.items():
        solid = [j for j in js if j["type"] != "ball"]
        if len(solid) > 1:
            problems.append(f"link '{child}' has {len(solid)} non-ball parent joints "
                            f"({', '.join(j['name'] for j in solid)}): not supported")
            continue
        main = solid[0] if solid else js[0]
        tree_joint[child] = main
        cut_joints += [j for j in js if j is not main]
    if problems:
        raise RobotDescriptionError(source, problems)
    model = pin.Model()
    model.name = sdf["name"]
    X = {n: l["pose"] for n, l in links.items()}  # link poses at q = 0
    frame_of = {root: (0, X[root])}  # link -> (joint id, placement of the link in it)
    model.addFrame(pin.Frame(root, 0, 0, X[root], pin.FrameType.BODY), False)
    model.inertias[0] = X[root].act(links[root]["inertia"])
    children: dict[str, list[str]] = {}
    for child, j in tree_joint.items():
        children.setdefault(j["parent"], []).append(child)
    # depth first, in file order: Pinocchio's crba needs every joint's subtree to be
    # contiguous in v, as the URDF parser's models are
    stack = list(reversed(children.get(root, [])))
    while stack:
        child = stack.pop()
        j = tree_joint[child]
        pid, p_place = frame_of[j["parent"]]
        Xj = X[child] * j["pose"]  # joint frame in the world at q = 0
        Xp = (X[j["parent"]] * p_place.inverse()) if pid else pin.SE3.Identity()
        if j["type"] == "fixed":
            place = (Xp.inverse() * X[child])
            model.inertias[pid] = model.inertias[pid] + place.act(links[child]["inertia"])
            frame_of[child] = (pid, place)
            model.addFrame(pin.Frame(child, pid, 0, place, pin.FrameType.BODY), False)
        else:
            axis = Xj.rotation.T @ j["axis"] if j["axis_in_model"] else j["axis"]
            jid = model.addJoint(pid, _joint_model(j["type"], axis), Xp.inverse() * Xj,
                                 j["name"])
            body = j["pose"].inverse()
            model.appendBodyToJoint(jid, links[child]["inertia"], body)
            model.addFrame(pin.Frame(j["name"], jid, 0, pin.SE3.Identity(),
                                     pin.FrameType.JOINT), False)
            model.addFrame(pin.Frame(child, jid, 0, body, pin.FrameType.BODY), False)
            frame_of[child] = (jid, body)
        stack.extend(reversed(children.get(child, [])))
    pending = sorted(n for n in links if n not in frame_of)
    if pending:
        raise RobotDescriptionError(source, [f"links not connected to '{root}' by the tree "
                                             f"joints: {', '.join(pending)}"])
    cuts = []
    for j in cut_joints:
        Xj = X[j["child"]] * j["pose"]
        for side, link in (("parent", j["parent"]), ("child", j["child"])):
            jid, place = frame_of[link]
            # the joint frame expressed in the joint carrying the link, at q = 0
            Xl = X[link] * place.inverse() if jid else pin.SE3.Identity()
            model.addFrame(pin.Frame(f"{j['name']}_{side}", jid, 0, Xl.inverse() * Xj,
                                     pin.FrameType.OP_FRAME), False)
        kind = "point" if j["type"] == "ball" else "frame"
        cuts.append(Cut(j["name"], f"{j['name']}_parent", f"{j['name']}_child", kind))
    return model, cuts


def load_sdf(path: str | Path, *, actuated: tuple[str, ...], lock_springs: bool = True,
             ball_joints: tuple[str, ...] = (), gravity=(0.0, 0.0, -9.81),
             name: str | None = None, meta: dict | None = None) -> ParallelRobot:
    """A ParallelRobot from an SDF model with loops (root link fixed to the world).

    Args:
        actuated: actuated joint names; lock_springs: lock joints that declare a
            ``spring_stiffness`` (rigid model); ball_joints: joints to read as ball
            joints whatever their declared type; gravity: [m/s^2].
    """
    path = Path(path)
    sdf, problems = read_sdf(path)
    names_sdf = {j["name"] for j in sdf.get("joints", [])}
    for b in ball_joints:
        if b not in names_sdf:
            problems.append(f"ball_joints: unknown joint '{b}'; joints: {', '.join(sorted(names_sdf))}")
    for j in sdf.get("joints", []):
        if j["name"] in ball_joints:
            j["type"] = "ball"
    if problems:
        raise RobotDescriptionError(str(path), problems)
    model, cuts = build_sdf_tree(sdf, str(path))
    names = list(model.names[1:])
    bad = [a for a in actuated if a not in names]
    if bad:
        raise RobotDescriptionError(str(path), [f"unknown actuated joint(s) {bad}; joints: "
                                                f"{', '.join(names)}"])
    springs = {j["name"]: j["stiffness"] for j in sdf["joints"]
               if j["stiffness"] > 0 and j["name"] in names}
    q0 = pin.neutral(model)
    if lock_springs and springs:
        model = pin.buildReducedModel(model, [model.getJointId(n) for n in springs], q0)
        q0 = pin.neutral(model)
    model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
    q = assemble_cuts(model, cuts, q0, start="SDF pose (q = 0)")
    red = reduce_mechanism(model, cuts, tuple(actuated), q, source=str(path))
    model, q = red.model, red.q
    model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
    task = choose_task(model, red.closures, q, model.nv - sum(red.ranks.values()))
    changes = [f"locked {list(red.locked)}"] if red.locked else []
    if red.report["universal_joints"]:
        changes.append(f"spherical joint(s) {red.report['universal_joints']} made universal")
    if changes:
        warnings.warn(f"{path.name}: {'; '.join(changes)} (idle spins no actuator controls)",
                      ModelWarning, stacklevel=2)
    visual = sdf_visuals(model, sdf, path)
    robot = ParallelRobot(
        name=name or sdf["name"], model=model, visual_model=visual,
        loops=SubspaceConstraints(red.closures, getattr(task, "frame_ids", [task.frame_id])[1:]),
        actuation_sets={"motors": tuple(actuated)},
        passive_joints=tuple(j for j in model.names[1:] if j not in actuated),
        task=task, working_modes={"sdf_pose": WorkingMode("sdf_pose", q, None)},
        folder=path.parent,
        meta={**(meta or {}), "format": "sdf", "locked_springs": springs if lock_springs else {},
              "ball_joints": list(ball_joints)},
    )
    return finish_reduced_robot(robot, red, cuts, path)


#: The achilles rods' heel-end joints, read as ball joints (see load_cassie).
CASSIE_BALLS = ("left-achilles-spring-joint", "right-achilles-spring-joint")
#: Cassie's motor output joints, both legs.
CASSIE_MOTORS = tuple(f"{side}-{j}-op" for side in ("left", "right")
                      for j in ("roll", "yaw", "pitch", "knee", "foot"))


def load_cassie(path: str | Path | None = None) -> ParallelRobot:
    """Cassie (both legs, pelvis fixed, springs locked) from cassie_v2.sdf.

    The achilles rod's heel-end joint (``*-achilles-spring-joint``) is read as a
    ball joint, as on the robot (and in Agility's MuJoCo model): the SDF's revolute
    there is tilted 4.5 degrees out of the leg plane, so with rigid springs the
    revolute-spherical rod would lock the knee, and freeing the heel spring instead
    would make it turn 0.066 rad for 0.05 rad of knee motion. With a ball at each
    end, the rod's idle spin is removed like any other (a universal joint).

    Raises:
        RobotDescriptionError: example-robot-data is not installed (and no path given).
    """
    path = Path(path) if path is not None else cassie_sdf_path()
    if path is None:
        raise RobotDescriptionError("cassie", [
            "example-robot-data's cassie_v2.sdf was not found: pip install example-robot-data"])
    return load_sdf(path, actuated=CASSIE_MOTORS, ball_joints=CASSIE_BALLS, name="cassie",
                    meta={"description": "Agility Robotics Cassie, both legs, pelvis fixed, "
                                         "leaf springs locked (cassie_v2.sdf)",
                          "source": "example-robot-data cassie_v2.sdf (DAIRLab cassie-gazebo-sim)",
                          "license": "ISC (Agility Robotics)"})
