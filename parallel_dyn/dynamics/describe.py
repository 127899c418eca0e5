"""What a user needs to write a trajectory for a robot, as one JSON-ready dict.

Used by ``parallel-dyn info ROBOT``: task coordinates with units, every working
mode assembled (configuration, task values, type I measure), the actuation sets
with the distribution objectives each allows, and the reach estimate of
:mod:`parallel_dyn.kinematics.reach`. It lives beside the dynamics because the objectives
a set allows are the objective registry's answer (:mod:`.objectives`).
"""
from __future__ import annotations

import numpy as np

from ..errors import ParallelDynError
from ..kinematics.reach import home_configuration, joint_reach, task_reach, task_values
from ..model.robot import ParallelRobot
from ..trajectories.context import is_rotation
from ..units import common_unit
from . import objectives


def allowed_objectives(robot: ParallelRobot, set_name: str) -> tuple[str, ...]:
    """The distribution objectives that mean something for an actuation set, as each
    registered objective declares (:meth:`~parallel_dyn.dynamics.objectives.Objective.allowed_on`):
    the ones that need no redundancy for a set of DOF actuators ('non-redundant'), the
    ones that are not square-only for a larger set (the minima)."""
    return objectives.allowed_objectives(len(robot.actuation(set_name)), robot.dof)


def unit(coordinate: str) -> str:
    """'rad' for a rotation coordinate, 'm' for a position."""
    return "rad" if is_rotation(coordinate) else "m"


def joint_values(robot: ParallelRobot, q: np.ndarray) -> dict:
    """{joint: value} (a list for a joint with several coordinates) [rad or m]."""
    out = {}
    for j in robot.joint_names:
        jm = robot.model.joints[robot.joint_id(j)]
        vals = [float(v) for v in q[jm.idx_q:jm.idx_q + jm.nq]]
        out[j] = vals[0] if jm.nq == 1 else vals
    return out


def _type_one(robot: ParallelRobot, q: np.ndarray) -> dict:
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, q[None])
    A = np.vstack([robot.loops.jacobian_batch(fb)[0], robot.task.jacobian_batch(fb)[0]])
    sv = np.linalg.svd(A, compute_uv=False)
    out = {"conditioning": float(sv[-1] / max(sv[0], 1e-300))}
    if A.shape[0] == A.shape[1]:
        out["det_sign"] = int(np.sign(np.linalg.det(A)))
    return out


def robot_info(robot: ParallelRobot, *, working_mode: str | None = None,
               reach: bool = True) -> dict:
    """Everything ``parallel-dyn info`` prints (JSON-ready).

    Args:
        working_mode: the mode the reach is estimated from (default: the first).
        reach: whether to run the reach sweeps (a fraction of a second to a few seconds).
    """
    robot.working_mode(working_mode)  # validates the name
    s = robot.summary()
    info: dict = {
        "robot": robot.name, "source": s["source"], "license": s["license"],
        "dof": robot.dof, "nq": robot.model.nq, "nv": robot.model.nv, "joints": s["joints"],
        "loops": [{"name": c.name, "type": getattr(c, "kind", type(c).__name__),
                   "frames": [c.frame_a, c.frame_b], "rows": c.rows}
                  for c in robot.loops.closures],
        "constraint_rows": robot.loops.rows,
        "task": {"frame": robot.task.frame,
                 "coordinates": [{"name": c, "unit": unit(c)} for c in robot.task.coordinates]},
        "actuation_sets": [{"name": k, "joints": list(v), "actuators": len(v),
                            "effort_unit": common_unit(robot.effort_units(v).values()),
                            "redundancy": len(v) - robot.dof,
                            "objectives": list(allowed_objectives(robot, k))}
                           for k, v in robot.actuation_sets.items()],
        "passive_joints": list(robot.passive_joints),
        # the unit of each actuator's effort: N*m (revolute: a torque), N (prismatic: a force)
        "effort_units": robot.effort_units(dict.fromkeys(
            [j for v in robot.actuation_sets.values() for j in v] + list(robot.limits))),
        "limits": {j: [float(lo), float(hi)] for j, (lo, hi) in robot.limits.items()},
        "working_modes": [],
    }
    for name, mode in robot.working_modes.items():
        entry = {"name": name, "declared_task": None if mode.task is None else
                 [float(v) for v in mode.task]}
        try:
            q = home_configuration(robot, name)
        except ParallelDynError as exc:
            entry["error"] = str(exc)
            info["working_modes"].append(entry)
            continue
        entry["task"] = dict(zip(robot.task.coordinates, map(float, task_values(robot, q))))
        entry["type_I"] = _type_one(robot, q)
        entry["configuration"] = joint_values(robot, q)
        # what the assembly found there (importers/mode_checks.py): a type I singularity
        # nearby, alike legs assembled differently
        entry["warnings"] = list((robot.meta.get("working_mode_notes") or {}).get(name, []))
        info["working_modes"].append(entry)
    mode_name = working_mode or next(iter(robot.working_modes))
    info["reach_working_mode"] = mode_name
    if reach:
        try:
            q0 = home_configuration(robot, mode_name)
            r = task_reach(robot, mode_name, q_home=q0)
            info["reach"] = r.as_dict()
            joints = robot.actuation(robot.actuation_name("non_redundant"))
            info["joint_reach"] = joint_reach(robot, joints, mode_name, q_home=q0).as_dict()
            movable = [c for c in robot.task.coordinates if r.of(c) > 0]
            pos = [c for c in robot.task.coordinates if not is_rotation(c)]
            info["suggested_trajectory"] = "circle:size=0.2" if len(pos) >= 2 and \
                all(c in movable for c in pos[:2]) else "joints:size=0.2"
        except ParallelDynError as exc:
            info["reach_error"] = str(exc)
    return info
