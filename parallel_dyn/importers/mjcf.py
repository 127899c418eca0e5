"""MJCF in: a MuJoCo model whose loops are equality constraints, as a ParallelRobot.

The tree comes from Pinocchio's MJCF parser and the loops from its
``<equality>`` section (``connect`` -> 3D point cut, ``weld`` -> 6D cut); the
cuts then go down the same road as every imported model (assembly, independent
rows, idle motions; see :mod:`parallel_dyn.importers.reduction`). The parser's pitfalls
are handled here:

- only the first body under ``<worldbody>`` is parsed: when there are several,
  they are wrapped in one fixed root body (a temporary copy of the file);
- ``<option gravity>`` is ignored: it is read from the XML (MuJoCo's default
  ``0 0 -9.81`` otherwise);
- inertia derived from geometry may be missing or differ: when the ``mujoco``
  package is installed, every joint's inertia is taken from MuJoCo's compiled
  model (the reference for what the file means) and differences are reported
  in ``robot.meta['mjcf']['inertia_corrected']``;
- ``connect`` with ``body1/body2/anchor``: MuJoCo (and Pinocchio) place body 2's
  point at the reference pose ``qpos0``, not at the starting pose; prefer sites.

Actuated joints are the joints driven by ``<actuator>`` elements (``joint=``
transmissions); a ``robot.yaml`` beside the file may name them instead, and add
``end_effector``, ``name``, ``description``, ``source``, ``license``. The first
``<keyframe>`` key, when present, is the assembly's starting guess (else qpos0).
"""
from __future__ import annotations

import dataclasses
import importlib.util
import io
import os
import tempfile
import warnings
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from ..errors import RobotDescriptionError, choices_text
from ..model.robot import ParallelRobot
from .cuts import Cut
from .reduction import ImportedModel, ModelWarning, build_reduced_robot
from .mjcf_check import check_mjcf_size, mjcf_problems
from .mjcf_description import load_described, read_description

#: MJCF equality elements and the cut they become.
EQUALITY_KINDS = {"connect": "point", "weld": "frame"}
#: Actuator elements whose ``joint`` attribute names the driven joint.
ACTUATOR_TAGS = ("motor", "position", "velocity", "general", "intvelocity", "damper",
                 "cylinder", "muscle")
_YAML_KEYS = ("mjcf", "schema", "actuation", "end_effector", "name", "description", "source",
              "license")


def _parse_xml(path: Path) -> etree._ElementTree:
    try:
        return etree.parse(str(path))
    except OSError as exc:
        raise RobotDescriptionError(str(path), [f"cannot read the file ({exc})"]) from None
    except etree.XMLSyntaxError as exc:
        raise RobotDescriptionError(str(path), [f"XML syntax error: {exc}"]) from None


