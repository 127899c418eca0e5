"""Gepetto "Extended URDF" robots, and the loop reduction every imported model needs.

The Gepetto format (example-parallel-robots, arXiv 2504.04767) is an unchanged URDF
tree plus a ``robot.yaml`` beside it with parallel lists::

    closed_loop: [[frameA, frameB], ...]   # frames that coincide when assembled
    type: ['6d', ...]                      # '3d' (points coincide) or '6d' (frames weld)
    name_mot: [joint, ...]                 # actuated joints
    joint_name: [joint, ...]               # optional joint substitutions:
    joint_type: [SPHERICAL | FIXED | CARDAN, ...]

Optional keys of our own may be added to such a file: ``end_effector``
({frame, coordinates}, as in schema 1), ``gravity``, ``name``, ``description``,
``source``, ``license``.

Why a reduction. A declared cut is a 3D point or 6D weld constraint, but in the
mechanism some of its rows are redundant (a 6D weld on a planar loop has three
rows that hold identically) and the tree may have motions no actuator controls
and nothing resists (the spin of a rod with spherical joints at both ends, or
two coaxial revolute joints around a cut). Neither is physical freedom that
matters, and both make the constraint or actuation matrices singular. The loader
therefore, at the configuration assembled from the neutral pose:

1. keeps, for each cut, only the independent rows: a :class:`SubspaceClosure`
   whose rows are ``E^T e(q)``, ``e = [R_a^T (p_b - p_a), log3(R_a^T R_b)]`` the
   cut's error in frame A's axes and ``E`` (6 x r, constant in frame A's axes)
   the basis of the rows the mechanism can violate. For a planar loop this
   plane is fixed in every body of the loop, so the dropped rows are zero for
   every configuration, not only at the assembly;
2. finds the "idle" directions: joint motions that the loops allow, the actuators
   do not control, and that move no joint origin (spins about an axis through the
   joints); it locks, for each, the passive joint that takes most of that motion
   (``pin.buildReducedModel`` at the assembled value). A spherical joint
   becomes a universal joint, two coaxial revolutes become one. Any remaining
   uncontrolled motion that does move the mechanism is an error (too few
   actuators), never silently locked.

Everything reported on the way is kept in ``robot.meta['reduction']``.

Task coordinates: Gepetto files name no end effector. Unless ``end_effector`` is
given, the task is the massive body farthest from the root joint (a foot, an
effector) with as many of its coordinates as the mobility, chosen for the best
conditioned ``[K; J_task]`` (translations preferred when about as good); when no
single body will do (two legs), rows are added greedily from several bodies.
See docs/robot-library.md.
"""
from __future__ import annotations

import io
import itertools
import warnings
from contextlib import redirect_stderr
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..model.closures import SubspaceClosure, SubspaceConstraints
from ..errors import AssemblyError, RobotDescriptionError, choices_text
from ..model.robot import ParallelRobot, WorkingMode
from ..model.tasks import TASK_COORDINATES, MultiFrameTask, TaskMap

#: Gepetto cut types and the full closure they declare.
GEPETTO_TYPES = {"3d": "point", "3D": "point", "6d": "frame", "6D": "frame"}
#: Joint substitutions of the Gepetto format.
JOINT_SUBSTITUTIONS = ("SPHERICAL", "FIXED", "CARDAN")
_GEPETTO_KEYS = ("closed_loop", "type", "name_mot", "joint_name", "joint_type")
_OUR_KEYS = ("end_effector", "gravity", "name", "description", "source", "license")
#: Relative singular-value threshold for rank decisions at one configuration [-].
RANK_TOL = 1e-9
#: Relative threshold for a cut's structural rows (range over probe configurations):
#: directions the tree changes only through modelling noise (axes parallel to ~1e-8
#: rad in a rounded file) count as structurally zero [-].
STRUCTURAL_TOL = 1e-6
#: Assembly tolerance on the full cut error [m, rad].
ASSEMBLY_TOL = 1e-12
#: An uncontrolled motion is idle when no joint origin moves by more than this
#: fraction of the mechanism's size per radian of the motion [-].
IDLE_LEVER = 1e-2
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class ModelWarning(UserWarning):
    """A third-party model was loaded with a simplification (e.g. without visuals)."""


# -- cuts: the declared (full) closures ------------------------------------------------------

@dataclass(frozen=True)
class Cut:
    """A declared loop cut: frames A and B coincide (kind 'point': origins; 'frame': poses)."""

    name: str
    frame_a: str
    frame_b: str
    kind: str

    @property
    def dim(self) -> int:
        """Rows of the full closure."""
        return 3 if self.kind == "point" else 6


def _full_closures(model: pin.Model, cuts: list[Cut]) -> list[SubspaceClosure]:
    out = []
    for c in cuts:
        fa, fb = model.getFrameId(c.frame_a), model.getFrameId(c.frame_b)
        out.append(SubspaceClosure(c.name, "subspace", c.frame_a, c.frame_b, fa, fb,
                                   model.frames[fa].parentJoint, model.frames[fb].parentJoint,
                                   basis=np.eye(c.dim), parent_kind=c.kind))
    return out


