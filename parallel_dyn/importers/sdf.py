"""SDF robots (Cassie from example-robot-data's ``cassie_v2.sdf``), read by our own reader.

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
revolute one a ``frame`` cut that turns about the axis. The cuts then go down the
same road as every imported model (:mod:`parallel_dyn.importers.reduction`).

SDF names no actuators, so an SDF robot is a folder whose robot.yaml names the file
and what the SDF does not say (:func:`load_sdf_folder`, :data:`SDF_YAML_KEYS`):
``robots/cassie/robot.yaml`` holds Cassie's motors, the joints read as ball joints
and why (docs/robot-library.md). The root link is fixed to the world.
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from ..errors import RobotDescriptionError
from ..model.robot import ParallelRobot
from .cuts import Cut
from .native import read_yaml
from .reduction import ImportedModel, ModelWarning, build_reduced_robot
from .search_path import robots_dir
from .spec_values import gravity_vector

SDF_JOINT_TYPES = ("revolute", "prismatic", "fixed", "ball")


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
        import coal  # deferred: optional, only for meshes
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


#: Keys of a robot.yaml that describes an SDF robot (robots/cassie/robot.yaml).
SDF_YAML_KEYS = ("sdf", "name", "description", "source", "license", "actuation",
                 "ball_joints", "lock_springs", "gravity", "end_effector")


def sdf_source(spec: dict, folder: Path) -> Path | None:
    """The SDF file a robot.yaml names, or None when it is not there.

    ``sdf: FILE`` is a path relative to the robot folder (or absolute);
    ``sdf: {package: P, path: FILE}`` is FILE in the share folder of the cmeel
    package P (``<site-packages>/cmeel.prefix/share/P``, as pip installs
    example-robot-data), searched along ``sys.path``.
    """
    entry = spec.get("sdf")
    if isinstance(entry, str):
        cand = (Path(folder) / entry).expanduser()
        return cand if cand.is_file() else None
    if not isinstance(entry, dict) or not isinstance(entry.get("package"), str) or \
            not isinstance(entry.get("path"), str):
        return None
    for base in [Path(p) for p in sys.path if p]:
        cand = base / "cmeel.prefix" / "share" / entry["package"] / entry["path"]
        if cand.is_file():
            return cand
    return None


def sdf_missing_text(spec: dict, folder: Path) -> str:
    """Why :func:`sdf_source` found nothing, and how to provide the file (one line)."""
    entry = spec.get("sdf")
    if isinstance(entry, dict) and isinstance(entry.get("path"), str):
        how = entry.get("install") or f"install {entry.get('package')}"
        return f"{entry.get('package')}'s {Path(entry['path']).name} was not found: {how}"
    if isinstance(entry, str):
        return f"the SDF file '{entry}' named in robot.yaml is not in {folder}"
    return ("'sdf' must name the SDF file (a path relative to the folder) or "
            "{package: P, path: FILE} (a file of an installed cmeel package)")


def cassie_sdf_path() -> Path | None:
    """example-robot-data's cassie_v2.sdf as robots/cassie/robot.yaml names it, or None."""
    folder = robots_dir() / "cassie"
    if not (folder / "robot.yaml").is_file():
        return None
    return sdf_source(read_yaml(folder / "robot.yaml"), folder)


def _names(value) -> list[str] | None:
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return list(value)
    return None


def _sdf_options(spec: dict, problems: list[str]) -> dict:
    """The validated options of an SDF robot.yaml (problems appended)."""
    unknown = sorted(set(spec) - set(SDF_YAML_KEYS))
    if unknown:
        problems.append(f"unknown keys {unknown}; valid keys of an SDF robot.yaml: "
                        f"{', '.join(SDF_YAML_KEYS)}")
    sets = spec.get("actuation")
    if not isinstance(sets, dict) or not sets or \
            not all(_names(v) for v in sets.values()):
        problems.append("'actuation' must map set names to non-empty lists of joint names, "
                        "e.g. {motors: [hip, knee]}")
        sets = {}
    balls = _names(spec.get("ball_joints", []))
    if balls is None:
        problems.append("'ball_joints' must be a list of joint names")
        balls = []
    lock = spec.get("lock_springs", True)
    if not isinstance(lock, bool):
        problems.append(f"'lock_springs' must be true or false, got {lock!r}")
        lock = True
    gravity = gravity_vector(spec, problems)
    return {"actuation": {k: tuple(v) for k, v in sets.items()}, "ball_joints": tuple(balls),
            "lock_springs": lock, "gravity": gravity}


