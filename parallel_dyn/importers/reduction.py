"""The reduction every imported model goes through, and the robot it builds.

Importers (:mod:`~parallel_dyn.importers.gepetto`, :mod:`~parallel_dyn.importers.mjcf`,
:mod:`~parallel_dyn.importers.sdf`) are readers: each turns its format into an open
tree, a list of declared cuts (:class:`~parallel_dyn.importers.cuts.Cut`), actuation
sets and a starting guess, an :class:`ImportedModel`; :func:`build_reduced_robot`
does the rest, the same for all: assemble the cuts, reduce (below), choose the task,
build the :class:`ParallelRobot`, record the reduction and run the mobility check.

Why a reduction. A declared cut is a 3D point or 6D weld constraint, but in the
mechanism some of its rows are redundant (a 6D weld on a planar loop has three
rows that hold identically) and the tree may have motions no actuator controls
and nothing resists (the spin of a rod with spherical joints at both ends, or
two coaxial revolute joints around a cut). Neither is physical freedom that
matters, and both make the constraint or actuation matrices singular. The loader
therefore, at the assembled configuration:

1. keeps, for each cut, only the independent rows: a ``SubspaceClosure``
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
"""
from __future__ import annotations

import dataclasses

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pinocchio as pin

from ..errors import RobotDescriptionError
from ..model.closures import SubspaceClosure, SubspaceConstraints
from ..model.robot import ParallelRobot, WorkingMode
from ..tolerances import COAXIAL_TOL, STRUCTURAL_TOL, numerical_rank
from .cuts import Cut, full_closures, assemble_cuts, cut_errors
from .default_task import choose_task_explained, parse_end_effector
from .native import assemble_working_modes
from .surgery import revolute_axis, merge_spherical_triples, spherical_to_universal

# numerical_rank (RANK_TOL): the rank decisions at one configuration;
# STRUCTURAL_TOL: for a cut's structural rows (range over probe configurations):
# directions the tree changes only through modelling noise (axes parallel to ~1e-8 rad
# in a rounded file) count as structurally zero [-] (both in parallel_dyn.tolerances).
#: An uncontrolled motion is idle when no joint origin moves by more than this
#: fraction of the mechanism's size per radian of the motion [-].
IDLE_LEVER = 1e-2
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class ModelWarning(UserWarning):
    """A third-party model was loaded with a simplification (e.g. without visuals)."""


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
        E = U[:, : numerical_rank(s, tol=STRUCTURAL_TOL)]
        if prev.shape[0] and E.shape[1]:
            Q, _ = np.linalg.qr(prev.T)
            Rk = E.T @ J
            Rk = Rk - (Rk @ Q) @ Q.T  # rows of this cut not spanned by earlier cuts
            U2, s2, _ = np.linalg.svd(Rk, full_matrices=False)
            # directions the assembly cannot move but nearby configurations can (a
            # singular assembly) stay: only rows that repeat earlier ones are dropped
            dependent = numerical_rank(np.linalg.svd(E.T @ J, compute_uv=False), scale) - \
                numerical_rank(s2, scale)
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
        axa, axb = revolute_axis(model.joints[ja]), revolute_axis(model.joints[jb])
        if axa is None or axb is None:
            continue
        wa, wb = data.oMi[ja].rotation @ axa, data.oMi[jb].rotation @ axb
        pa, pb, pc = data.oMi[ja].translation, data.oMi[jb].translation, data.oMf[fa].translation
        if abs(abs(wa @ wb) - 1.0) > COAXIAL_TOL:
            continue
        if (np.linalg.norm(np.cross(pb - pa, wa)) > COAXIAL_TOL
                or np.linalg.norm(np.cross(pc - pa, wa)) > COAXIAL_TOL):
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
        N = Vt[numerical_rank(s):].T  # uncontrolled directions, shape (nv, k)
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
            model, q = spherical_to_universal(model, q, j, idle[jm.idx_v: jm.idx_v + 3])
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
    for c, E, full in zip(cuts, bases, full_closures(model, cuts)):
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
    reduction = {
        "rows_kept": red.ranks, "locked_joints": red.locked,
        "idle_levers_m_per_rad": red.idle_levers,
        "spherical_joints": red.report["spherical_joints"],
        "universal_joints": red.report["universal_joints"],
        "revolute_cuts": red.report["revolute_cuts"],
        "free_axes": red.report["free_axes"],
        "assembly_residual": red.residual,
        "cuts": [(c.name, c.frame_a, c.frame_b, c.kind) for c in cuts]}
    robot = dataclasses.replace(robot, meta={**robot.meta, "reduction": reduction})
    robot, problems = assemble_working_modes(robot)
    if problems:
        raise RobotDescriptionError(str(source), problems)
    return robot




