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

import os
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

from ..validation import strict_float, value_problem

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
#: (nq, nv) of the Pinocchio joint each URDF joint type becomes.
_JOINT_SIZES = {"revolute": (1, 1), "continuous": (2, 1), "prismatic": (1, 1),
                "floating": (7, 6), "planar": (4, 3)}
_AXIS_TYPES = ("revolute", "continuous", "prismatic", "planar")
# Attributes an element cannot do without (urdfdom silently reads a missing one as 0).
_REQUIRED = {
    "mass": ("value",),
    "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    "cylinder": ("radius", "length"),
    "sphere": ("radius",),
    "box": ("size",),
}
#: Relative tolerance of the model-against-file comparison (both read the same decimal
#: strings; the sums over welded links and the frame changes round at 1e-16).
_REL_TOL = 1e-9


@dataclass
class WrittenLink:
    """A link as written: name, line, and its inertial (None without one).

    Attributes:
        mass [kg]; com: inertial origin xyz [m] and rpy [rad], shape (3,) each;
        inertia: rotational inertia about the com in the inertial frame [kg*m^2], (3, 3).
    """

    name: str
    line: int
    inertial_line: int | None = None
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com_rpy: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))


@dataclass
class WrittenJoint:
    """A joint as written: type, parent and child links, origin [m, rad], axis (unit or not)."""

    name: str
    line: int
    type: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray


@dataclass
class WrittenURDF:
    """The URDF as written (independent of urdfdom): links and joints by name, the root."""

    path: Path
    links: dict[str, WrittenLink]
    joints: dict[str, WrittenJoint]
    root: str | None


def _numbers(raw: str, count: int) -> list[float] | None:
    """``count`` numbers separated by spaces, as urdfdom reads them (no tabs, strict)."""
    parts = [p for p in raw.split(" ") if p] if count > 1 else [raw]
    vals = [strict_float(p) for p in parts]
    return vals if len(vals) == count and all(v is not None for v in vals) else None


def read_tree(path: Path, max_bytes: int | None = None):
    """Parse a URDF file with lxml: (tree, None) or (None, problem)."""
    from ..resources import read_limited_bytes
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
    import math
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
    from ..resources import check_model_size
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


def _inertia_matrix(v: dict) -> np.ndarray:
    return np.array([[v["ixx"], v["ixy"], v["ixz"]],
                     [v["ixy"], v["iyy"], v["iyz"]],
                     [v["ixz"], v["iyz"], v["izz"]]])


# -- the URDF as written, and the model Pinocchio built from it -----------------------------

def read_written(path: Path, tree) -> WrittenURDF:
    """The links and joints of a URDF that :func:`check_urdf` accepted, as written."""
    root = tree.getroot()

    def vec(el, attr, default):
        raw = el.get(attr) if el is not None else None
        return np.array(default, float) if raw is None else np.array(_numbers(raw, 3))

    links = {}
    for el in root.findall("link"):
        wl = WrittenLink(el.get("name"), el.sourceline)
        inertial = el.find("inertial")
        if inertial is not None:
            origin, mass, inertia = (inertial.find(t) for t in ("origin", "mass", "inertia"))
            wl.inertial_line = inertial.sourceline
            wl.mass = strict_float(mass.get("value")) if mass is not None else 0.0
            wl.com = vec(origin, "xyz", (0, 0, 0))
            wl.com_rpy = vec(origin, "rpy", (0, 0, 0))
            if inertia is not None:
                wl.inertia = _inertia_matrix({k: strict_float(inertia.get(k))
                                              for k in _REQUIRED["inertia"]})
        links[wl.name] = wl
    joints = {}
    for el in root.findall("joint"):
        origin = el.find("origin")
        joints[el.get("name")] = WrittenJoint(
            el.get("name"), el.sourceline, el.get("type"), el.find("parent").get("link"),
            el.find("child").get("link"), vec(origin, "xyz", (0, 0, 0)),
            vec(origin, "rpy", (0, 0, 0)), vec(el.find("axis"), "xyz", (1, 0, 0)))
    child_of = {j.child for j in joints.values()}
    roots = [n for n in links if n not in child_of]
    return WrittenURDF(Path(path), links, joints, roots[0] if len(roots) == 1 else None)


