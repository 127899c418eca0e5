"""URDF validation that names the real problem (Pinocchio's parser does not).

Two layers, both naming the link or joint and the line:

1. :func:`check_urdf` reads the URDF *as written* (lxml, independent of urdfdom) and
   refuses, before any arithmetic, what urdfdom would silently drop or misread: a
   number that is not strictly decimal (``mass="1.0.0"``, ``" 2 "``, ``"1_0"``),
   not finite (``nan``, ``inf``, ``1e400``) or beyond a plausible magnitude
   (:data:`parallel_dyn.validation.BOUNDS`), a zero joint axis, a ``<mimic>``
   (Pinocchio ignores it), links cut off from the root, and the structural
   problems (two parents, several roots, undefined links).
2. :func:`model_problems` compares the model Pinocchio built against that reading:
   every body's mass, centre of mass and inertia (the sum of the links welded to
   it), every joint's type, placement and axis (unit length, the written
   direction), and every link and joint present as a frame. Anything urdfdom
   dropped or changed is an error, so a model that differs from its file never
   reaches the dynamics.

:func:`build_checked_model` runs both around ``pin.buildModelFromUrdf`` and keeps
urdfdom's own messages (written on C-level stderr) in the error.
"""
from __future__ import annotations

import logging
import math
import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from ..validation import strict_float, value_problem
from .urdf_model import (_AXIS_TYPES, _JOINT_SIZES, WrittenJoint, WrittenLink,  # noqa: F401
                         WrittenURDF, _inertia_matrix, _numbers, model_problems, read_written)
from ..fileio import note_input
from ..resources import check_model_size, read_limited_bytes
from ..errors import URDFParseError