def cut_errors(model: pin.Model, data: pin.Data, cuts: list[Cut], q: np.ndarray,
               *, jacobian: bool = True) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    """Full cut errors e_k (3 or 6 each) [m, rad] and, optionally, de_k/dq (exact)."""
    from ..model.frames import FrameSampler
    closures = _full_closures(model, cuts)
    sampler = FrameSampler([f for c in closures for f in (c.frame_a_id, c.frame_b_id)],
                           rotations=True, angular_velocity=False)
    fb = sampler.sample_positions(model, data, np.asarray(q, float)[None])
    errs = [c.error_batch(fb)[0] for c in closures]
    jacs = [c.error_jacobian_batch(fb)[0] for c in closures] if jacobian else None
    return errs, jacs


def _lm(model: pin.Model, cuts: list[Cut], q: np.ndarray, tol: float, max_iter: int):
    """Levenberg-Marquardt on the full cut errors from q: (q, residual, iterations, errors)."""
    data = model.createData()
    errs, jacs = cut_errors(model, data, cuts, q)
    e, J = np.concatenate(errs), np.vstack(jacs)
    cost = float(e @ e)
    mu, it = 1e-2, 0
    eye = np.eye(model.nv)
    for it in range(max_iter):
        if np.sqrt(cost) < tol:
            break
        dq = -np.linalg.solve(J.T @ J + mu * eye, J.T @ e)
        qn = pin.integrate(model, q, dq)
        errs_n, jacs_n = cut_errors(model, data, cuts, qn)
        en = np.concatenate(errs_n)
        if en @ en < cost:
            q, e, J, errs, cost = qn, en, np.vstack(jacs_n), errs_n, float(en @ en)
            mu = max(mu / 3.0, 1e-12)
        else:
            mu *= 3.0
            if mu > 1e12:
                break
    return q, float(np.sqrt(cost)), it, errs


def assemble_cuts(model: pin.Model, cuts: list[Cut], q0: np.ndarray, *,
                  tol: float = ASSEMBLY_TOL, max_iter: int = 500, restarts: int = 8,
                  start: str = "neutral pose") -> np.ndarray:
    """Close the declared cuts from q0: Levenberg-Marquardt on the full errors.

    The full rows may be redundant (rank deficient): LM handles that. When it stalls
    (a straight reference pose is a stationary point), it restarts from seeded
    perturbations of q0 (normal, 0.3 rad) and keeps the first assembly found.

    Returns:
        q, shape (nq,), with every full cut error below ``tol``.
    Raises:
        AssemblyError: no convergence; the message lists each cut's remaining error.
    """
    q0 = np.asarray(q0, float)
    q, res, it, errs = _lm(model, cuts, q0.copy(), tol, max_iter)
    rng = np.random.default_rng(0)
    tries = 0
    while res >= tol and tries < restarts:
        tries += 1
        qs = pin.integrate(model, q0, rng.normal(0.0, 0.3, model.nv))
        qt, rt, it_t, errs_t = _lm(model, cuts, qs, tol, max_iter)
        if rt < res:
            q, res, it, errs = qt, rt, it_t, errs_t
    if res >= tol:
        detail = ", ".join(f"{c.name} {np.linalg.norm(ek[:3]):.2e} m / "
                           f"{(np.linalg.norm(ek[3:]) if c.dim == 6 else 0.0):.2e} rad"
                           for c, ek in zip(cuts, errs))
        raise AssemblyError(f"the declared cuts cannot all be closed from the {start} "
                            f"(best least-squares minimum of {1 + restarts} starts; remaining "
                            f"error per cut: {detail})", res, it)
    return q


# -- reduction -------------------------------------------------------------------------------

def _rank(s: np.ndarray, scale: float | None = None) -> int:
    if s.size == 0:
        return 0
    ref = s[0] if scale is None else scale
    return int(np.sum(s > RANK_TOL * max(ref, 1e-300)))