def _se3(xyz, rpy):
    import pinocchio as pin
    return pin.SE3(pin.rpy.rpyToMatrix(np.asarray(rpy, float)), np.asarray(xyz, float))


def _close(a, b, scale=None) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    s = max(np.abs(a).max(initial=0.0), np.abs(b).max(initial=0.0)) if scale is None else scale
    return bool(np.all(np.abs(a - b) <= _REL_TOL * s + 1e-300))


def model_problems(written: WrittenURDF, model) -> list[str]:
    """Every difference between a Pinocchio model and the URDF it was built from.

    Checked: each link and joint is a frame of the model; each moving joint has the
    Pinocchio joint its type makes (nq, nv), the written placement, and the written
    axis as a unit vector of its motion subspace; each body (a moving joint's child
    link and the links welded to it by fixed joints, or the root's) has the mass,
    centre of mass and rotational inertia of the sum of those links' inertials.

    Args:
        written: from :func:`read_written`; model: ``pin.buildModelFromUrdf`` of the file.
    Returns:
        one line per difference, naming the link or joint and its line.
    """
    import pinocchio as pin
    path = written.path
    problems: list[str] = []
    frames = {(f.name, f.type) for f in model.frames}
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    body_of: dict[str, tuple[int, object]] = {}  # link -> (joint id, link frame in joint frame)
    if written.root is None:
        return problems
    body_of[written.root] = (0, pin.SE3.Identity())
    todo = [written.root]
    by_parent: dict[str, list[WrittenJoint]] = {}
    for j in written.joints.values():
        by_parent.setdefault(j.parent, []).append(j)
    while todo:
        parent = todo.pop()
        jid_p, M_p = body_of[parent]
        for j in by_parent.get(parent, []):
            M_j = M_p * _se3(j.xyz, j.rpy)
            if j.type == "fixed":
                body_of[j.child] = (jid_p, M_j)
                if (j.name, pin.FrameType.FIXED_JOINT) not in frames:
                    problems.append(f"{path}:{j.line}: fixed joint '{j.name}' is missing from "
                                    "the model Pinocchio built")
            elif not model.existJointName(j.name):
                problems.append(f"{path}:{j.line}: joint '{j.name}' is missing from the model "
                                "Pinocchio built")
                continue
            else:
                jid = model.getJointId(j.name)
                problems += _joint_problems(path, j, model, data, jid, M_j)
                body_of[j.child] = (jid, pin.SE3.Identity())
            todo.append(j.child)
    for name, link in written.links.items():
        if (name, pin.FrameType.BODY) not in frames:
            problems.append(f"{path}:{link.line}: link '{name}' is missing from the model "
                            "Pinocchio built")
    problems += _inertia_problems(written, model, body_of)
    return problems


