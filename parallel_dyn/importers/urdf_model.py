"""The URDF as written (numbers read as urdfdom reads them), and the comparison of
the model Pinocchio built with it (issue 9).

:func:`read_written` gives the links' inertials and the joints' types, origins and
axes exactly as the file writes them (lxml, independent of urdfdom);
:func:`model_problems` lists every difference with a ``pin.Model`` built from it: a
missing link or joint, a joint of another type, placement or axis, a body whose mass,
centre of mass or inertia is not the sum of the links welded to it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..validation import strict_float

#: The six attributes of <inertia>.
INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
#: (nq, nv) of the Pinocchio joint each URDF joint type becomes.
_JOINT_SIZES = {"revolute": (1, 1), "continuous": (2, 1), "prismatic": (1, 1),
                "floating": (7, 6), "planar": (4, 3)}
_AXIS_TYPES = ("revolute", "continuous", "prismatic", "planar")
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


def _inertia_matrix(v: dict) -> np.ndarray:
    return np.array([[v["ixx"], v["ixy"], v["ixz"]],
                     [v["ixy"], v["iyy"], v["iyz"]],
                     [v["ixz"], v["iyz"], v["izz"]]])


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
                                              for k in INERTIA_KEYS})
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
        if not (abs(np.linalg.norm(col) - 1.0) < _REL_TOL and _close(col, want, 1.0)):
            what = "normal" if j.type == "planar" else "axis"
            hint = (" (Pinocchio's planar joint moves in the xy-plane of its frame: give "
                    "axis '0 0 1' and orient the joint with its origin rpy)"
                    if j.type == "planar" else "")
            out.append(f"{path}:{j.line}: joint '{j.name}' ({j.type}) has the {what} "
                       f"{np.round(col, 9).tolist()} in the model Pinocchio built, the URDF as "
                       f"written gives {j.axis.tolist()}{hint}")
    return out


def _inertia_problems(written: WrittenURDF, model, body_of) -> list[str]:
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
