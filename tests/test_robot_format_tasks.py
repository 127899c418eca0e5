"""Task coordinates are true coordinates, for every catalog robot and every subset.

For each catalog robot and each choice of task coordinates of its task frame(s) (as
many per frame as the robot's task takes there) for which ``[K; J_task]`` has full rank
at a configuration q of a small actuated motion:

- the task error vanishes at q's own coordinates (exactly: 1e-12);
- the task Jacobian and the task drift equal central finite differences of the task
  error and of the Jacobian (h = 1e-6: 1e-6 relative), via
  :func:`parallel_dyn.importers.catalog.jacobian_errors`;
- inverse then forward kinematics round-trip: ``solve_task`` of q's coordinates from a
  perturbed guess returns q (1e-8), and ``solve_actuated`` at its actuated positions
  gives the coordinates back (1e-10).

Rotation coordinates are roll-pitch-yaw about the task's reference orientation
(parallel_dyn.model.tasks); before, a subset of the rotation components of a frame
turning in 3-D had an error that did not vanish at q (0.6 rad on Cassie's feet).
"""
from __future__ import annotations

import dataclasses
import itertools
import warnings

import numpy as np
import pinocchio as pin
import pytest

from conftest import thirdparty_param
from parallel_dyn.importers import entries, load_entry
from parallel_dyn.kinematics.solvers import solve_actuated, solve_task, update_kinematics
from parallel_dyn.model.tasks import TASK_COORDINATES, MultiFrameTask, TaskMap
from parallel_dyn.studies.checks import actuated_motion, jacobian_errors

NAMES = [e.name for e in entries()]
KNOWN_FAILURES = ("gepetto/kangaroo_like",)  # does not assemble (tests/test_catalog.py)
THIRD_PARTY = ("cassie", "gepetto/")
PARAMS = [thirdparty_param(n, True, "") if n.startswith(THIRD_PARTY) else n
          for n in NAMES if n not in KNOWN_FAILURES]


def _task_parts(task):
    maps = getattr(task, "maps", [task])
    return [(m.frame, m.frame_id, len(m.coordinates), m.reference) for m in maps]


def _with_task(robot, parts, coords):
    if len(parts) == 1:
        name, fid, _, ref = parts[0]
        task = TaskMap(name, fid, list(coords[0]), ref)
    else:
        task = MultiFrameTask([(n, f, list(c)) for (n, f, _, _), c in zip(parts, coords)],
                              [p[3] for p in parts])
    return dataclasses.replace(robot, task=task)


@pytest.mark.parametrize("name", PARAMS)
def test_every_full_rank_subset_is_a_true_coordinate_set(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_entry(name)
    motion = actuated_motion(robot, amplitude=0.03, samples=5)
    q, v = motion.q[2], motion.v[2]
    model = robot.model
    parts = _task_parts(robot.task)
    act = robot.actuation(robot.actuation_name("non_redundant"))
    rng = np.random.default_rng(3)
    tested = 0
    for coords in itertools.product(*[itertools.combinations(TASK_COORDINATES, k)
                                      for _, _, k, _ in parts]):
        trial = _with_task(robot, parts, coords)
        data = trial.data  # (each robot object has its own workspace)
        update_kinematics(trial, q)
        A = np.vstack([trial.loops.jacobian(model, data), trial.task.jacobian(model, data)])
        s = np.linalg.svd(A, compute_uv=False)
        if A.shape[0] != model.nv or s[-1] < 1e-6 * s[0]:
            continue  # not a coordinate set of this mechanism
        tested += 1
        err = jacobian_errors(trial, q, v)
        assert err["task_zero"] < 1e-12, (coords, err)
        assert err["task"] < 1e-6 and err["task_drift"] < 1e-6, (coords, err)
        x = trial.task.value(data)
        guess = pin.integrate(model, q, 1e-3 * rng.standard_normal(model.nv))
        q2 = solve_task(trial, x, guess)
        assert np.abs(pin.difference(model, q, q2)).max() < 1e-8, coords
        q3 = solve_actuated(trial, trial.joint_positions(q2, act), act,
                            pin.integrate(model, q2, 1e-3 * rng.standard_normal(model.nv)))
        update_kinematics(trial, q3)
        np.testing.assert_allclose(trial.task.value(data), x, atol=1e-10, err_msg=str(coords))
    assert tested >= 1  # at least the robot's own task


def _variant(tmp_path, name, reference, keep_task=False):
    import shutil

    import yaml

    from parallel_dyn.importers.native import robots_dir
    folder = tmp_path / name
    shutil.copytree(robots_dir() / name, folder)
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    spec["end_effector"]["reference"] = reference
    if not keep_task:
        spec["working_modes"] = {k: {"configuration": m["configuration"]}
                                 for k, m in spec["working_modes"].items()}
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))
    return folder


def test_reference_orientation_and_gimbal_lock(tmp_path):
    """end_effector.reference shifts the rotation coordinates (here the hexapod's yaw by
    0.5 rad); a reference that puts the home pose at pitch 90 degrees is refused there
    with the frame and the fix named."""
    from parallel_dyn.errors import RobotDescriptionError, TaskSingularityError
    from parallel_dyn.importers.native import load_robot
    base = load_robot("6ups")
    shifted = load_robot(_variant(tmp_path, "6ups", [0, 0, 0.5]))
    q = base.working_mode().q_guess
    update_kinematics(base, q)
    update_kinematics(shifted, q)
    np.testing.assert_allclose(shifted.task.value(shifted.data),
                               base.task.value(base.data) - [0, 0, 0, 0, 0, 0.5], atol=1e-12)
    x = base.task.value(base.data) + [0.01, 0, 0, 0.05, -0.04, 0.1]
    q1 = solve_task(base, x, q)
    q2 = solve_task(shifted, x - [0, 0, 0, 0, 0, 0.5], q)
    assert np.abs(pin.difference(base.model, q1, q2)).max() < 1e-10
    with pytest.raises(RobotDescriptionError, match="frame 'platform' are singular.*gimbal lock"):
        load_robot(_variant(tmp_path / "lock", "6ups", [0, np.pi / 2, 0], keep_task=True))
    with pytest.raises(TaskSingularityError):
        locked = dataclasses.replace(base, task=TaskMap(
            "platform", base.task.frame_id, list(base.task.coordinates),
            pin.rpy.rpyToMatrix(np.array([0, np.pi / 2, 0]))))
        solve_task(locked, np.zeros(6), q)
    with pytest.raises(RobotDescriptionError, match="end_effector.reference must be 3 numbers"):
        load_robot(_variant(tmp_path / "bad", "6ups", [0, 1]))