def closure_bases(jacs: list[np.ndarray], probes: list[list[np.ndarray]] | None = None
                  ) -> list[np.ndarray]:
    """Bases E_k (dim_k, r_k) of the independent rows of each cut, in cut order.

    Each cut keeps the directions of its own error that the tree can change: the
    range of de_k/dq at the assembly together with its range at ``probes[k]`` (the
    same Jacobian at nearby, generally non-assembled configurations), so that a
    singular assembly does not hide a row. A cut whose rows repeat earlier cuts'
    rows at the assembly keeps only the new directions.
    """
    scale = max(np.linalg.norm(J, 2) for J in jacs) if jacs else 1.0
    bases, prev = [], np.zeros((0, jacs[0].shape[1])) if jacs else None
    for k, J in enumerate(jacs):
        span = np.hstack([J] + (list(probes[k]) if probes else []))
        U, s, _ = np.linalg.svd(span, full_matrices=False)
        E = U[:, : int(np.sum(s > STRUCTURAL_TOL * max(s[0] if s.size else 0.0, 1e-300)))]
        if prev.shape[0] and E.shape[1]:
            Q, _ = np.linalg.qr(prev.T)
            Rk = E.T @ J
            Rk = Rk - (Rk @ Q) @ Q.T  # rows of this cut not spanned by earlier cuts
            U2, s2, _ = np.linalg.svd(Rk, full_matrices=False)
            keep = s2 > RANK_TOL * scale
            # directions the assembly cannot move but nearby configurations can (a
            # singular assembly) stay: only rows that repeat earlier ones are dropped
            dependent = int(np.sum(np.linalg.svd(E.T @ J, compute_uv=False) > RANK_TOL * scale)
                            - np.sum(keep))
            if dependent > 0:
                E = E @ U2[:, : E.shape[1] - dependent]
        bases.append(E)
        prev = np.vstack([prev, E.T @ J])
    return bases


