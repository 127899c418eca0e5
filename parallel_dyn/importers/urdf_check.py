"""URDF validation that names the real problem (Pinocchio's parser does not).

Pinocchio's ``buildModelFromUrdf`` hides the parser's reason on C-level stderr and
accepts numbers such as ``mass="1.0.0"`` silently (dropping the link's inertia).
These checks run first and report every problem with its line number.
"""
from __future__ import annotations

from pathlib import Path

from lxml import etree

# Attributes that must hold one or several floats, by element tag.
_NUMERIC = {
    "origin": {"xyz": 3, "rpy": 3},
    "mass": {"value": 1},
    "inertia": {k: 1 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
    "axis": {"xyz": 3},
    "limit": {"lower": 1, "upper": 1, "effort": 1, "velocity": 1},
    "box": {"size": 3},
    "cylinder": {"radius": 1, "length": 1},
    "sphere": {"radius": 1},
    "dynamics": {"damping": 1, "friction": 1},
}
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
# Attributes an element cannot do without (urdfdom silently reads a missing one as 0).
_REQUIRED = {
    "mass": ("value",),
    "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    "cylinder": ("radius", "length"),
    "sphere": ("radius",),
    "box": ("size",),
}


def check_urdf(path: Path) -> tuple[list[str], etree._ElementTree | None]:
    """Every problem of a URDF file, each as one line; and the parsed tree.

    Returns:
        (problems, tree): tree is None when the XML itself cannot be parsed.
    """
    try:
        tree = etree.parse(str(path))
    except OSError as exc:
        return [f"{path}: cannot read the file ({exc})"], None
    except etree.XMLSyntaxError as exc:
        return [f"{path}: XML syntax error: {exc}"], None
    root = tree.getroot()
    problems: list[str] = []
    if root.tag != "robot":
        problems.append(f"{path}:{root.sourceline}: root element is <{root.tag}>, expected <robot>")
        return problems, tree
    for el in root.iter():
        if not isinstance(el.tag, str):
            continue
        for attr in _REQUIRED.get(el.tag, ()):
            if el.get(attr) is None:
                problems.append(f"{path}:{el.sourceline}: <{el.tag}> lacks the attribute "
                                f"'{attr}' (required: {', '.join(_REQUIRED[el.tag])})")
        for attr, count in _NUMERIC.get(el.tag, {}).items():
            raw = el.get(attr)
            if raw is None:
                continue
            parts = raw.split()
            try:
                values = [float(p) for p in parts]
            except ValueError:
                values = None
            if values is None or len(values) != count:
                problems.append(
                    f"{path}:{el.sourceline}: <{el.tag} {attr}=\"{raw}\"> must be "
                    f"{count} number{'s' if count > 1 else ''}")
    problems += _inertial_problems(path, root)
    links = [l.get("name") for l in root.findall("link")]
    seen = set()
    for name in links:
        if name in seen:
            problems.append(f"{path}: link '{name}' is defined twice")
        seen.add(name)
    parents: dict[str, list[str]] = {}
    for j in root.findall("joint"):
        jname = j.get("name")
        jtype = j.get("type")
        if jtype not in _JOINT_TYPES:
            problems.append(f"{path}:{j.sourceline}: joint '{jname}' has type '{jtype}'; "
                            f"valid types: {', '.join(_JOINT_TYPES)}")
        for tag in ("parent", "child"):
            el = j.find(tag)
            link = el.get("link") if el is not None else None
            if link is None:
                problems.append(f"{path}:{j.sourceline}: joint '{jname}' has no <{tag} link=...>")
            elif link not in seen:
                problems.append(f"{path}:{j.sourceline}: joint '{jname}' names {tag} link "
                                f"'{link}', which is not defined")
            elif tag == "child":
                parents.setdefault(link, []).append(jname)
    for link, js in parents.items():
        if len(js) > 1:
            problems.append(
                f"{path}: link '{link}' is the child of {len(js)} joints ({', '.join(js)}): "
                "a URDF must be a tree; cut the loop and declare it under 'loops' in robot.yaml")
    roots = [l for l in seen if l not in parents]
    if len(roots) != 1 and not problems:
        problems.append(f"{path}: the links form {len(roots)} separate trees (roots: "
                        f"{', '.join(sorted(roots))}); a URDF has exactly one root link")
    return problems, tree


def _inertial_problems(path: Path, root) -> list[str]:
    """Negative masses and inertia tensors that are not positive semi-definite."""
    import numpy as np
    out = []
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass, inertia = inertial.find("mass"), inertial.find("inertia")
        try:
            m = float(mass.get("value")) if mass is not None else 0.0
            vals = {k: float(inertia.get(k)) for k in _REQUIRED["inertia"]} if inertia is not None else None
        except (TypeError, ValueError):
            continue  # reported above as a malformed number or a missing attribute
        name = link.get("name")
        if m < 0:
            out.append(f"{path}:{mass.sourceline}: link '{name}' has a negative mass {m} kg")
        if vals is not None:
            I = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]],
                          [vals["ixy"], vals["iyy"], vals["iyz"]],
                          [vals["ixz"], vals["iyz"], vals["izz"]]])
            ev = np.linalg.eigvalsh(I)
            tol = 1e-12 * max(1.0, np.abs(ev).max())
            if ev.min() < -tol or ev[0] + ev[1] < ev[2] - tol:
                out.append(f"{path}:{inertia.sourceline}: link '{name}' has an inertia tensor "
                           f"that no body has (principal moments {ev.tolist()} kg*m^2 must be "
                           ">= 0 and satisfy the triangle inequality)")
    return out