# Attributes that hold one or several numbers: (count, kind of quantity), by element tag.
_NUMERIC = {
    "origin": {"xyz": (3, "length"), "rpy": (3, "angle")},
    "mass": {"value": (1, "mass")},
    "inertia": {k: (1, "inertia") for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
    "axis": {"xyz": (3, "length")},
    "limit": {k: (1, "number") for k in ("lower", "upper", "effort", "velocity")},
    "box": {"size": (3, "length")},
    "cylinder": {"radius": (1, "length"), "length": (1, "length")},
    "sphere": {"radius": (1, "length")},
    "dynamics": {"damping": (1, "number"), "friction": (1, "number")},
    "mesh": {"scale": (3, "number")},
}
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_REQUIRED = {
    "mass": ("value",),
    "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    "cylinder": ("radius", "length"),
    "sphere": ("radius",),
    "box": ("size",),
}


def read_tree(path: Path, max_bytes: int | None = None):
    """Parse a URDF file with lxml: (tree, None) or (None, problem)."""
    note_input(path)
    try:
        data = read_limited_bytes(path, "URDF", max_bytes=max_bytes)
        tree = etree.ElementTree(etree.fromstring(
            data, parser=etree.XMLParser(resolve_entities=False, huge_tree=False),
            base_url=str(path)))
    except OSError as exc:
        return None, f"{path}: cannot read the file ({exc.strerror or exc})"
    except etree.XMLSyntaxError as exc:
        return None, f"{path}: XML syntax error: {exc}"
    return tree, None


def check_urdf(path: Path) -> tuple[list[str], etree._ElementTree | None]:
    """Every problem of a URDF file as written, each as one line; and the parsed tree.

    Returns:
        (problems, tree): tree is None when the XML itself cannot be parsed.
    Raises:
        ResourceLimitError: the file or its number of links exceeds a resource limit.
    """
    tree, problem = read_tree(Path(path))
    if tree is None:
        return [problem], None
    root = tree.getroot()
    problems: list[str] = []
    if root.tag != "robot":
        problems.append(f"{path}:{root.sourceline}: root element is <{root.tag}>, expected <robot>")
        return problems, tree
    _check_size(root)
    for el in root.iter():
        if not isinstance(el.tag, str):
            continue
        for attr in _REQUIRED.get(el.tag, ()):
            if el.get(attr) is None:
                problems.append(f"{path}:{el.sourceline}: <{el.tag}> lacks the attribute "
                                f"'{attr}' (required: {', '.join(_REQUIRED[el.tag])})")
        for attr, (count, kind) in _NUMERIC.get(el.tag, {}).items():
            raw = el.get(attr)
            if raw is None:
                continue
            values = _numbers(raw, count)
            if values is None:
                problems.append(f"{_where(path, el, attr, raw)}: {_number_problem(raw, count)}")
                continue
            for v in values:
                why = value_problem(v, kind, non_negative=el.tag == "mass")
                if why:
                    problems.append(f"{_where(path, el, attr, raw)}: the value {why}")
                    break
    problems += _inertial_problems(path, root)
    problems += _structure_problems(path, root)
    return problems, tree


def _number_problem(raw: str, count: int) -> str:
    """Why an attribute is not ``count`` numbers as urdfdom reads them."""
    expected = (f"{count} decimal numbers separated by spaces" if count > 1
                else "one decimal number")
    parts = [p for p in raw.split(" ") if p] if count > 1 else [raw]
    for p in parts:
        try:
            if not math.isfinite(float(p)):
                return f"'{p.strip()}' is not a finite number (urdfdom would drop the element)"
        except ValueError:
            pass
    return f"must be {expected} (urdfdom cannot read it and would drop the element)"


def _where(path, el, attr: str, raw: str) -> str:
    return f"{path}:{el.sourceline}: <{el.tag} {attr}=\"{raw}\"> {_owner(el)}"


def _owner(el) -> str:
    """'of link NAME' / 'of joint NAME' for an element inside a link or joint."""
    for anc in el.iterancestors():
        if anc.tag in ("link", "joint"):
            return f"of {anc.tag} '{anc.get('name')}'"
    return ""


def _check_size(root) -> None:
    n_links = sum(1 for _ in root.iterfind("link"))
    types = [j.get("type") for j in root.iterfind("joint")]
    nv = sum(_JOINT_SIZES.get(t, (0, 0))[1] for t in types)
    moving = sum(1 for t in types if t in _JOINT_SIZES)
    check_model_size(joints=moving, frames=n_links + len(types), nv=nv,
                     what=f"the URDF ({n_links} links, {len(types)} joints)")


def _structure_problems(path: Path, root) -> list[str]:
    problems = []
    seen: set[str] = set()
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            problems.append(f"{path}:{link.sourceline}: a <link> has no name")
            continue
        if name in seen:
            problems.append(f"{path}:{link.sourceline}: link '{name}' is defined twice")
        seen.add(name)
    for j in root.findall("joint"):
        if not j.get("name"):
            problems.append(f"{path}:{j.sourceline}: a <joint> has no name")
        elif j.get("name") in seen:
            problems.append(f"{path}:{j.sourceline}: joint '{j.get('name')}' has the name of a "
                            "link: Pinocchio's frames of that name would be ambiguous; rename one")
    if problems:
        return problems
    parents: dict[str, list[str]] = {}
    children: dict[str, list[str]] = {}
    joint_names: set[str] = set()
    ends_missing: list[str] = []
    for j in root.findall("joint"):
        jname, jtype = j.get("name"), j.get("type")
        if jname in joint_names:
            problems.append(f"{path}:{j.sourceline}: joint '{jname}' is defined twice")
        joint_names.add(jname)
        if jtype not in _JOINT_TYPES:
            problems.append(f"{path}:{j.sourceline}: joint '{jname}' has type '{jtype}'; "
                            f"valid types: {', '.join(_JOINT_TYPES)}")
        if j.find("mimic") is not None:
            problems.append(f"{path}:{j.find('mimic').sourceline}: joint '{jname}' has a <mimic>: "
                            "Pinocchio's URDF reader ignores it (the joint would move freely); "
                            "remove it and declare the coupling as a loop in robot.yaml")
        axis = j.find("axis")
        if jtype in _AXIS_TYPES and axis is not None:
            vals = _numbers(axis.get("xyz", "1 0 0"), 3)
            if vals is not None and max(abs(v) for v in vals) < 1e-9:
                problems.append(f"{path}:{axis.sourceline}: joint '{jname}' ({jtype}) has the "
                                f"zero axis '{axis.get('xyz')}'; give a unit vector such as "
                                "'0 0 1'")
        ends = {}
        for tag in ("parent", "child"):
            el = j.find(tag)
            link = el.get("link") if el is not None else None
            if link is None:
                problems.append(f"{path}:{j.sourceline}: joint '{jname}' has no <{tag} link=...>")
            elif link not in seen:
                problems.append(f"{path}:{j.sourceline}: joint '{jname}' names {tag} link "
                                f"'{link}', which is not defined")
            else:
                ends[tag] = link
        if len(ends) < 2:
            ends_missing.append(jname)
        else:
            parents.setdefault(ends["child"], []).append(jname)
            children.setdefault(ends["parent"], []).append(ends["child"])
    for link, js in parents.items():
        if len(js) > 1:
            problems.append(
                f"{path}: link '{link}' is the child of {len(js)} joints ({', '.join(js)}): "
                "a URDF must be a tree; cut the loop and declare it under 'loops' in robot.yaml")
    roots = sorted(l for l in seen if l not in parents)
    if any(len(js) > 1 for js in parents.values()) or len(ends_missing) > 0:
        return problems
    if len(roots) != 1:
        if roots:
            problems.append(f"{path}: the links form {len(roots)} separate trees (roots: "
                            f"{', '.join(roots)}); a URDF has exactly one root link")
        elif seen:
            problems.append(f"{path}: every link has a parent joint (the joints form a cycle): "
                            "a URDF has exactly one root link")
    if len(roots) == 1:
        reached, todo = {roots[0]}, [roots[0]]
        while todo:
            for c in children.get(todo.pop(), []):
                if c not in reached:
                    reached.add(c)
                    todo.append(c)
        lost = sorted(seen - reached)
        if lost:
            problems.append(f"{path}: link(s) {', '.join(lost)} cannot be reached from the root "
                            f"link '{roots[0]}': their joints form a cycle cut off from the tree "
                            "(urdfdom would drop them); attach them to the tree")
    return problems


def _inertial_problems(path: Path, root) -> list[str]:
    """Negative masses and inertia tensors that are not positive semi-definite."""
    out = []
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass, inertia = inertial.find("mass"), inertial.find("inertia")
        m = strict_float(mass.get("value")) if mass is not None else 0.0
        vals = {k: strict_float(inertia.get(k)) for k in _REQUIRED["inertia"]} \
            if inertia is not None else None
        if m is None or (vals is not None and None in vals.values()):
            continue  # reported as a malformed number or a missing attribute
        if not np.isfinite([m] + list((vals or {}).values())).all():
            continue  # reported as a non-finite value
        name = link.get("name")
        if m < 0:
            out.append(f"{path}:{mass.sourceline}: link '{name}' has a negative mass {m} kg")
        if vals is not None:
            ev = np.linalg.eigvalsh(_inertia_matrix(vals))
            tol = 1e-12 * max(1.0, np.abs(ev).max())
            if ev.min() < -tol or ev[0] + ev[1] < ev[2] - tol:
                out.append(f"{path}:{inertia.sourceline}: link '{name}' has an inertia tensor "
                           f"that no body has (principal moments {ev.tolist()} kg*m^2 must be "
                           ">= 0 and satisfy the triangle inequality)")
    return out


# -- building --------------------------------------------------------------------------------

class CapturedText:
    """What a :func:`captured_stderr` block wrote (``text``, set when the block ends)."""

    text = ""


@contextmanager
def captured_stderr():
    """Capture the process's C-level stderr (urdfdom writes its messages there)."""
    cap = CapturedText()
    with tempfile.TemporaryFile(mode="w+") as buf:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(buf.fileno(), 2)
        try:
            yield cap
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            buf.seek(0)
            cap.text = buf.read()


def build_checked_model(urdf: Path):
    """``pin.buildModelFromUrdf`` of a URDF checked as written, then checked as built.

    Raises:
        URDFParseError: every problem of the file as written (:func:`check_urdf`), the
        parser's failure with urdfdom's own message, or every difference between the
        model and the file (:func:`model_problems`).
        ResourceLimitError: the file or the model exceeds a resource limit.
    """
    urdf = Path(urdf)
    problems, tree = check_urdf(urdf)
    if problems:
        raise URDFParseError(str(urdf), problems)
    failure = None
    logging.getLogger(__name__).info("building the Pinocchio model of %s (urdfdom)", urdf)
    with captured_stderr() as err:
        try:
            model = pin.buildModelFromUrdf(str(urdf))
        except (ValueError, RuntimeError) as exc:
            failure = exc
    if failure is not None:
        raise URDFParseError(str(urdf), [f"Pinocchio cannot build the model: {failure} "
                                         f"{err.text.strip()}"])
    problems = model_problems(read_written(urdf, tree), model)
    if problems:
        said = " ".join(line.strip() for line in err.text.splitlines()
                        if line.strip().startswith("Error"))
        if said:
            problems.append(f"urdfdom said: {said}")
        raise URDFParseError(str(urdf), problems)
    return model