def _joint_origin_map(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """O, shape (3 * (njoints - 1), nv): world velocities of every joint origin."""
    pin.computeJointJacobians(model, data, q)
    rows = [pin.getJointJacobian(model, data, j, LWA)[:3] for j in range(1, model.njoints)]
    return np.vstack(rows)


def _size(model: pin.Model, data: pin.Data, q: np.ndarray) -> float:
    pin.forwardKinematics(model, data, q)
    P = np.array([data.oMi[j].translation for j in range(model.njoints)])
    return float(max(np.ptp(P, axis=0).max(), 1e-3))


@dataclass
class Reduction:
    """What the loop reduction found and did.

    Attributes:
        model: the (possibly reduced) tree; q: its assembled configuration (nq,);
        closures: the subspace closures;
        ranks: {cut name: independent rows kept}; locked: {joint: value [rad or m]};
        idle_levers: joint-origin motion of each idle direction [m/rad];
        residual: full cut error after assembly [m, rad].
    """

    model: pin.Model
    q: np.ndarray
    closures: list[SubspaceClosure]
    ranks: dict = field(default_factory=dict)
    locked: dict = field(default_factory=dict)
    idle_levers: list = field(default_factory=list)
    residual: float = 0.0
    report: dict = field(default_factory=dict)


def _selection(model: pin.Model, actuated) -> np.ndarray:
    S = np.zeros((len(actuated), model.nv))
    for k, j in enumerate(actuated):
        S[k, model.joints[model.getJointId(j)].idx_v] = 1.0
    return S


def _constraint_rows(jacs, bases) -> np.ndarray:
    return np.vstack([E.T @ J for E, J in zip(bases, jacs)])


# -- model surgery ---------------------------------------------------------------------------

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


def _revolute_axis(jm) -> np.ndarray | None:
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
        axes = [_revolute_axis(model.joints[j]) for j in (j1, j2, j3)]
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


def _spherical_to_universal(model: pin.Model, q: np.ndarray, j: int, axis: np.ndarray):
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


def revolute_cuts(model: pin.Model, cuts: list[Cut], q: np.ndarray) -> dict[str, tuple]:
    """Cuts whose two frames sit on coaxial revolute joints (a revolute joint at the cut).

    Returns:
        {cut name: (joint_a, joint_b, axis in frame A's axes)} for cuts where the
        parent joints of both frames are one-dof revolutes whose axes are one line
        through the cut point: the weld then hides a revolute joint.
    """
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    out = {}
    for c in cuts:
        if c.kind != "frame":
            continue
        fa, fb = model.getFrameId(c.frame_a), model.getFrameId(c.frame_b)
        ja, jb = model.frames[fa].parentJoint, model.frames[fb].parentJoint
        axa, axb = _revolute_axis(model.joints[ja]), _revolute_axis(model.joints[jb])
        if axa is None or axb is None:
            continue
        wa, wb = data.oMi[ja].rotation @ axa, data.oMi[jb].rotation @ axb
        pa, pb, pc = data.oMi[ja].translation, data.oMi[jb].translation, data.oMf[fa].translation
        if abs(abs(wa @ wb) - 1.0) > 1e-8:
            continue
        if np.linalg.norm(np.cross(pb - pa, wa)) > 1e-8 or np.linalg.norm(np.cross(pc - pa, wa)) > 1e-8:
            continue
        out[c.name] = (model.names[ja], model.names[jb], data.oMf[fa].rotation.T @ wa)
    return out


def _bases_with_free_axes(jacs, cuts, free_axes, probes=None) -> list[np.ndarray]:
    """closure_bases with the rotation about each cut's free axis removed first."""
    def project(c, J):
        if c.name not in free_axes:
            return J
        n = np.zeros(6)
        n[3:] = free_axes[c.name]
        return J - np.outer(n, n @ J)
    proj = [project(c, J) for c, J in zip(cuts, jacs)]
    pr = None
    if probes is not None:
        pr = [[project(c, P[k]) for P in probes] for k, c in enumerate(cuts)]
    return closure_bases(proj, pr)


def _probe_jacobians(model, data, cuts, q, n: int = 3) -> list[list[np.ndarray]]:
    """Cut-error Jacobians at n seeded perturbations of q (normal, 0.3 rad)."""
    rng = np.random.default_rng(1)
    return [cut_errors(model, data, cuts, pin.integrate(model, q, rng.normal(0, 0.3, model.nv)))[1]
            for _ in range(n)]


def reduce_mechanism(model: pin.Model, cuts: list[Cut], actuated: tuple[str, ...],
                     q: np.ndarray, *, source: str = "") -> Reduction:
    """Independent closure rows and no idle motion, at an assembled q (see module doc).

    Steps: revolute triples become spherical joints; a weld between two coaxial
    revolutes becomes a revolute cut (both joints locked, the rotation about the axis
    dropped from the rows); then while the actuators leave idle motions, the spherical
    joint that takes most of one becomes a universal joint normal to its spin axis,
    or, without a spherical joint, the most involved passive joint is locked.

    Raises:
        RobotDescriptionError: the actuators leave a motion of the mechanism that is not
        idle (too few actuators), or a cut has no independent row.
    """
    report: dict = {"spherical_joints": [], "revolute_cuts": {}, "universal_joints": [],
                    "free_axes": {}}
    locked: dict[str, float] = {}
    levers: list[float] = []
    model, q, report["spherical_joints"] = merge_spherical_triples(model, q, cuts)
    free_axes = {}
    for cname, (ja, jb, axis) in revolute_cuts(model, cuts, q).items():
        free_axes[cname] = axis
        report["revolute_cuts"][cname] = [ja, jb]
        report["free_axes"][cname] = [float(c) for c in axis]
        ids = [model.getJointId(ja), model.getJointId(jb)]
        for jid in ids:
            locked[model.names[jid]] = float(q[model.joints[jid].idx_q])
        keep = np.ones(model.nq, bool)
        for jid in ids:
            jm = model.joints[jid]
            keep[jm.idx_q: jm.idx_q + jm.nq] = False
        model = pin.buildReducedModel(model, ids, q)
        q = q[keep]
    data = model.createData()
    size = _size(model, data, q)
    for _ in range(model.nv + 1):
        errs, jacs = cut_errors(model, data, cuts, q)
        probes = _probe_jacobians(model, data, cuts, q)
        K = _constraint_rows(jacs, _bases_with_free_axes(jacs, cuts, free_axes, probes))
        B = np.vstack([K, _selection(model, actuated)])
        _, s, Vt = np.linalg.svd(B)
        N = Vt[_rank(s):].T  # uncontrolled directions, shape (nv, k)
        if N.shape[1] == 0:
            break
        # split the uncontrolled motions into idle ones (joint origins still) and others
        O = _joint_origin_map(model, data, q)
        _, so, Vo = np.linalg.svd(O @ N, full_matrices=True)
        so_full = np.zeros(N.shape[1])
        so_full[: so.size] = so
        order = np.argsort(so_full)
        idle_mask = so_full[order] < IDLE_LEVER * size
        moving = int(np.sum(~idle_mask))
        if moving:
            mobility = model.nv - K.shape[0]
            raise RobotDescriptionError(source, [
                f"the {len(actuated)} actuators {list(actuated)} leave {moving} motion(s) of "
                f"the mechanism uncontrolled (mobility {mobility}, of which "
                f"{N.shape[1] - moving} idle spin(s)): name more actuated joints"])
        levers.append(float(so_full[order[0]]))
        idle = N @ Vo.T[:, order[0]]  # the stillest idle direction
        weights = []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            w = float(np.linalg.norm(idle[jm.idx_v: jm.idx_v + jm.nv]))
            if model.names[j] not in actuated:
                weights.append((w, jm.nv == 3 and jm.nq == 4, j))
        spheres = [(w, j) for w, sph, j in weights if sph and w > 1e-6]
        if spheres:
            w, j = max(spheres)
            jm = model.joints[j]
            name = model.names[j]
            model, q = _spherical_to_universal(model, q, j, idle[jm.idx_v: jm.idx_v + 3])
            report["universal_joints"].append(name)
        else:
            ones = [(w, j) for w, sph, j in weights if model.joints[j].nv == 1 and w > 1e-6]
            if not ones:
                raise RobotDescriptionError(source, ["an idle motion involves no passive joint "
                                                     "that could be locked"])
            w, j = max(ones)
            jm = model.joints[j]
            locked[model.names[j]] = float(q[jm.idx_q])
            model = pin.buildReducedModel(model, [j], q)
            q = np.delete(q, np.arange(jm.idx_q, jm.idx_q + jm.nq))
        data = model.createData()
    else:  # pragma: no cover - each pass removes one idle direction
        raise RobotDescriptionError(source, ["the idle-motion reduction did not terminate"])
    errs, jacs = cut_errors(model, data, cuts, q)
    bases = _bases_with_free_axes(jacs, cuts, free_axes, _probe_jacobians(model, data, cuts, q))
    closures, ranks = [], {}
    for c, E, full in zip(cuts, bases, _full_closures(model, cuts)):
        if E.shape[1] == 0:
            raise RobotDescriptionError(source, [f"loop '{c.name}' constrains nothing: its "
                                                 "frames cannot move relative to each other"])
        ranks[c.name] = int(E.shape[1])
        axis = free_axes.get(c.name)
        closures.append(SubspaceClosure(c.name, "subspace", c.frame_a, c.frame_b,
                                        full.frame_a_id, full.frame_b_id, full.joint_a,
                                        full.joint_b, basis=E, parent_kind=c.kind,
                                        free_axis=None if axis is None else np.asarray(axis, float)))
    residual = float(np.linalg.norm(np.concatenate(errs)))
    return Reduction(model, q, closures, ranks, locked, levers, residual, report)


# -- joint substitutions of the Gepetto format ----------------------------------------------

def substitute_joints(model: pin.Model, substitutions: dict[str, str]) -> pin.Model:
    """A copy of the tree with joints replaced (Gepetto's joint_name / joint_type).

    SPHERICAL: a spherical joint (quaternion, 3 dofs) at the joint's placement;
    CARDAN: a universal joint, RX then RY (named ``<joint>_X``, ``<joint>_Y``); the
    bodies and frames of the joint move to ``<joint>_Y``; FIXED: the joint is locked
    at its neutral value. Bodies, inertias and frames are kept by name.
    """
    if not substitutions:
        return model
    new = pin.Model()
    new.name = model.name
    new.gravity = model.gravity
    new.inertias[0] = model.inertias[0]  # bodies fixed to the world
    names = {0: 0}
    for j in range(1, model.njoints):
        name, parent = model.names[j], names[model.parents[j]]
        place, jm = model.jointPlacements[j], model.joints[j]
        kind = substitutions.get(name)
        if kind == "SPHERICAL":
            jid = new.addJoint(parent, pin.JointModelSpherical(), place, name)
        elif kind == "CARDAN":
            jx = new.addJoint(parent, pin.JointModelRX(), place, name + "_X")
            jid = new.addJoint(jx, pin.JointModelRY(), pin.SE3.Identity(), name + "_Y")
        else:
            jid = new.addJoint(parent, jm, place, name)
        new.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
        names[j] = jid
    for f in list(model.frames)[1:]:
        parent = names[f.parentJoint]
        pf = new.getFrameId(model.frames[f.parentFrame].name)
        new.addFrame(pin.Frame(f.name, parent, pf if pf < new.nframes else 0, f.placement,
                               f.type, f.inertia), False)
    fixed = [new.getJointId(n) for n, k in substitutions.items() if k == "FIXED"]
    if fixed:
        new = pin.buildReducedModel(new, fixed, pin.neutral(new))
    return new


# -- validation of a Gepetto robot.yaml -------------------------------------------------------

def _list_of(value, kind, n=None):
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, kind) for v in value):
        return None
    if n is not None and len(value) != n:
        return None
    return list(value)


