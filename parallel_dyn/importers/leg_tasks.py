"""Default tasks of mechanisms with several legs: each leg's foot gets the coordinates
that leg's actuators control.

A *leg* is a connected part of the mechanism below the tree's trunk (the serial joints
from the root down to the first fork): joints joined by their tree edges and by the
loops that close between them (:func:`legs`). When every loop lies in one leg and the
legs' mobilities (velocity coordinates minus the rank of their loop rows) add up to the
mechanism's, each leg gets a part of the task: its end body (the massive body of the
leg farthest from the root, as :mod:`parallel_dyn.importers.default_task` orders
them) with as many coordinates as the leg's mobility, all six (the full pose) when it
has six, else the best conditioned subset of ``[K_leg; rows]`` (the leg's loop rows and
the foot's task rows on the leg's own velocity coordinates: a square matrix) with the
fewest rotations among those within a factor 0.3 of the best. A leg whose end
body cannot carry its motion tries its next body. Rotation rows are those of the
coordinates measured from the body's orientation at the assembly (its reference).
"""
from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin

from ..model.tasks import TASK_COORDINATES
from ..tolerances import numerical_rank

#: Subsets scoring within this factor of the best are as good; fewer rotations win.
SCORE_FACTOR = 0.3
#: Inverse condition number below which a subset does not describe the motion.
FULL_RANK = 1e-6


def trunk_joints(model: pin.Model) -> list[int]:
    """Joints from the root down to the tree's first fork (empty when the root forks)."""
    out, j = [], 0
    while True:
        children = [c for c in range(1, model.njoints) if model.parents[c] == j]
        if len(children) != 1:
            return out
        j = children[0]
        out.append(j)


def legs(model: pin.Model, closures) -> list[list[int]]:
    """The legs: joint ids of each connected part below the trunk, in model order.

    Returns [] when a loop reaches the trunk or the world joins what would be two legs
    (the mechanism is then one piece).
    """
    trunk = set(trunk_joints(model))
    up = list(range(model.njoints))

    def find(j):
        while up[j] != j:
            up[j] = up[up[j]]
            j = up[j]
        return j

    for j in range(1, model.njoints):
        p = model.parents[j]
        if j not in trunk and p != 0 and p not in trunk:
            up[find(j)] = find(p)
    for c in closures:
        a, b = c.joint_a, c.joint_b
        if a in trunk or b in trunk:
            return []
        if a != 0 and b != 0:
            up[find(a)] = find(b)
    groups: dict[int, list[int]] = {}
    for j in range(1, model.njoints):
        if j not in trunk:
            groups.setdefault(find(j), []).append(j)
    return sorted(groups.values())


def leg_columns(model: pin.Model, joints) -> list[int]:
    """The velocity indices of a leg's joints."""
    return [v for j in joints for v in range(model.joints[j].idx_v,
                                             model.joints[j].idx_v + model.joints[j].nv)]


def leg_rows(K: np.ndarray, cols) -> np.ndarray:
    """The loop rows that move with a leg's columns, as K[rows][:, cols]."""
    rows = np.nonzero(np.abs(K[:, cols]).max(axis=1, initial=0.0) > 0)[0]
    return K[np.ix_(rows, cols)]


def leg_mobility(model: pin.Model, K: np.ndarray, joints) -> int:
    """Velocity coordinates of the legs' joints minus the rank of the rows they move."""
    cols = leg_columns(model, joints)
    sub = leg_rows(K, cols)
    if sub.shape[0] == 0:
        return len(cols)
    s = np.linalg.svd(sub, compute_uv=False)
    return len(cols) - numerical_rank(s, max(s.max(initial=0.0), 1.0))


def best_rows(A: np.ndarray, Jf: np.ndarray, k: int, *,
              tie_digits: int | None = 6) -> tuple[int, ...] | None:
    """The k rows of Jf (of its six) to stack under A: best conditioned, fewest
    rotations among the near-best; None when no subset has full rank.

    Args:
        A: the rows already chosen (the loops' K and earlier legs), shape (r, nv);
        Jf: the candidate frame's six task rows, shape (6, nv); k: how many to pick;
        tie_digits: digits of the relative score compared when rotation counts tie
            (None: the exact score).
    """
    scored = []
    for rows in itertools.combinations(range(6), k):
        M = np.vstack([A, Jf[list(rows)]])
        s = np.linalg.svd(M, compute_uv=False)
        scored.append((s[-1] / s[0] if s[0] > 0 else 0.0, rows))
    best = max(sc for sc, _ in scored)
    if best < FULL_RANK:
        return None
    # fewest rotations, then the best score (to 6 digits: mirror legs whose subsets tie
    # get the same choice), then the order x, y, z, rx, ry, rz
    good = [(sum(r >= 3 for r in rows),
             -(sc / best if tie_digits is None else round(sc / best, tie_digits)), rows)
            for sc, rows in scored if sc >= SCORE_FACTOR * best]
    return min(good)[2]


def leg_roots_centre(model: pin.Model, q: np.ndarray, joints) -> np.ndarray:
    """Centre of where a leg hangs: the mean fixed origin of its joints whose parent is
    outside the leg (the world or the trunk) [m], shape (3,)."""
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    inside = set(joints)
    pts = [(data.oMi[model.parents[j]] * model.jointPlacements[j]).translation
           for j in joints if model.parents[j] not in inside]
    return np.mean(pts, axis=0)


def leg_task_parts(model: pin.Model, closures, K: np.ndarray, q: np.ndarray, mobility: int,
                   *, end_frames, rows_of) -> list[tuple[str, int, list[str]]] | None:
    """One (frame name, frame id, coordinates) per leg, or None when the mechanism is not
    made of several legs that together carry its mobility (see the module docstring).

    Args:
        K: the loop Jacobian at the assembly q, shape (m, nv); end_frames: the
        candidate-frame ordering (``end_frames(model, q, origin=, among=)``), applied to
        each leg from where it hangs; rows_of: frame id -> its six task rows at q,
        shape (6, nv).
    """
    groups = legs(model, closures)
    if len(groups) < 2:
        return None
    need = [leg_mobility(model, K, g) for g in groups]
    if sum(need) != mobility or max(need) > 6:
        return None
    parts = []
    for k in (k for k in range(len(groups)) if need[k] > 0):
        # each leg on its own columns: [its loop rows; the foot's rows] is square
        cols = leg_columns(model, groups[k])
        A = leg_rows(K, cols)
        cands = end_frames(model, q, origin=leg_roots_centre(model, q, groups[k]),
                           among=groups[k])
        for fid in cands:
            rows = best_rows(A, rows_of(fid)[:, cols], need[k])
            if rows is not None:
                parts.append((model.frames[fid].name, fid, [TASK_COORDINATES[r] for r in rows]))
                break
        else:
            return None
    return parts