def read_mjcf_facts(tree: etree._ElementTree, source: str, *,
                    described: bool = False) -> tuple[dict, list[str]]:
    """What Pinocchio's parser does not give: gravity, actuators, equalities, keyframe.

    Returns:
        ({'gravity': (3,), 'actuated': [joint], 'equalities': [(tag, name, active)],
          'top_bodies': int, 'key_qpos': array or None, 'joints': [name],
          'composite': {Pinocchio's composite joint name: [the body's joints]}}, problems)
    """
    root = tree.getroot()
    problems: list[str] = []
    if root.tag != "mujoco":
        problems.append(f"root element is <{root.tag}>, expected <mujoco>")
    g = np.array([0.0, 0.0, -9.81])
    opt = root.find("option")
    if opt is not None and opt.get("gravity") is not None:
        try:
            g = np.array([float(x) for x in opt.get("gravity").split()])
            if g.shape != (3,):
                raise ValueError
        except ValueError:
            problems.append(f"<option gravity=\"{opt.get('gravity')}\"> must be 3 numbers")
            g = np.array([0.0, 0.0, -9.81])
    joints = [j.get("name") for j in root.iter("joint") if j.getparent().tag == "body"]
    joints += [j.get("name") for j in root.iter("freejoint")]
    actuated = []
    act = root.find("actuator")
    if act is not None:
        for a in act:
            if not isinstance(a.tag, str):
                continue
            if a.tag not in ACTUATOR_TAGS or a.get("joint") is None:
                problems.append(f"actuator <{a.tag} name=\"{a.get('name')}\">: only joint "
                                "transmissions (joint=...) are supported")
                continue
            actuated.append(a.get("joint"))
    equalities = []
    wb = root.find("worldbody")
    world_sites = {s.get("name") for s in (wb if wb is not None else [])
                   if isinstance(s.tag, str) and s.tag == "site"}
    eq = root.find("equality")
    if eq is not None:
        for k, e in enumerate(eq):
            if not isinstance(e.tag, str):
                continue
            name = e.get("name") or f"{e.tag}{k + 1}"
            if described:
                continue  # written by export-mjcf: its description has the closures
            on_world = [e.get(k) for k in ("site1", "site2") if e.get(k) in world_sites]
            if on_world:
                problems.append(f"equality <{e.tag} name=\"{name}\">: site '{on_world[0]}' is "
                                "on the world, where Pinocchio's MJCF parser reads no site; "
                                "put it in a body (fixed to the world)")
                continue
            if e.tag not in EQUALITY_KINDS:
                problems.append(f"equality <{e.tag} name=\"{name}\">: unsupported loop type; "
                                f"valid: {', '.join(EQUALITY_KINDS)}")
                continue
            equalities.append((e.tag, name, e.get("active", "true") != "false"))
    wb = root.find("worldbody")
    top = [b for b in wb if isinstance(b.tag, str) and b.tag == "body"] if wb is not None else []
    # bodies with several joints: Pinocchio reads them as one composite joint
    composite = {}
    for b in root.iter("body"):
        js = [j.get("name") for j in b if isinstance(j.tag, str) and j.tag == "joint"]
        if len(js) > 1:
            composite[f"Composite_{js[0]}"] = js
    key = root.find("keyframe/key")
    key_qpos = None
    if key is not None and key.get("qpos") is not None:
        key_qpos = np.array([float(x) for x in key.get("qpos").split()])
    return {"gravity": g, "actuated": actuated, "equalities": equalities,
            "top_bodies": len(top), "key_qpos": key_qpos, "joints": joints,
            "composite": composite}, problems


def _wrapped_copy(tree: etree._ElementTree, path: Path, *, constraints: bool = True) -> Path:
    """A temporary copy of the file with all top-level bodies inside one fixed body
    (and, with ``constraints`` False, without its equalities and tendons: a file the
    export describes has its closures in the description).

    Written beside the original so that relative includes and mesh paths resolve.
    """
    root = etree.fromstring(etree.tostring(tree))
    if not constraints:
        for sec in ("equality", "tendon"):
            for el in root.findall(sec):
                root.remove(el)
    wb = root.find("worldbody")
    bodies = [b for b in wb if isinstance(b.tag, str) and b.tag == "body"]
    wrapper = etree.SubElement(wb, "body", name="__parallel_dyn_root__")
    # an explicit (empty) inertia: with inertiafromgeom="false", or without geoms,
    # neither Pinocchio nor MuJoCo can derive one for this fixed body
    etree.SubElement(wrapper, "inertial", pos="0 0 0", mass="0", diaginertia="0 0 0")
    for b in bodies:
        wb.remove(b)
        wrapper.append(b)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".xml")
    except OSError:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".xml")
    with os.fdopen(fd, "wb") as fh:
        fh.write(etree.tostring(root))
    return Path(tmp)


def _build(path: Path, shown: Path):
    """Pinocchio's model and constraints of the file at ``path``; errors name ``shown``
    (the user's file, not a temporary copy)."""
    err = io.StringIO()
    try:
        with redirect_stderr(err):
            return pin.buildModelAndConstraintsFromMJCF(str(path))
    except (ValueError, RuntimeError) as exc:
        text = f"{exc} {err.getvalue().strip()}".replace(str(path), str(shown))
        raise RobotDescriptionError(str(shown), [f"Pinocchio cannot build the MJCF model: "
                                                 f"{text}"]) from None