def parse_gepetto_spec(spec: dict, model: pin.Model, source: str) -> tuple[dict, list[str]]:
    """Validate a Gepetto robot.yaml against its tree; every problem is listed.

    Returns:
        (parts, problems) with parts: cuts (list of Cut), actuated (tuple),
        substitutions ({joint: type}).
    """
    problems: list[str] = []
    valid_keys = _GEPETTO_KEYS + _OUR_KEYS
    unknown = sorted(set(spec) - set(valid_keys))
    if unknown:
        problems.append(f"unknown keys {unknown}; valid keys of a Gepetto robot.yaml: "
                        f"{', '.join(valid_keys)}")
    frames = [f.name for f in model.frames]
    joints = list(model.names[1:])
    loops = spec.get("closed_loop")
    pairs = []
    if not isinstance(loops, list) or not all(
            isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(x, str) for x in p)
            for p in loops):
        problems.append("'closed_loop' must be a list of [frame_a, frame_b] name pairs")
    else:
        pairs = [tuple(p) for p in loops]
    types = spec.get("type", ["6d"] * len(pairs))
    if not isinstance(types, list) or len(types) != len(pairs):
        problems.append(f"'type' must be a list with one entry per closed_loop pair "
                        f"({len(pairs)}), got {types!r}")
        types = ["6d"] * len(pairs)
    cuts = []
    for k, ((fa, fb), t) in enumerate(zip(pairs, types)):
        where = f"closed_loop[{k}] ({fa}, {fb})"
        ok = True
        if t not in GEPETTO_TYPES:
            problems.append(f"{where}: unknown closure type {t!r}; valid types: "
                            f"{', '.join(GEPETTO_TYPES)}")
            ok = False
        for f in (fa, fb):
            if f not in frames:
                problems.append(f"{where}: unknown frame '{f}'; frames: {choices_text(frames)}")
                ok = False
        if ok:
            ja = model.frames[model.getFrameId(fa)].parentJoint
            jb = model.frames[model.getFrameId(fb)].parentJoint
            if ja == jb:
                problems.append(f"{where}: both frames are on the same body (joint "
                                f"'{model.names[ja]}'): a loop must join two bodies")
                ok = False
        if ok:
            cuts.append(Cut(f"loop{k + 1}", fa, fb, GEPETTO_TYPES[t]))
    act = _list_of(spec.get("name_mot"), str)
    if not act:
        problems.append("'name_mot' must be a non-empty list of actuated joint names")
        act = []
    for j in act:
        if j not in joints:
            problems.append(f"name_mot: unknown joint '{j}'; joints: {choices_text(joints)}")
        elif model.joints[model.getJointId(j)].nv != 1:
            problems.append(f"name_mot: joint '{j}' has {model.joints[model.getJointId(j)].nv} "
                            "dofs; actuated joints must have one")
    if len(set(act)) != len(act):
        problems.append("name_mot names a joint twice")
    subs = {}
    jn, jt = spec.get("joint_name"), spec.get("joint_type")
    if jn is not None or jt is not None:
        jn_l, jt_l = _list_of(jn or [], str), _list_of(jt or [], str)
        if jn_l is None or jt_l is None or len(jn_l) != len(jt_l):
            problems.append("'joint_name' and 'joint_type' must be lists of the same length")
        else:
            for j, t in zip(jn_l, jt_l):
                if j not in joints:
                    problems.append(f"joint_name: unknown joint '{j}'; joints: {choices_text(joints)}")
                elif t not in JOINT_SUBSTITUTIONS:
                    problems.append(f"joint_type of '{j}': unknown type {t!r}; valid types: "
                                    f"{', '.join(JOINT_SUBSTITUTIONS)}")
                elif j in act:
                    problems.append(f"joint '{j}' is actuated and cannot be substituted")
                else:
                    subs[j] = t
    return {"cuts": cuts, "actuated": tuple(act), "substitutions": subs}, problems