# -- the shared tail of every importer --------------------------------------------------------

#: Why the default simplification warning is raised (the reduction's idle motions).
IDLE_NOTE = "idle motions no actuator controls and that move no joint origin"


@dataclass(kw_only=True)
class ImportedModel:
    """What a reader gives the reduction: an open tree with its declared cuts.

    Attributes:
        model: the open tree (joints, bodies, the cut frames added);
        cuts: the declared cuts; q0: starting guess of the assembly, shape (nq,);
        start: what q0 is, for the assembly error ("neutral pose", "keyframe", ...);
        actuation_sets: {set name: actuated joints}, the first drives the reduction;
        gravity: [m/s^2], shape (3,); source: the file or folder, for errors.
    """

    model: pin.Model
    cuts: list[Cut]
    q0: np.ndarray
    start: str
    actuation_sets: dict[str, tuple[str, ...]]
    gravity: np.ndarray
    source: str


def build_reduced_robot(imported: ImportedModel, *, name: str, mode: str,
                        folder: Path | None, meta: dict, end_effector: dict | None = None,
                        visuals: Callable[[pin.Model], object] | None = None,
                        idle_note: str | None = IDLE_NOTE) -> ParallelRobot:
    """Assemble, reduce, choose the task and build the robot: every importer's tail.

    Steps: close the cuts from ``imported.q0`` (:func:`assemble_cuts`), reduce the
    closures and remove idle motions (:func:`reduce_mechanism`, driven by the first
    actuation set), warn about what was simplified (a :class:`ModelWarning`), load the
    visuals on the reduced tree, take the task from ``end_effector`` or choose it
    (:func:`choose_task`), build the :class:`ParallelRobot` with one working mode at
    the assembled configuration, then :func:`finish_reduced_robot`.

    Args:
        imported: the reader's output; name: the robot's name; mode: the name of its
            working mode; folder: where it was loaded from; meta: description,
            source, license, format...; end_effector: a robot.yaml ``end_effector``
            entry ({frame, coordinates}), None to choose the task;
        visuals: reduced model -> visual GeometryModel (or None);
        idle_note: the reason given in the simplification warning; None: no warning.
    Raises:
        AssemblyError: the cuts cannot be closed from q0.
        RobotDescriptionError: too few actuators, a bad end_effector, a mobility problem.
    """
    model, cuts, source = imported.model, imported.cuts, imported.source
    gravity = pin.Motion(np.asarray(imported.gravity, float), np.zeros(3))
    model.gravity = gravity
    sets = {k: tuple(v) for k, v in imported.actuation_sets.items()}
    q = assemble_cuts(model, cuts, imported.q0, start=imported.start)
    red = reduce_mechanism(model, cuts, next(iter(sets.values())), q, source=source)
    changes = [f"locked {list(red.locked)}"] if red.locked else []
    if red.report["universal_joints"]:
        changes.append(f"spherical joint(s) {red.report['universal_joints']} made universal")
    if changes and idle_note is not None:
        warnings.warn(f"{Path(source).name}: {'; '.join(changes)} ({idle_note})",
                      ModelWarning, stacklevel=3)
    model, q = red.model, red.q
    model.gravity = gravity
    visual = visuals(model) if visuals is not None else None
    if end_effector is not None:
        problems: list[str] = []
        task = parse_end_effector(end_effector, model, problems)
        if problems:
            raise RobotDescriptionError(source, problems)
        how = "declared"
    else:
        task, how = choose_task_explained(model, red.closures, q,
                                          model.nv - sum(red.ranks.values()))
    meta = {**meta, "task_choice": how}
    actuated = {j for v in sets.values() for j in v}
    robot = ParallelRobot(
        name=name, model=model,
        loops=SubspaceConstraints(red.closures, getattr(task, "frame_ids", [task.frame_id])[1:]),
        actuation_sets=sets,
        passive_joints=tuple(j for j in model.names[1:] if j not in actuated),
        task=task, working_modes={mode: WorkingMode(mode, q, None)},
        folder=folder, visual_model=visual, meta=meta)
    return finish_reduced_robot(robot, red, cuts, source)