def inertias_from_mujoco(model: pin.Model, path: Path) -> list[str]:
    """Replace each joint's inertia by MuJoCo's compiled one; returns the joints changed.

    MuJoCo body b (mass, principal inertia at body_ipos/body_iquat in the body frame)
    maps to Pinocchio's BODY frame of the same name; bodies fixed to a joint's body
    add up on that joint. No-op (empty list) when mujoco is not installed.
    """
    try:
        import mujoco  # deferred: optional (the 'mujoco' extra), slow to import
    except ImportError:
        return []
    mj = mujoco.MjModel.from_xml_path(str(path))
    new = [pin.Inertia.Zero() for _ in range(model.njoints)]
    for b in range(1, mj.nbody):
        name = mj.body(b).name
        fid = model.getFrameId(name, pin.FrameType.BODY)
        if fid >= model.nframes:
            continue
        f = model.frames[fid]
        w, x, y, z = mj.body_iquat[b]
        local = pin.SE3(pin.Quaternion(w, x, y, z).matrix(), mj.body_ipos[b].copy())
        I = pin.Inertia(float(mj.body_mass[b]), np.zeros(3), np.diag(mj.body_inertia[b]))
        new[f.parentJoint] += (f.placement * local).act(I)
    changed = []
    for j in range(model.njoints):
        old = model.inertias[j]
        scale = max(new[j].mass, old.mass, 1e-12)
        if (abs(old.mass - new[j].mass) > 1e-9 * scale
                or np.abs(old.matrix() - new[j].matrix()).max() > 1e-9 * max(
                    np.abs(new[j].matrix()).max(), 1e-12)):
            changed.append(model.names[j])
            model.inertias[j] = new[j]
    return changed


def _cuts(model: pin.Model, points, frames, equalities) -> list[Cut]:
    """Frames at the equality anchors and the cuts between them (inactive ones skipped)."""
    cuts = []
    pts, fms = list(points), list(frames)
    for tag, name, active in equalities:
        c = pts.pop(0) if tag == "connect" else fms.pop(0)
        if not active:
            continue
        fa, fb = f"{name}_a", f"{name}_b"
        for fname, jid, place in ((fa, c.joint1_id, c.joint1_placement),
                                  (fb, c.joint2_id, c.joint2_placement)):
            model.addFrame(pin.Frame(fname, int(jid), place, pin.FrameType.OP_FRAME), False)
        cuts.append(Cut(name, fa, fb, EQUALITY_KINDS[tag]))
    return cuts


