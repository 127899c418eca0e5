"""Library side of ``parallel-dyn check``: every problem of a robot, not only the first.

- :func:`partial_problems`: when a schema-1 robot.yaml has errors, the parts that are
  valid (loops, actuation sets, working modes) are still assembled, so that mobility
  and actuation problems are reported together with the description's errors;
- :func:`physics_problems`: the smoke checks of a loaded robot (the loop residual after
  assembly, :func:`parallel_dyn.importers.catalog.jacobian_errors`, and the inverse-then-forward
  round trip :func:`parallel_dyn.importers.catalog.round_trip` on a small actuated motion),
  against the bounds below.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from ..importers.catalog import actuated_motion, jacobian_errors, round_trip, start_configuration
from ..importers.native import build_tree_model, check_mobility, parse_spec, read_yaml
from ..errors import ParallelDynError
from ..kinematics.solvers import loop_residual
from ..dynamics.pipeline import inverse_dynamics
from ..model.robot import ParallelRobot, WorkingMode
from ..model.tasks import TaskMap

#: Bounds of the physics smoke checks: assembly residual and the task error at the
#: configuration's own coordinates [m, rad]; finite-difference agreement (h = 1e-6,
#: central) [-]; round trip relative error [-].
RESIDUAL_BOUND = 1e-10
FD_BOUND = 1e-6
ROUND_TRIP_BOUND = 1e-8

#: What each entry of jacobian_errors compares, for the messages.
FD_CHECKS = {"K": "the loop Jacobian K and differences of the loop residual",
             "task": "the task Jacobian and differences of the task error",
             "drift": "the loop drift gamma and differences of K along v",
             "task_drift": "the task drift and differences of the task Jacobian along v"}


def partial_problems(folder: str | Path) -> tuple[list[str], list[str]]:
    """Mobility and actuation problems of a schema-1 folder whose robot.yaml has errors.

    When every loop is valid, the valid parts (loops, actuation sets, working modes)
    are assembled with a placeholder task if the declared one is invalid; problems
    about the task's size are kept only when the declared coordinates were valid.
    With an invalid loop the mobility is unknown: a note says so.

    Returns:
        (problems, notes).
    """
    folder = Path(folder)
    try:
        spec = read_yaml(folder / "robot.yaml")
        if "closed_loop" in spec:
            return [], []
        model = build_tree_model(folder / str(spec.get("urdf", "robot.urdf")))
    except ParallelDynError:
        return [], []
    parts, _ = parse_spec(spec, model, str(folder))
    declared = spec.get("loops") if isinstance(spec.get("loops"), list) else []
    if len(parts["loops"].closures) < len(declared):
        return [], ["mobility and actuation are checked once every loop is valid"]
    sets = parts.get("actuation_sets") or {}
    if not sets or not parts.get("working_modes"):
        return [], []
    task = parts.get("task")
    placeholder = task is None
    if placeholder:
        task = TaskMap(model.frames[-1].name, model.nframes - 1, ["x"])
    modes = {k: WorkingMode(k, m.q_guess, None) for k, m in parts["working_modes"].items()}
    g = parts.get("gravity")
    robot = ParallelRobot("partial", model, parts["loops"], sets, tuple(parts["passive_joints"]),
                          task, modes)
    if g is not None:
        model.gravity = pin.Motion(np.asarray(g, float), np.zeros(3))
    try:
        found = check_mobility(robot)
    except ParallelDynError as exc:
        return [str(exc)], []
    if placeholder:
        found = [p for p in found if "end effector has" not in p]
    return found, []


def physics_problems(robot: ParallelRobot) -> tuple[list[str], dict]:
    """Run the smoke checks on a loaded robot against the bounds above.

    Returns:
        (problems, one line each; measured values: 'assembly_residual' [m, rad],
        'finite_differences' (jacobian_errors' dict), 'round_trip' {'acceleration',
        'loop_forces'} (relative)).
    """
    problems: list[str] = []
    out: dict = {}
    try:
        q = start_configuration(robot)
        out["assembly_residual"] = float(abs(loop_residual(robot, q)).max(initial=0.0))
        motion = actuated_motion(robot, amplitude=0.02, samples=7)
        out["finite_differences"] = jacobian_errors(robot, motion.q[3], motion.v[3])
        res = inverse_dynamics(robot, motion, "non-redundant",
                               actuation=robot.actuation_name("non_redundant"))
        rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
        out["round_trip"] = {"acceleration": rt.acceleration, "loop_forces": rt.loop_forces}
    except ParallelDynError as exc:
        return [f"physics: {exc}"], out
    if out["assembly_residual"] >= RESIDUAL_BOUND:
        problems.append(f"physics: loop residual after assembly {out['assembly_residual']:.2e} "
                        f">= {RESIDUAL_BOUND:g}")
    fd = dict(out["finite_differences"])
    zero = fd.pop("task_zero")
    if not zero < RESIDUAL_BOUND:
        problems.append(f"physics: the task error at the configuration's own task coordinates "
                        f"is {zero:.2e} (should vanish) >= {RESIDUAL_BOUND:g}")
    for k, v in fd.items():
        if not v < FD_BOUND:
            problems.append(f"physics: {FD_CHECKS.get(k, k)} differ by {v:.2e} (relative) "
                            f">= {FD_BOUND:g}")
    for k, v in out["round_trip"].items():
        if not v < ROUND_TRIP_BOUND:
            problems.append(f"physics: inverse-then-forward round trip of the {k.replace('_', ' ')} "
                            f"is off by {v:.2e} (relative) >= {ROUND_TRIP_BOUND:g}")
    return problems, out