# -- task coordinates -------------------------------------------------------------------------

def _end_frames(model: pin.Model, q: np.ndarray) -> list[int]:
    """Candidate end-effector frames, best first: one BODY frame per massive body.

    Order: bodies whose centre of mass is farthest from the root joint's origin
    first (feet, effectors), then the heaviest. The frame is the body of the joint's
    URDF child link when it can be told (its parent frame is the joint's own frame
    or a fixed joint), else the first BODY frame on the joint.
    """
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    origin = data.oMi[1].translation if model.njoints > 1 else np.zeros(3)
    dist = {j: float(np.linalg.norm(data.oMi[j].act(model.inertias[j].lever) - origin))
            for j in range(1, model.njoints)}
    joints = [j for j in range(1, model.njoints) if model.inertias[j].mass > 0]
    joints.sort(key=lambda j: (-round(dist[j], 6), -model.inertias[j].mass, j))
    out = []
    for j in joints:
        bodies = [i for i, f in enumerate(model.frames)
                  if f.parentJoint == j and f.type == pin.FrameType.BODY]
        own = [i for i in bodies
               if model.frames[model.frames[i].parentFrame].name == model.names[j]
               or model.frames[model.frames[i].parentFrame].type == pin.FrameType.FIXED_JOINT]
        out += (own or bodies)[:1]
    return out


def _reference_rows(fb, fid: int) -> np.ndarray:
    """The task Jacobian rows of frame fid at the assembly, where its reference is its own
    orientation R: (linear velocity, R^T angular velocity), shape (6, nv)."""
    J = fb.col("J", fid)[0].copy()
    J[3:] = fb.col("R", fid)[0].T @ J[3:]
    return J


