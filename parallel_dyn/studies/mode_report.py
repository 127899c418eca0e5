"""What ``parallel-dyn check`` reports about a loaded robot's task and working modes.

For each working mode: its assembled configuration, the task values there, the type I
measure (inverse condition number of ``[K; J_task]`` and the sign of its determinant)
and the type II measure of every actuation set (:func:`parallel_dyn.kinematics.singularity.measures`),
and, when robot.yaml declared a guess, the joints the assembly moved by more than
:data:`parallel_dyn.kinematics.branches.JUMP_WARNING` from it: the assembly may then sit
on another branch than the guess was meant for.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kinematics.branches import JointJump, describe_jump, large_jumps
from ..kinematics.singularity import measures
from ..kinematics.solvers import update_kinematics
from ..model.robot import ParallelRobot

#: How an imported robot's task was chosen (robot.meta['task_choice']), in words.
TASK_CHOICE = {"legs": "chosen by the importer: each leg's foot with the coordinates its "
                       "actuators control",
               "one body": "chosen by the importer: the end body that carries the motion",
               "several bodies": "chosen by the importer: rows added from several bodies",
               "declared": "declared in robot.yaml"}


@dataclass
class ModeReport:
    """One working mode, assembled.

    Attributes:
        name; configuration: {joint: value or list} [rad, m]; task: {coordinate: value};
        type_I: inverse condition number of [K; J_task] [-]; det_sign: its sign (0 when
        not square); type_II: {set: measure}; jumps: joints moved beyond the warning
        threshold from the declared guess (largest first).
    """

    name: str
    configuration: dict
    task: dict
    type_I: float
    det_sign: int
    type_II: dict
    jumps: list[JointJump] = field(default_factory=list)


def task_description(robot: ParallelRobot) -> str:
    """'platform (x, y, rz)' or 'left-foot (x, y, z, rx, rz); right-foot (...)', and how it
    was chosen when robot.meta says."""
    maps = getattr(robot.task, "maps", [robot.task])
    text = "; ".join(f"{m.frame} ({', '.join(m.coordinates)})" for m in maps)
    how = robot.meta.get("task_choice")
    if how in TASK_CHOICE:
        hint = ("; override with end_effector: {frame, coordinates} (a list for several "
                "frames) in robot.yaml" if how != "declared" else "")
        text += f" [{TASK_CHOICE[how]}{hint}]"
    return text


def mode_reports(robot: ParallelRobot) -> list[ModeReport]:
    """A :class:`ModeReport` of every working mode of a loaded robot (whose modes hold
    their assembled configurations)."""
    out = []
    for name, mode in robot.working_modes.items():
        q = np.asarray(mode.q_guess, float)
        m = measures(robot, q)
        update_kinematics(robot, q)
        cfg = {}
        for j in robot.joint_names:
            jm = robot.model.joints[robot.joint_id(j)]
            vals = [float(v) for v in q[jm.idx_q: jm.idx_q + jm.nq]]
            cfg[j] = vals[0] if jm.nq == 1 else vals
        task = dict(zip(robot.task.coordinates, map(float, robot.task.value(robot.data))))
        jumps = large_jumps(robot, mode.guess, q) if mode.guess is not None else []
        det = m.det_I
        out.append(ModeReport(name, cfg, task, float(m.type_I),
                              int(np.sign(det)) if np.isfinite(det) else 0,
                              {k: float(v) for k, v in m.type_II.items()}, jumps))
    return out


def mode_lines(report: ModeReport) -> list[str]:
    """The report as text lines (indented for check's output)."""
    def num(v):
        return f"{v:.6g}" if not isinstance(v, list) else "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
    sign = {1: ", det [K; J] > 0", -1: ", det [K; J] < 0"}.get(report.det_sign, "")
    ii = ", ".join(f"{k} {v:.3g}" for k, v in report.type_II.items())
    return [f"  working mode '{report.name}': task " +
            ", ".join(f"{c} = {v:.6g}" for c, v in report.task.items()),
            f"    type I {report.type_I:.3g}{sign}; type II {ii} (0 at a singularity)",
            "    joints: " + ", ".join(f"{j} = {num(v)}" for j, v in report.configuration.items())]


def jump_notes(report: ModeReport) -> list[str]:
    """One warning per joint that moved beyond the threshold from the declared guess."""
    return [f"working mode '{report.name}': the assembly may be on another branch than its "
            f"guess: {describe_jump(jj)}; give a closer guess, or require the branch "
            "(working_modes.<mode>.branch: {max_jump: X} or {signs: {JOINT: 1 or -1}})"
            for jj in report.jumps]
