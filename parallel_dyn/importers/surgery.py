"""Model surgery for the reduction: joints replaced by chains, merged or made universal.

Pinocchio models are immutable in their joint structure, so every edit rebuilds the
tree (:func:`_rebuild`), keeping bodies, inertias and frames by name and mapping the
configuration. Used by :func:`parallel_dyn.importers.reduction.reduce_mechanism`:
three revolutes through one point with orthogonal axes become a spherical joint
(:func:`merge_spherical_triples`, how URDF exporters write ball joints), and a
spherical joint whose spin no actuator controls becomes a universal joint
(:func:`spherical_to_universal`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .cuts import Cut


@dataclass
class _Edit:
    """Replace a joint by a chain of joints (or merge it into its parent when chain is None).

    chain: [(name, JointModel, placement of the first joint relative to the parent
    joint's frame (later ones: relative to the previous), q values)].
    """

    chain: list | None


def _rebuild(model: pin.Model, q: np.ndarray, edits: dict[int, _Edit],
             merged_into: dict[int, int]) -> tuple[pin.Model, np.ndarray]:
    """A new model with joints replaced, and the configuration mapped at q.

    ``edits`` maps old joint ids to replacement chains; ``merged_into`` maps old joint
    ids that disappear to the old joint whose new (last) joint carries their bodies
    and frames (their bodies must be massless; their frames keep their placement
    at q). Bodies of replaced joints go to the chain's last joint.
    """
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    new = pin.Model()
    new.name, new.gravity = model.name, model.gravity
    new.inertias[0] = model.inertias[0]  # bodies fixed to the world
    carry = {0: 0}
    qs: list[np.ndarray] = []
    for j in range(1, model.njoints):
        if j in merged_into:
            carry[j] = carry[merged_into[j]]
            if not _is_massless(model.inertias[j]):
                new.appendBodyToJoint(carry[j], model.inertias[j], pin.SE3.Identity())
            continue
        parent = carry[model.parents[j]]
        edit = edits.get(j)
        jm = model.joints[j]
        if edit is None:
            jid = new.addJoint(parent, jm, model.jointPlacements[j], model.names[j])
            qs.append(q[jm.idx_q: jm.idx_q + jm.nq])
        else:
            jid = parent
            for name, jmodel, place, qv in edit.chain:
                jid = new.addJoint(jid, jmodel, place, name)
                qs.append(np.asarray(qv, float))
        new.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
        carry[j] = jid
    nq = np.concatenate(qs) if qs else np.zeros(0)
    ndata = new.createData()
    pin.forwardKinematics(new, ndata, nq)
    for f in list(model.frames)[1:]:
        jid = carry[f.parentJoint]
        if f.parentJoint in merged_into or f.parentJoint in edits:
            place = ndata.oMi[jid].inverse() * data.oMf[model.getFrameId(f.name, f.type)]
        else:
            place = f.placement
        pf = new.getFrameId(model.frames[f.parentFrame].name)
        new.addFrame(pin.Frame(f.name, jid, pf if pf < new.nframes else 0, place, f.type,
                               f.inertia), False)
    return new, nq


def _is_massless(I: pin.Inertia) -> bool:
    return I.mass < 1e-9 and np.abs(I.inertia).max() < 1e-12


def revolute_axis(jm) -> np.ndarray | None:
    """Unit axis (joint frame) of a one-dof revolute joint model, else None."""
    short = jm.shortname()
    for tag, ax in (("RX", (1, 0, 0)), ("RY", (0, 1, 0)), ("RZ", (0, 0, 1))):
        if short == f"JointModel{tag}":
            return np.array(ax, float)
    if short == "JointModelRevoluteUnaligned":
        return np.asarray(jm.extract().axis, float)
    return None


def spherical_triples(model: pin.Model, cuts: list[Cut]) -> list[tuple[int, int, int]]:
    """Chains of three revolute joints that form a spherical joint.

    Conditions: j1 -> j2 -> j3 consecutive, each with one child joint in the chain,
    coincident origins, mutually orthogonal axes, massless bodies on j1 and j2 and
    no cut frame on them (URDF exporters write ball joints this way).
    """
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        children[model.parents[j]].append(j)
    cut_joints = {model.frames[model.getFrameId(n)].parentJoint
                  for c in cuts for n in (c.frame_a, c.frame_b)}
    out, used = [], set()
    for j1 in range(1, model.njoints):
        if j1 in used or len(children[j1]) != 1:
            continue
        j2 = children[j1][0]
        if len(children[j2]) != 1:
            continue
        j3 = children[j2][0]
        axes = [revolute_axis(model.joints[j]) for j in (j1, j2, j3)]
        if any(a is None for a in axes):
            continue
        P2, P3 = model.jointPlacements[j2], model.jointPlacements[j3]
        if np.linalg.norm(P2.translation) > 1e-9 or np.linalg.norm(P3.translation) > 1e-9:
            continue
        # axes in j1's frame at zero angles (orthogonality does not depend on the angles)
        a1, a2, a3 = axes[0], P2.rotation @ axes[1], P2.rotation @ P3.rotation @ axes[2]
        if max(abs(a1 @ a2), abs(a2 @ a3), abs(a1 @ a3)) > 1e-6:
            continue
        if not (_is_massless(model.inertias[j1]) and _is_massless(model.inertias[j2])):
            continue
        if j1 in cut_joints or j2 in cut_joints:
            continue
        out.append((j1, j2, j3))
        used.update((j1, j2, j3))
    return out


def _spherical_name(model: pin.Model, j1: int) -> str:
    name = model.names[j1]
    return name[:-5] if name.endswith("_rev0") else name + "_spherical"


def merge_spherical_triples(model: pin.Model, q: np.ndarray, cuts: list[Cut]):
    """Replace every revolute triple by a spherical joint; returns (model, q, names)."""
    triples = spherical_triples(model, cuts)
    if not triples:
        return model, q, []
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    edits, merged, names = {}, {}, []
    for j1, j2, j3 in triples:
        parent_frame = data.oMi[model.parents[j1]] * model.jointPlacements[j1]
        R = parent_frame.rotation.T @ data.oMi[j3].rotation
        quat = pin.Quaternion(R).coeffs()  # (x, y, z, w), Pinocchio's spherical q
        name = _spherical_name(model, j1)
        edits[j1] = _Edit([(name, pin.JointModelSpherical(), model.jointPlacements[j1], quat)])
        merged[j2] = j1
        merged[j3] = j1
        names.append(name)
    new, nq = _rebuild(model, q, edits, merged)
    return new, nq, names


def spherical_to_universal(model: pin.Model, q: np.ndarray, j: int, axis: np.ndarray):
    """Replace spherical joint j by a universal joint with both axes normal to ``axis``.

    ``axis`` (joint j's child frame) is the spin to remove. The universal's zero is
    the current rotation, so q maps to zeros for it.
    """
    jm = model.joints[j]
    R = pin.Quaternion(q[jm.idx_q + 3], *q[jm.idx_q: jm.idx_q + 3]).matrix()
    a = axis / np.linalg.norm(axis)
    seed = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u1 = seed - a * (seed @ a)
    u1 /= np.linalg.norm(u1)
    u2 = np.cross(a, u1)
    name = model.names[j]
    place = model.jointPlacements[j] * pin.SE3(R, np.zeros(3))
    chain = [(f"{name}_u1", pin.JointModelRevoluteUnaligned(*u1), place, [0.0]),
             (f"{name}_u2", pin.JointModelRevoluteUnaligned(*u2), pin.SE3.Identity(), [0.0])]
    return _rebuild(model, q, {j: _Edit(chain)}, {})