def choose_task(model: pin.Model, closures: list[SubspaceClosure], q: np.ndarray,
                mobility: int) -> TaskMap:
    """The default task: a body's frame and ``mobility`` of its coordinates.

    Bodies are tried in the order of :func:`_end_frames` (farthest from the root:
    a foot, an effector); for each, every subset of ``mobility`` of the six coordinates is
    scored by the inverse condition number of [K; J_task]; the first body with a
    full-rank subset wins, and among its subsets within a factor 0.3 of the best
    score the one with the fewest rotations is taken. When no single body will do
    (mobility above 6, or two legs), rows are added greedily from several bodies in
    the same order (translations first) and a :class:`MultiFrameTask` is returned.
    Raises:
        RobotDescriptionError: no single body frame can describe the motion.
    """
    from ..model.frames import FrameSampler
    data = model.createData()
    cons = SubspaceConstraints(closures)
    leaves = _end_frames(model, q)
    if not leaves:
        raise RobotDescriptionError(model.name, ["the model has no massive body to take task "
                                                 "coordinates from"])
    sampler = FrameSampler(cons.frame_ids + leaves, rotations=True, angular_velocity=False)
    fb = sampler.sample_positions(model, data, q[None])
    K = cons.jacobian_batch(fb)[0]
    if mobility <= 6:
        for fid in leaves:
            Jf = _reference_rows(fb, fid)
            scored = []
            for rows in itertools.combinations(range(6), mobility):
                A = np.vstack([K, Jf[list(rows)]])
                s = np.linalg.svd(A, compute_uv=False)
                scored.append((s[-1] / s[0] if s[0] > 0 else 0.0, rows))
            best = max(sc for sc, _ in scored)
            if best < 1e-6:
                continue
            good = [(sum(r >= 3 for r in rows), -sc, rows) for sc, rows in scored
                    if sc >= 0.3 * best]
            rows = min(good)[2]
            # rotation coordinates measured from the orientation at assembly (start at 0)
            return TaskMap(model.frames[fid].name, fid, [TASK_COORDINATES[r] for r in rows],
                           fb.col("R", fid)[0].copy())
    # several frames (e.g. two legs): add rows greedily, translations first, while they
    # raise the rank of [K; rows]
    chosen, parts, A = 0, [], K
    scale = max(np.linalg.norm(K, 2), 1.0)
    for fid in leaves:
        Jf = _reference_rows(fb, fid)
        coords = []
        for r in range(6):
            if chosen == mobility:
                break
            trial = np.vstack([A, Jf[r]])
            s = np.linalg.svd(trial, compute_uv=False)
            if s[min(trial.shape) - 1] > 1e-6 * scale:
                A, chosen = trial, chosen + 1
                coords.append(TASK_COORDINATES[r])
        if coords:
            parts.append((model.frames[fid].name, fid, coords))
        if chosen == mobility:
            refs = [fb.col("R", f)[0].copy() for _, f, _ in parts]
            return MultiFrameTask(parts, refs) if len(parts) > 1 else TaskMap(*parts[0], refs[0])
    raise RobotDescriptionError(model.name, [
        f"no set of body frames describes the mechanism's motion (mobility {mobility}); add "
        "end_effector: {frame: NAME, coordinates: [...]} to robot.yaml"])


def parse_end_effector(ee, model: pin.Model, problems: list[str]) -> TaskMap | None:
    """A TaskMap from an ``end_effector`` entry, appending problems found."""
    frames = [f.name for f in model.frames]
    if not isinstance(ee, dict) or not isinstance(ee.get("frame"), str):
        problems.append("'end_effector' must be {frame: NAME, coordinates: [x, y, ...]}")
        return None
    if ee["frame"] not in frames:
        problems.append(f"end_effector: unknown frame {ee['frame']!r}; frames: {choices_text(frames)}")
        return None
    coords = _list_of(ee.get("coordinates"), str)
    if not coords:
        problems.append(f"end_effector.coordinates must be a non-empty list of "
                        f"{', '.join(TASK_COORDINATES)}")
        return None
    bad = [c for c in coords if c not in TASK_COORDINATES]
    if bad:
        problems.append(f"end_effector.coordinates: unknown coordinate(s) {bad}; the frame "
                        f"has: {', '.join(TASK_COORDINATES)}")
        return None
    if len(set(coords)) != len(coords):
        problems.append("end_effector.coordinates names a coordinate twice")
        return None
    return TaskMap(ee["frame"], model.getFrameId(ee["frame"]), coords)


# -- visuals ----------------------------------------------------------------------------------

def load_visuals(model: pin.Model, urdf: Path, package_dirs) -> object | None:
    """The URDF's visual GeometryModel, or None with a ModelWarning (missing meshes...)."""
    err = io.StringIO()
    try:
        with redirect_stderr(err):
            return pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL,
                                         package_dirs=[str(d) for d in package_dirs])
    except (ValueError, RuntimeError, OSError) as exc:
        warnings.warn(f"{urdf}: visuals not loaded ({exc}); the robot has no visual model, "
                      "its dynamics are unaffected", ModelWarning, stacklevel=3)
        return None


# -- the loader -------------------------------------------------------------------------------

