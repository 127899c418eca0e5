"""A ready-made joint motion must close the loops (kinematics/closed_motion.py): off the
loops, inverse dynamics would return the torques of another mechanism without an error."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from parallel_dyn.dynamics.chunked import inverse_dynamics_chunked
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import InvalidArgumentError
from parallel_dyn.importers import load_robot
from parallel_dyn.kinematics.closed_motion import check_closed_motion
from parallel_dyn.kinematics.solvers import track
from parallel_dyn.trajectories.base import reference_spiral


@pytest.fixture(scope="module")
def tracked():
    robot = load_robot("3rrr")
    return robot, track(robot, reference_spiral(40))


def _off(motion, field, k, joint_index, delta):
    arr = getattr(motion, field).copy()
    arr[k, joint_index] += delta
    return dataclasses.replace(motion, **{field: arr})


def test_a_tracked_motion_is_accepted_and_gives_the_task_run_torques(tracked):
    robot, motion = tracked
    check_closed_motion(robot, motion.q, motion.v)  # closed to the Newton tolerance
    given = inverse_dynamics(robot, motion, "min-force")
    from_task = inverse_dynamics(robot, reference_spiral(40), "min-force")
    assert np.allclose(given.tau, from_task.tau, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("field, delta", [("q", 1e-5), ("v", 1e-4)])
@pytest.mark.parametrize("run", ["whole", "chunked"])
def test_a_motion_off_the_loops_is_refused_naming_the_sample(tracked, field, delta, run):
    robot, motion = tracked
    bad = _off(motion, field, 17, 0, delta)
    with pytest.raises(InvalidArgumentError, match="does not close the loops at sample 17"):
        if run == "whole":
            inverse_dynamics(robot, bad, "min-force")
        else:
            inverse_dynamics_chunked(robot, bad, "min-force", chunk_size=8)


def test_the_check_sees_every_chunk_of_a_long_motion(tracked, monkeypatch):
    import parallel_dyn.kinematics.closed_motion as cm
    robot, motion = tracked
    monkeypatch.setattr(cm, "CHUNK", 7)
    with pytest.raises(InvalidArgumentError, match="at sample 39"):
        check_closed_motion(robot, _off(motion, "q", 39, 2, 1e-6).q, motion.v)