def load_mjcf(path: str | Path, spec: dict | None = None) -> ParallelRobot:
    """Load an MJCF file (and an optional robot.yaml dict) into a ParallelRobot.

    Args:
        path: the MJCF file; spec: optional robot.yaml content with keys
            ``actuation`` ({set: [joints]}), ``end_effector``, ``name``, ...
    Raises:
        RobotDescriptionError: every problem found; AssemblyError: the equality
        constraints cannot be closed from the keyframe / reference pose.
    """
    path = Path(path)
    spec = dict(spec or {})
    check_mjcf_size(path)
    tree = _parse_xml(path)
    desc = read_description(tree, str(path))
    facts, problems = read_mjcf_facts(tree, str(path), described=desc is not None)
    unknown = sorted(set(spec) - set(_YAML_KEYS))
    if unknown:
        problems.append(f"unknown keys {unknown}; valid keys beside an MJCF model: "
                        f"{', '.join(_YAML_KEYS)}")
    if not problems:  # then MuJoCo's compiler: what Pinocchio would misread, with lines
        problems = mjcf_problems(path)
    if problems:
        raise RobotDescriptionError(str(path), problems)
    notes: dict = {"wrapped_top_bodies": facts["top_bodies"] > 1}
    # Pinocchio's parser reads no site of the world, and an equality naming one crashes it
    # (read_mjcf_facts refuses those); an exported file's closures are in its description
    build_path = _wrapped_copy(tree, path, constraints=desc is None) \
        if facts["top_bodies"] > 1 or desc is not None else path
    try:
        model, points, frames = _build(build_path, path)
        try:
            # MuJoCo reads the user's file (a free joint must stay a top-level body)
            notes["inertia_corrected"] = inertias_from_mujoco(model, path)
        except ValueError as exc:
            raise RobotDescriptionError(str(path), [f"MuJoCo cannot compile the model: {exc}"]) \
                from None
    finally:
        if build_path != path:
            build_path.unlink(missing_ok=True)
    model.gravity = pin.Motion(facts["gravity"], np.zeros(3))
    # a body with several MuJoCo joints is one Pinocchio composite joint, named after the
    # first: its coordinates are those of the MuJoCo joints, in order
    notes["composite_joints"] = {k: v for k, v in facts["composite"].items()
                                 if model.existJointName(k)}
    if importlib.util.find_spec("mujoco") is None:
        warnings.warn(f"{path}: mujoco is not installed, so inertia derived from geometry "
                      "is not checked (pip install mujoco)", ModelWarning, stacklevel=2)
    if desc is not None:  # written by export-mjcf: the robot it describes
        told = sorted(set(spec) & {"actuation", "end_effector"})
        if told:
            raise RobotDescriptionError(str(path), [
                f"robot.yaml gives {told}, but {path.name} was written by export-mjcf and "
                "describes its actuation sets and end effector itself: remove them from "
                "robot.yaml (or edit the robot the file was exported from)"])
        robot = load_described(path, tree, facts, model, desc, notes)
        meta = {k: spec[k] for k in ("description", "source", "license") if k in spec}
        if "name" in spec or meta:
            robot = dataclasses.replace(robot, name=str(spec.get("name", robot.name)),
                                        meta={**robot.meta, **meta})
        return robot
    joints = list(model.names[1:])
    sets = spec.get("actuation") or {"actuators": facts["actuated"]}
    problems = []
    if not isinstance(sets, dict) or not all(isinstance(v, list) and v for v in sets.values()):
        problems.append("'actuation' must map set names to non-empty lists of joint names")
        sets = {}
    for sname, js in sets.items():
        for j in js:
            if j not in joints:
                problems.append(f"actuation set '{sname}': unknown joint '{j}'; joints: "
                                f"{choices_text(joints)}")
            elif model.joints[model.getJointId(j)].nv != 1:
                problems.append(f"actuation set '{sname}': joint '{j}' is not a one-dof joint")
    if not sets or not any(sets.values()):
        problems.append("no actuated joint: add <actuator><motor joint=.../></actuator> to the "
                        "model or 'actuation' to robot.yaml")
    cuts = _cuts(model, points, frames, facts["equalities"])
    if not cuts:
        problems.append("the model has no active <connect> or <weld> equality: no loop")
    if problems:
        raise RobotDescriptionError(str(path), problems)
    q0 = pin.neutral(model)
    if facts["key_qpos"] is not None and facts["key_qpos"].size != model.nq:
        raise RobotDescriptionError(str(path), [
            f"the first <keyframe> key has {facts['key_qpos'].size} qpos numbers, the model "
            f"{model.nq} coordinates: it cannot be the assembly's starting guess"])
    if facts["key_qpos"] is not None:
        q0 = facts["key_qpos"].copy()
        for j in range(1, model.njoints):  # MuJoCo quaternions are (w, x, y, z)
            jm = model.joints[j]
            if jm.nq in (4, 7):
                s = jm.idx_q + jm.nq - 4
                q0[s:s + 4] = np.roll(q0[s:s + 4], -1)
    start = "keyframe" if facts["key_qpos"] is not None else "reference pose (qpos0)"
    imported = ImportedModel(model=model, cuts=cuts, q0=q0, start=start,
                             actuation_sets={k: tuple(v) for k, v in sets.items()},
                             gravity=facts["gravity"], source=str(path))
    return build_reduced_robot(
        imported, name=str(spec.get("name", model.name or path.stem)), mode="reference",
        folder=path.parent, end_effector=spec.get("end_effector"), idle_note=None,
        meta={"description": spec.get("description", f"MJCF model {path.name}"),
              "source": spec.get("source", str(path)), "license": spec.get("license", ""),
              "format": "mjcf", "mjcf": notes})


def load_mjcf_folder(folder: Path, spec: dict) -> ParallelRobot:
    """A robot folder whose robot.yaml names an MJCF file of the folder (``mjcf: FILE``)."""
    name = spec["mjcf"]
    path = Path(folder) / str(name)
    if not isinstance(name, str) or not path.is_file():
        raise RobotDescriptionError(str(folder), [
            f"'mjcf' must name an MJCF file of the folder, got {name!r}"])
    return load_mjcf(path, spec)
