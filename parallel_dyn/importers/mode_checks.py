"""What an assembled working mode may hide: a type I singularity nearby, or a broken symmetry.

The loader closes the loops from each working mode's guess (or, for imported models,
from the reference pose) and keeps where Newton lands. Two findings there are not
errors but change what every later result means, so the assembly reports them (in
``robot.meta['working_mode_notes']``, printed by ``check`` and ``info``):

- the mode sits near a type I singularity: the inverse condition number of
  ``[K; J_task]`` is below :data:`~parallel_dyn.tolerances.TYPE_I_WARNING` (the task
  barely determines the configuration there; a trajectory from it may leave the
  branch);
- alike legs assembled differently: legs (:func:`~parallel_dyn.importers.leg_tasks.legs`)
  with the same structure (joints' dofs and body masses, in order) whose joint
  coordinates differ in magnitude (a mirror image flips signs, not magnitudes) by more
  than :data:`~parallel_dyn.tolerances.SYMMETRY_TOL` [rad or m]: a mirrored pair, say,
  with one leg on another branch than the other; the note gives each leg's own
  measure (the inverse condition number of its block of ``[K; J_task]``). A
  two-legged model whose legs each assembled from the reference pose showed 1.9e-4 on
  one leg, a near-singular branch.
"""
from __future__ import annotations

import numpy as np

from ..kinematics.solvers import task_velocity_matrix, update_kinematics
from ..model.robot import ParallelRobot
from ..tolerances import SYMMETRY_TOL, TYPE_I_WARNING
from .leg_tasks import leg_columns, legs


def _inv_cond(M: np.ndarray) -> float:
    if M.size == 0:
        return 0.0
    s = np.linalg.svd(M, compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def _signature(robot: ParallelRobot, joints) -> tuple:
    """What two legs share when one is the other's copy or mirror image."""
    model = robot.model
    return tuple((model.joints[j].nv, model.joints[j].nq, round(float(model.inertias[j].mass), 9))
                 for j in joints)


def _magnitudes(robot: ParallelRobot, joints, q: np.ndarray) -> np.ndarray:
    """|coordinate| of each one-dof joint of a leg (angles wrapped), in order."""
    model = robot.model
    one = tuple(model.names[j] for j in joints if model.joints[j].nv == 1)
    v = robot.joint_positions(q, one)
    return np.abs(np.arctan2(np.sin(v), np.cos(v)))


def leg_measures(robot: ParallelRobot, A: np.ndarray) -> list[tuple[list[int], float]]:
    """(joint ids, inverse condition number of its block of A = [K; J_task]) of each leg
    whose rows (those that move only its joints) form a block."""
    out = []
    for joints in legs(robot.model, robot.loops.closures):
        cols = leg_columns(robot.model, joints)
        others = np.setdiff1d(np.arange(A.shape[1]), cols)
        own = np.abs(A[:, cols]).max(axis=1, initial=0.0) > 0
        alone = np.abs(A[:, others]).max(axis=1, initial=0.0) == 0 if others.size else own
        rows = np.nonzero(own & alone)[0]
        if rows.size:
            out.append((joints, _inv_cond(A[np.ix_(rows, cols)])))
    return out


def working_mode_notes(robot: ParallelRobot, name: str, q: np.ndarray) -> list[str]:
    """The findings of the module docstring at working mode ``name``'s configuration q."""
    update_kinematics(robot, np.asarray(q, float))
    A = task_velocity_matrix(robot)
    notes = []
    t1 = _inv_cond(A)
    if t1 < TYPE_I_WARNING:
        notes.append(f"working mode '{name}' is near a type I singularity: measure {t1:.3g} "
                     f"< TYPE_I_WARNING = {TYPE_I_WARNING:g} (0 at the singularity); the task "
                     "coordinates barely fix the configuration there: give a guess on the "
                     "intended branch, away from it")
    groups: dict[tuple, list] = {}
    for joints, m in leg_measures(robot, A):
        groups.setdefault(_signature(robot, joints), []).append((joints, m))
    for alike in groups.values():
        if len(alike) < 2:
            continue
        first = _magnitudes(robot, alike[0][0], q)
        worst = max(float(np.abs(_magnitudes(robot, j, q) - first).max(initial=0.0))
                    for j, _ in alike[1:])
        if worst > SYMMETRY_TOL:
            text = ", ".join(f"leg of {robot.model.names[j[0]]} {m:.3g}" for j, m in alike)
            notes.append(f"working mode '{name}' breaks the model's symmetry: its alike legs "
                         f"are assembled differently (joint coordinates differ by up to "
                         f"{worst:.3g} rad or m in magnitude, SYMMETRY_TOL = {SYMMETRY_TOL:g}; "
                         f"their type I measures: {text}): a leg may be on another branch; "
                         "give the mode a guess on the intended branch of each leg")
    return notes
