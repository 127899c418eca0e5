"""Did the assembly stay on the branch of its guess? Joint jumps and branch requirements.

Newton closes the loops from a working mode's guess, and may land on another assembly
branch than the one the guess was meant for (an elbow flipped). :func:`joint_jumps`
measures how far each joint moved from the guess (revolute angles wrapped to
(-pi, pi], so a turn of 2 pi is no jump); ``check`` warns when a joint moved by more
than :data:`JUMP_WARNING` (naming the joint and the jump), and a robot.yaml working
mode may require its branch (``branch:`` in docs/robot-format.md), which
:func:`branch_problems` enforces:

- ``max_jump: X``: no joint may move by more than X [rad or m] from the guess;
- ``signs: {J: 1 or -1}``: joint J's coordinate (a revolute angle wrapped to
  (-pi, pi], a prismatic displacement) must have that sign: the elbow up or down.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..model.robot import ParallelRobot

#: A joint moved by more than this from its guess is reported [rad for rotations, m].
JUMP_WARNING = {"rad": 0.5, "m": 0.05}
#: Keys of a working mode's ``branch`` requirement.
BRANCH_KEYS = ("max_jump", "signs")


class JointJump(NamedTuple):
    """How far one joint moved from its guess: joint name, |move| [unit], unit, the
    guessed and assembled values (one-dof joints; NaN otherwise)."""

    joint: str
    jump: float
    unit: str
    guess: float
    assembled: float


def _angular(jm) -> bool:
    name = jm.shortname()
    return name.startswith(("JointModelR", "JointModelSpherical")) or "Revolute" in name


def joint_jumps(robot: ParallelRobot, guess: np.ndarray, q: np.ndarray) -> list[JointJump]:
    """Every joint's move from ``guess`` to ``q`` (shapes (nq,)), largest first.

    One-dof revolute joints: the wrapped angle difference [rad]; prismatic: the
    displacement [m]; joints with several coordinates: the norm of the rotation part
    of ``pin.difference`` [rad] (translation [m] when they have no rotation).
    """
    model = robot.model
    dq = pin.difference(model, np.asarray(guess, float), np.asarray(q, float))
    out = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        d = dq[jm.idx_v: jm.idx_v + jm.nv]
        if jm.nv == 1:
            unit = "rad" if _angular(jm) else "m"
            jump = float(abs(np.arctan2(np.sin(d[0]), np.cos(d[0])))) if unit == "rad" \
                else float(abs(d[0]))
            vals = (robot.joint_positions(guess, (model.names[j],))[0],
                    robot.joint_positions(q, (model.names[j],))[0])
        elif jm.nv == 6:  # free flyer: (linear, angular)
            unit, jump, vals = "rad", float(np.linalg.norm(d[3:])), (np.nan, np.nan)
        else:
            unit = "rad" if _angular(jm) else "m"
            jump, vals = float(np.linalg.norm(d)), (np.nan, np.nan)
        out.append(JointJump(model.names[j], jump, unit, float(vals[0]), float(vals[1])))
    return sorted(out, key=lambda jj: -jj.jump / JUMP_WARNING[jj.unit])


def large_jumps(robot: ParallelRobot, guess: np.ndarray, q: np.ndarray) -> list[JointJump]:
    """The joints that moved by more than :data:`JUMP_WARNING` from the guess."""
    return [jj for jj in joint_jumps(robot, guess, q) if jj.jump > JUMP_WARNING[jj.unit]]


def describe_jump(jj: JointJump) -> str:
    """'joint B1 moved by 1.76 rad (guess -1.3, assembled 0.46)'."""
    vals = f" (guess {jj.guess:.6g}, assembled {jj.assembled:.6g})" if np.isfinite(jj.guess) else ""
    return f"joint {jj.joint} moved by {jj.jump:.3g} {jj.unit}{vals}"


def branch_spec_problems(branch, joints: list[str], where: str) -> list[str]:
    """Problems of a robot.yaml ``branch`` entry (see the module docstring)."""
    if not isinstance(branch, dict) or not branch or set(branch) - set(BRANCH_KEYS):
        return [f"{where}: 'branch' must be a mapping with max_jump: X [rad or m] and/or "
                f"signs: {{JOINT: 1 or -1}}, got {branch!r}"]
    out = []
    mj = branch.get("max_jump")
    if "max_jump" in branch and (isinstance(mj, bool) or not isinstance(mj, (int, float))
                                 or not np.isfinite(mj) or mj <= 0):
        out.append(f"{where}: branch.max_jump must be a positive number [rad or m], got {mj!r}")
    signs = branch.get("signs", {})
    if not isinstance(signs, dict):
        return out + [f"{where}: branch.signs must map joints to 1 or -1, got {signs!r}"]
    for j, sgn in signs.items():
        if j not in joints:
            out.append(f"{where}: branch.signs: unknown joint {j!r}; joints: {', '.join(joints)}")
        elif sgn not in (1, -1):
            out.append(f"{where}: branch.signs of '{j}' must be 1 or -1, got {sgn!r}")
    return out


def branch_problems(robot: ParallelRobot, name: str, branch: dict, guess: np.ndarray,
                    q: np.ndarray) -> list[str]:
    """Where the assembled ``q`` of working mode ``name`` breaks its branch requirement."""
    out = []
    mj = branch.get("max_jump")
    if mj is not None:
        for jj in joint_jumps(robot, guess, q):
            if jj.jump > mj:
                out.append(f"working mode '{name}' assembled on another branch: "
                           f"{describe_jump(jj)}, more than branch.max_jump = {mj:g}; give a "
                           "guess closer to the intended assembly")
    for j, sgn in (branch.get("signs") or {}).items():
        val = robot.joint_positions(q, (j,))[0]
        if _angular(robot.model.joints[robot.joint_id(j)]):
            val = float(np.arctan2(np.sin(val), np.cos(val)))
        if np.sign(val) != sgn:
            out.append(f"working mode '{name}' assembled on another branch: joint {j} is "
                       f"{val:.6g} after assembly, branch.signs requires it "
                       f"{'positive' if sgn > 0 else 'negative'}")
    return out