def load_gepetto(folder: str | Path, spec: dict | None = None) -> ParallelRobot:
    """Load a Gepetto Extended-URDF robot folder (robot.urdf + robot.yaml).

    Steps: validate the YAML against the tree (every problem at once), substitute
    joints, assemble the cuts from the neutral pose, reduce the closures and lock
    idle joints (module docstring), choose the task, then the generic mobility
    check. Missing meshes give a :class:`ModelWarning` and no visual model.

    Args:
        folder: the robot folder; spec: its parsed robot.yaml (read when None).
    Raises:
        RobotDescriptionError: every problem of the description.
        AssemblyError: the cuts cannot be closed from the neutral pose.
    """
    from .native import build_tree_model, read_yaml
    folder = Path(folder)
    spec = read_yaml(folder / "robot.yaml") if spec is None else spec
    urdf = folder / "robot.urdf"
    if not urdf.is_file():
        raise RobotDescriptionError(str(folder), [f"URDF file 'robot.urdf' not found in {folder}"])
    model = build_tree_model(urdf)
    parts, problems = parse_gepetto_spec(spec, model, str(folder))
    g = spec.get("gravity", [0.0, 0.0, -9.81])
    try:
        gravity = np.asarray(g, float).reshape(3)
    except (TypeError, ValueError):
        problems.append(f"'gravity' must be 3 numbers [m/s^2], got {g!r}")
        gravity = np.array([0.0, 0.0, -9.81])
    if problems:
        raise RobotDescriptionError(str(folder), problems)
    model = substitute_joints(model, parts["substitutions"])
    model.gravity = pin.Motion(gravity, np.zeros(3))
    q0 = assemble_cuts(model, parts["cuts"], pin.neutral(model))
    red = reduce_mechanism(model, parts["cuts"], parts["actuated"], q0, source=str(folder))
    changes = [f"locked {list(red.locked)}"] if red.locked else []
    if red.report["universal_joints"]:
        changes.append(f"spherical joint(s) {red.report['universal_joints']} made universal")
    if changes:
        warnings.warn(f"{folder.name}: {'; '.join(changes)} (idle motions no actuator "
                      "controls and that move no joint origin)", ModelWarning, stacklevel=2)
    model, q = red.model, red.q
    model.gravity = pin.Motion(gravity, np.zeros(3))
    visual = load_visuals(model, urdf, [folder])
    mobility = model.nv - sum(red.ranks.values())
    task_problems: list[str] = []
    if "end_effector" in spec:
        task = parse_end_effector(spec["end_effector"], model, task_problems)
        if task_problems:
            raise RobotDescriptionError(str(folder), task_problems)
    else:
        task = choose_task(model, red.closures, q, mobility)
    actuated = parts["actuated"]
    robot = ParallelRobot(
        name=str(spec.get("name", folder.name)), model=model,
        loops=SubspaceConstraints(red.closures, getattr(task, "frame_ids", [task.frame_id])[1:]),
        actuation_sets={"name_mot": actuated},
        passive_joints=tuple(j for j in model.names[1:] if j not in actuated),
        task=task, working_modes={"neutral": WorkingMode("neutral", q, None)},
        folder=folder, visual_model=visual,
        meta={"description": spec.get("description", f"Gepetto Extended-URDF robot {folder.name}"),
              "source": spec.get("source", "Gepetto example-parallel-robots"),
              "license": spec.get("license", ""),
              "format": "gepetto"},
    )
    return finish_reduced_robot(robot, red, parts["cuts"], folder)


def finish_reduced_robot(robot: ParallelRobot, red: Reduction, cuts: list[Cut],
                         source: str | Path) -> ParallelRobot:
    """The last step of every importer that goes through :func:`reduce_mechanism`
    (Gepetto, MJCF, SDF): record what the reduction did in ``robot.meta['reduction']``
    and run the generic mobility check.

    Args:
        robot: the robot built on ``red.model``; red: the reduction;
        cuts: the declared cuts; source: the file or folder, for the error.
    Raises:
        RobotDescriptionError: every mobility or actuation problem found.
    """
    from .native import check_mobility
    robot.meta["reduction"] = {
        "rows_kept": red.ranks, "locked_joints": red.locked,
        "idle_levers_m_per_rad": red.idle_levers,
        "spherical_joints": red.report["spherical_joints"],
        "universal_joints": red.report["universal_joints"],
        "revolute_cuts": red.report["revolute_cuts"],
        "free_axes": red.report["free_axes"],
        "assembly_residual": red.residual,
        "cuts": [(c.name, c.frame_a, c.frame_b, c.kind) for c in cuts]}
    problems = check_mobility(robot)
    if problems:
        raise RobotDescriptionError(str(source), problems)
    return robot


def cut_residual(robot: ParallelRobot, q: np.ndarray) -> float:
    """Norm of the full declared cut errors (all 3 or 6 rows of each) at q [m, rad].

    The reduced closures keep only independent rows; this checks the others too
    (except the rotation about the axis of a revolute cut, which is free).
    """
    red = robot.meta["reduction"]
    cuts = [Cut(*c) for c in red["cuts"]]
    errs, _ = cut_errors(robot.model, robot.model.createData(), cuts, q, jacobian=False)
    for c, e in zip(cuts, errs):
        axis = red.get("free_axes", {}).get(c.name)
        if axis is not None:  # a revolute cut turns freely about its axis
            e[3:] -= np.asarray(axis) * (np.asarray(axis) @ e[3:])
    return float(np.linalg.norm(np.concatenate(errs)))


__all__ = ["Cut", "GEPETTO_TYPES", "JOINT_SUBSTITUTIONS", "ModelWarning", "MultiFrameTask",
           "Reduction",
           "SubspaceClosure", "SubspaceConstraints", "assemble_cuts", "choose_task",
           "closure_bases", "cut_errors", "cut_residual", "finish_reduced_robot", "load_gepetto",
           "load_visuals",
           "parse_end_effector", "parse_gepetto_spec", "reduce_mechanism", "substitute_joints"]