def load_sdf(path: str | Path, spec: dict, *, folder: Path | None = None) -> ParallelRobot:
    """A ParallelRobot from an SDF model with loops (root link fixed to the world).

    Args:
        path: the SDF file;
        spec: robot.yaml content (:data:`SDF_YAML_KEYS`): ``actuation`` ({set: [joints]},
            required: SDF names no actuators), ``ball_joints`` (joints read as ball
            joints whatever their declared type), ``lock_springs`` (lock joints that
            declare a ``spring_stiffness``: the rigid model; default true),
            ``gravity`` [m/s^2], ``end_effector``, ``name``, ``description``,
            ``source``, ``license``;
        folder: the robot folder the spec came from (for the messages).
    Raises:
        RobotDescriptionError: every problem of the file and of the spec.
        AssemblyError: the loops cannot be closed from the SDF pose.
    """
    path = Path(path)
    sdf, problems = read_sdf(path)
    opts = _sdf_options(spec, problems)
    names_sdf = {j["name"] for j in sdf.get("joints", [])}
    for b in opts["ball_joints"]:
        if b not in names_sdf:
            problems.append(f"ball_joints: unknown joint '{b}'; joints: {', '.join(sorted(names_sdf))}")
    for j in sdf.get("joints", []):
        if j["name"] in opts["ball_joints"]:
            j["type"] = "ball"
    if problems:
        raise RobotDescriptionError(str(folder or path), problems)
    model, cuts = build_sdf_tree(sdf, str(path))
    if not cuts:  # (as the MJCF importer: a parallel robot has at least one loop)
        raise RobotDescriptionError(str(folder or path), [
            f"{path}: the model has no closed loop (no joint whose child is already reached "
            "from the root): parallel_dyn models closed-loop mechanisms; an open chain needs "
            "no loop closure"])
    names = list(model.names[1:])
    for sname, actuated in opts["actuation"].items():
        bad = [a for a in actuated if a not in names]
        if bad:
            raise RobotDescriptionError(str(path), [f"unknown actuated joint(s) {bad}; joints: "
                                                    f"{', '.join(names)}"])
    springs = {j["name"]: j["stiffness"] for j in sdf["joints"]
               if j["stiffness"] > 0 and j["name"] in names}
    q0 = pin.neutral(model)
    if opts["lock_springs"] and springs:
        model = pin.buildReducedModel(model, [model.getJointId(n) for n in springs], q0)
        q0 = pin.neutral(model)
    imported = ImportedModel(model=model, cuts=cuts, q0=q0, start="SDF pose (q = 0)",
                             actuation_sets=opts["actuation"], gravity=opts["gravity"],
                             source=str(path))
    meta = {k: spec[k] for k in ("description", "source", "license") if k in spec}
    return build_reduced_robot(
        imported, name=str(spec.get("name", sdf["name"])), mode="sdf_pose", folder=path.parent,
        end_effector=spec.get("end_effector"), idle_note="idle spins no actuator controls",
        visuals=lambda reduced: sdf_visuals(reduced, sdf, path),
        meta={**meta, "format": "sdf",
              "locked_springs": springs if opts["lock_springs"] else {},
              "ball_joints": list(opts["ball_joints"])})


def load_sdf_folder(folder: str | Path, spec: dict | None = None) -> ParallelRobot:
    """A robot folder whose robot.yaml names an SDF file (``sdf:``), e.g. robots/cassie.

    Raises:
        RobotDescriptionError: the SDF file is not found (the message says how to
        get it), or any problem of the file or of the spec.
    """
    folder = Path(folder)
    spec = read_yaml(folder / "robot.yaml") if spec is None else spec
    path = sdf_source(spec, folder)
    if path is None:
        raise RobotDescriptionError(str(spec.get("name", folder.name)),
                                    [sdf_missing_text(spec, folder)])
    return load_sdf(path, spec, folder=folder)
