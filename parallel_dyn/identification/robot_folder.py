"""A robot folder (URDF + robot.yaml) like a robot's own, with other inertial parameters.

The identified robot (and, in the tests, a perturbed one) is the robot's folder with
every body's ``<inertial>`` rewritten from standard parameters (Pinocchio's order,
joint frame): a body is the child link of its joint plus the links welded below it by
fixed joints (Pinocchio merges them), so the whole body's inertia is written on the
child link and the welded links' ``<inertial>`` is removed. The URDF link frame of a
joint's child is the joint frame, so ``origin xyz = h / m`` and the inertia about the
centre of mass is ``I - m (|c|^2 1 - c c^T)``. The joints' friction goes to
robot.yaml's ``friction`` section. Only robot folders with a URDF (``builtin`` kind)
can be rewritten.
"""
from __future__ import annotations

import shutil
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import yaml

from ..errors import IdentificationError
from ..importers.registry import robot_yaml_format
from ..model.robot import ParallelRobot


def _urdf_of(robot: ParallelRobot) -> tuple[Path, Path, dict]:
    folder = robot.folder
    if folder is None or not (Path(folder) / "robot.yaml").is_file():
        raise IdentificationError(f"robot '{robot.name}' has no robot folder to rewrite")
    spec = yaml.safe_load((Path(folder) / "robot.yaml").read_text(encoding="utf-8"))
    urdf = spec.get("urdf") if isinstance(spec, dict) else None
    if not urdf or not (Path(folder) / str(urdf)).is_file():
        fmt = robot_yaml_format(spec) if isinstance(spec, dict) else "unknown"
        raise IdentificationError(
            f"robot '{robot.name}' is a {fmt} robot (its robot.yaml names no URDF): the "
            "identified robot folder (robot/) is written for URDF robot folders only; the "
            "result is in parameters.csv (base parameters) and friction.csv")
    return Path(folder), Path(folder) / str(urdf), spec


def _fmt(x: float) -> str:
    return repr(float(x))


def body_inertial(p: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], centre of mass [m] (3,), inertia about it [kg*m^2] (3, 3)) of a
    body's 10 standard parameters (joint frame)."""
    m = float(p[0])
    h = np.asarray(p[1:4], float)
    ixx, ixy, iyy, ixz, iyz, izz = p[4:10]
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], float)
    c = h / m if m > 0 else np.zeros(3)
    Ic = I - m * (c @ c * np.eye(3) - np.outer(c, c))
    return m, c, Ic


def write_robot_folder(robot: ParallelRobot, pi: np.ndarray, dest: str | Path, *,
                       name: str | None = None, description: str = "",
                       friction: dict | None = None) -> Path:
    """Copy the robot's folder into ``dest`` (created; it must not exist or be empty) with
    the inertial parameters ``pi`` (10 per body, shape (10 nb,)). Returns ``dest``.

    ``name`` replaces the robot's name in robot.yaml (default: unchanged); ``friction``,
    when given, replaces its ``friction`` section ({joint: {viscous, coulomb, offset}},
    :mod:`parallel_dyn.model.friction`; an empty dict removes it).
    """
    folder, urdf, spec = _urdf_of(robot)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for item in folder.iterdir():
        if item.is_file() and item != urdf and item.name != "robot.yaml":
            shutil.copy2(item, dest / item.name)
    tree = ET.parse(urdf)
    root = tree.getroot()
    links = {el.get("name"): el for el in root.findall("link")}
    joints = root.findall("joint")
    fixed_children: dict[str, list[str]] = {}
    for j in joints:
        if j.get("type") == "fixed":
            fixed_children.setdefault(j.find("parent").get("link"), []).append(
                j.find("child").get("link"))
    by_name = {j.get("name"): j for j in joints}
    model = robot.model
    pi = np.asarray(pi, float)
    for jid in range(1, model.njoints):
        jel = by_name.get(model.names[jid])
        if jel is None:
            raise IdentificationError(f"joint '{model.names[jid]}' of robot '{robot.name}' is "
                                      f"not a joint of {urdf.name}")
        child = links[jel.find("child").get("link")]
        stack = list(fixed_children.get(child.get("name"), []))
        while stack:  # links welded to this body: their inertia is in the body's
            welded = links[stack.pop()]
            stack += fixed_children.get(welded.get("name"), [])
            for el in welded.findall("inertial"):
                welded.remove(el)
        for el in child.findall("inertial"):
            child.remove(el)
        m, c, Ic = body_inertial(pi[10 * (jid - 1):10 * jid])
        inertial = ET.Element("inertial")
        ET.SubElement(inertial, "origin", xyz=" ".join(map(_fmt, c)), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=_fmt(m))
        ET.SubElement(inertial, "inertia", ixx=_fmt(Ic[0, 0]), ixy=_fmt(Ic[0, 1]),
                      ixz=_fmt(Ic[0, 2]), iyy=_fmt(Ic[1, 1]), iyz=_fmt(Ic[1, 2]),
                      izz=_fmt(Ic[2, 2]))
        child.insert(0, inertial)
    tree.write(dest / urdf.name, encoding="utf-8", xml_declaration=True)
    spec = dict(spec)
    if name is not None:
        spec["name"] = name
    if description:
        spec["description"] = description
    if friction is not None:
        spec.pop("friction", None)
        if friction:
            spec["friction"] = {j: {k: float(v) for k, v in e.items()} for j, e in friction.items()}
    (dest / "robot.yaml").write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
    return dest
