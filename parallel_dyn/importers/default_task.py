"""The default task of an imported model, and an ``end_effector`` entry read beside it.

Imported formats (Gepetto, MJCF, SDF) name no end effector. Unless robot.yaml gives
``end_effector``, :func:`choose_task` takes the massive body farthest from the root
joint (a foot, an effector) with as many of its coordinates as the mobility, chosen
for the best conditioned ``[K; J_task]`` (translations preferred when about as good);
when no single body will do (two legs), rows are added greedily from several bodies.
See docs/robot-library.md.
"""
from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin

from ..errors import RobotDescriptionError, choices_text
from ..model.closures import SubspaceClosure, SubspaceConstraints
from ..model.frames import FrameSampler
from ..model.tasks import TASK_COORDINATES, MultiFrameTask, TaskMap


def _list_of(value, kind):
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, kind) for v in value):
        return None
    return list(value)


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