def _joint_problems(path, j: WrittenJoint, model, data, jid: int, M_expected) -> list[str]:
    import pinocchio as pin
    out = []
    jm = model.joints[jid]
    nq, nv = _JOINT_SIZES[j.type]
    if (jm.nq, jm.nv) != (nq, nv):
        return [f"{path}:{j.line}: joint '{j.name}' ({j.type}) became {jm.shortname()} "
                f"(nq {jm.nq}, nv {jm.nv}) in the model Pinocchio built; a {j.type} joint "
                f"has nq {nq}, nv {nv}"]
    M = model.jointPlacements[jid]
    scale = 1.0 + np.abs(M_expected.translation).max()
    if not (_close(M.translation, M_expected.translation, scale)
            and _close(M.rotation, M_expected.rotation, 1.0)):
        out.append(f"{path}:{j.line}: joint '{j.name}' is placed at "
                   f"{np.round(M.translation, 9).tolist()} in the model Pinocchio built, the "
                   f"URDF as written gives {np.round(M_expected.translation, 9).tolist()} "
                   "(with its rpy)")
    if j.type in _AXIS_TYPES:
        S = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL)[:, jm.idx_v:jm.idx_v + nv]
        col = S[3:, 2] if j.type == "planar" else (S[:3, 0] if j.type == "prismatic" else S[3:, 0])
        norm = float(np.linalg.norm(j.axis))
        want = j.axis / norm if norm > 0 else j.axis
        if not (abs(np.linalg.norm(col) - 1.0) < 1e-9 and _close(col, want, 1.0)):
            what = "normal" if j.type == "planar" else "axis"
            hint = (" (Pinocchio's planar joint moves in the xy-plane of its frame: give "
                    "axis '0 0 1' and orient the joint with its origin rpy)"
                    if j.type == "planar" else "")
            out.append(f"{path}:{j.line}: joint '{j.name}' ({j.type}) has the {what} "
                       f"{np.round(col, 9).tolist()} in the model Pinocchio built, the URDF as "
                       f"written gives {j.axis.tolist()}{hint}")
    return out


def _inertia_problems(written: WrittenURDF, model, body_of) -> list[str]:
    import pinocchio as pin
    path = written.path
    members: dict[int, list[WrittenLink]] = {}
    expected: dict[int, object] = {}
    for name, (jid, M_link) in body_of.items():
        link = written.links[name]
        members.setdefault(jid, []).append(link)
        I = expected.setdefault(jid, pin.Inertia.Zero())
        if link.inertial_line is not None:
            local = pin.Inertia(link.mass, np.zeros(3), link.inertia)
            expected[jid] = I + (M_link * _se3(link.com, link.com_rpy)).act(local)
    out = []
    for jid, I_exp in expected.items():
        I_mod = model.inertias[jid]
        m_scale = max(abs(I_exp.mass), abs(I_mod.mass))
        rot_scale = max(np.abs(I_exp.inertia).max(), np.abs(I_mod.inertia).max())
        lever_scale = 1.0 + max(np.abs(I_exp.lever).max(), np.abs(I_mod.lever).max())
        ok = (_close(I_mod.mass, I_exp.mass, m_scale)
              and (m_scale == 0 or _close(I_mod.lever, I_exp.lever, lever_scale))
              and _close(I_mod.inertia, I_exp.inertia, rot_scale))
        if ok:
            continue
        links = members[jid]
        with_inertial = [l for l in links if l.inertial_line is not None] or links
        names = ", ".join(f"'{l.name}' (<inertial> at line {l.inertial_line})"
                          if l.inertial_line else f"'{l.name}' (line {l.line})"
                          for l in with_inertial)
        body = "the root body" if jid == 0 else f"the body of joint '{model.names[jid]}'"
        out.append(
            f"{path}:{with_inertial[0].inertial_line or with_inertial[0].line}: link(s) {names}: "
            f"{body} has mass {I_mod.mass:.9g} kg, centre of mass "
            f"{np.round(I_mod.lever, 9).tolist()} m and inertia diagonal "
            f"{np.round(np.diag(I_mod.inertia), 12).tolist()} kg*m^2 in the model Pinocchio "
            f"built, the URDF as written gives {I_exp.mass:.9g} kg, "
            f"{np.round(I_exp.lever, 9).tolist()} m, {np.round(np.diag(I_exp.inertia), 12).tolist()} "
            "kg*m^2: urdfdom dropped or changed an <inertial>")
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
    import pinocchio as pin

    from ..errors import URDFParseError
    urdf = Path(urdf)
    problems, tree = check_urdf(urdf)
    if problems:
        raise URDFParseError(str(urdf), problems)
    failure = None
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
