"""The default task of an imported model, and an ``end_effector`` entry read beside it.

Imported formats (Gepetto, MJCF, SDF) name no end effector. Unless robot.yaml gives
``end_effector``, :func:`choose_task` takes the massive body farthest from the root
joint (a foot, an effector) with as many of its coordinates as the mobility, chosen
for the best conditioned ``[K; J_task]`` (translations preferred when about as good);
when no single body will do (two legs), rows are added greedily from several bodies.
See docs/robot-library.md.
"""
from __future__ import annotations


import numpy as np
import pinocchio as pin

from ..errors import RobotDescriptionError, choices_text
from ..model.closures import SubspaceClosure, SubspaceConstraints
from ..model.frames import FrameSampler
from ..model.tasks import TASK_COORDINATES, MultiFrameTask, TaskMap, reference_rotation
from .leg_tasks import best_rows, leg_task_parts


def _list_of(value, kind):
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, kind) for v in value):
        return None
    return list(value)


def _end_frames(model: pin.Model, q: np.ndarray, *, origin: np.ndarray | None = None,
                among=None) -> list[int]:
    """Candidate end-effector frames, best first: one BODY frame per massive body.

    Order: bodies whose centre of mass is farthest from ``origin`` (default: the root
    joint's origin) first (feet, effectors), then the heaviest. The frame is the body of
    the joint's URDF child link when it can be told (its parent frame is the joint's own
    frame or a fixed joint), else the first BODY frame on the joint. ``among``: only
    the bodies of these joints (default: all).
    """
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    if origin is None:
        origin = data.oMi[1].translation if model.njoints > 1 else np.zeros(3)
    dist = {j: float(np.linalg.norm(data.oMi[j].act(model.inertias[j].lever) - origin))
            for j in range(1, model.njoints)}
    pool = range(1, model.njoints) if among is None else sorted(among)
    joints = [j for j in pool if model.inertias[j].mass > 0]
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
    """The default task (see :func:`choose_task_explained`, which also says how)."""
    return choose_task_explained(model, closures, q, mobility)[0]


def choose_task_explained(model: pin.Model, closures: list[SubspaceClosure], q: np.ndarray,
                          mobility: int) -> tuple[TaskMap, str]:
    """The default task and how it was chosen ('legs', 'one body' or 'several bodies').

    A mechanism made of several legs (:mod:`parallel_dyn.importers.leg_tasks`) gets one
    part per leg: its foot with the coordinates the leg's actuators control. Otherwise,
    a body's frame and ``mobility`` of its coordinates:
    bodies are tried in the order of :func:`_end_frames` (farthest from the root:
    a foot, an effector); for each, every subset of ``mobility`` of the six coordinates is
    scored by the inverse condition number of [K; J_task]; the first body with a
    full-rank subset wins, and among its subsets within a factor 0.3 of the best
    score the one with the fewest rotations is taken. When no single body will do
    (mobility above 6, or two legs), rows are added greedily from several bodies in
    the same order (translations first) and a :class:`MultiFrameTask` is returned.
    Raises:
        RobotDescriptionError: no single body frame can describe the motion.
    """
    data = model.createData()
    cons = SubspaceConstraints(closures)
    leaves = _end_frames(model, q)
    if not leaves:
        raise RobotDescriptionError(model.name, ["the model has no massive body to take task "
                                                 "coordinates from"])
    sampler = FrameSampler(cons.frame_ids + leaves, rotations=True, angular_velocity=False)
    fb = sampler.sample_positions(model, data, q[None])

    def _batch(fid):  # a leg's candidate frames are among the leaves, or read on demand
        if fid in sampler.ids:
            return fb
        return FrameSampler([fid], rotations=True, angular_velocity=False).sample_positions(
            model, data, q[None])
    K = cons.jacobian_batch(fb)[0]
    parts = leg_task_parts(model, closures, K, q, mobility, end_frames=_end_frames,
                           rows_of=lambda f: _reference_rows(_batch(f), f))
    if parts is not None:
        refs = [_batch(f).col("R", f)[0].copy() for _, f, _ in parts]
        return MultiFrameTask(parts, refs), "legs"
    if mobility <= 6:
        for fid in leaves:
            rows = best_rows(K, _reference_rows(fb, fid), mobility, tie_digits=None)
            if rows is None:
                continue
            # rotation coordinates measured from the orientation at assembly (start at 0)
            return TaskMap(model.frames[fid].name, fid, [TASK_COORDINATES[r] for r in rows],
                           fb.col("R", fid)[0].copy()), "one body"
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
            return (MultiFrameTask(parts, refs) if len(parts) > 1 else TaskMap(*parts[0], refs[0]),
                    "several bodies")
    raise RobotDescriptionError(model.name, [
        f"no set of body frames describes the mechanism's motion (mobility {mobility}); add "
        "end_effector: {frame: NAME, coordinates: [...]} to robot.yaml"])


def parse_end_effector(ee, model: pin.Model, problems: list[str]) -> TaskMap | None:
    """A TaskMap from an ``end_effector`` entry, appending problems found.

    The entry is ``{frame: NAME, coordinates: [...], reference: [roll, pitch, yaw]}``
    (reference optional [rad]), or a list of them, one per frame (several legs: a
    :class:`MultiFrameTask`, coordinates named ``<frame>.<c>``).
    """
    if isinstance(ee, list) and ee:
        parts = [_end_effector_part(e, model, problems, f"end_effector[{k}]")
                 for k, e in enumerate(ee)]
        if any(p is None for p in parts):
            return None
        names = [p[0] for p in parts]
        if len(set(names)) != len(names):
            problems.append("end_effector names a frame twice")
            return None
        if len(parts) == 1:
            return TaskMap(*parts[0])
        return MultiFrameTask([p[:3] for p in parts], [p[3] for p in parts])
    part = _end_effector_part(ee, model, problems, "end_effector")
    return None if part is None else TaskMap(*part)


def _end_effector_part(ee, model: pin.Model, problems: list[str], where: str):
    """(frame, frame id, coordinates, reference or None) of one end_effector entry."""
    frames = [f.name for f in model.frames]
    if not isinstance(ee, dict) or not isinstance(ee.get("frame"), str):
        problems.append(f"'{where}' must be {{frame: NAME, coordinates: [x, y, ...]}} (or "
                        "'end_effector' a list of them, one per frame)")
        return None
    if ee["frame"] not in frames:
        problems.append(f"{where}: unknown frame {ee['frame']!r}; frames: {choices_text(frames)}")
        return None
    coords = _list_of(ee.get("coordinates"), str)
    if not coords:
        problems.append(f"{where}.coordinates must be a non-empty list of "
                        f"{', '.join(TASK_COORDINATES)}")
        return None
    bad = [c for c in coords if c not in TASK_COORDINATES]
    if bad:
        problems.append(f"{where}.coordinates: unknown coordinate(s) {bad}; the frame "
                        f"has: {', '.join(TASK_COORDINATES)}")
        return None
    if len(set(coords)) != len(coords):
        problems.append(f"{where}.coordinates names a coordinate twice")
        return None
    ref = ee.get("reference")
    if ref is not None:
        try:
            rpy = np.asarray(ref, dtype=float)
        except (TypeError, ValueError):
            rpy = None
        if rpy is None or rpy.shape != (3,) or not np.all(np.isfinite(rpy)):
            problems.append(f"{where}.reference must be 3 numbers, the roll, pitch and yaw "
                            f"[rad] rotation coordinates are measured from; got {ref!r}")
            return None
        ref = reference_rotation(rpy)
    return ee["frame"], model.getFrameId(ee["frame"]), coords, ref
