"""The public Python API raises the library's own errors on misuse (issue 9, part 6).

81 misuses (wrong types, shapes, names, ranges, ids) of the functions of
``import parallel_dyn as pd`` and of the solvers each raise a ParallelDynError
subclass whose message names the argument, instead of a raw TypeError,
AttributeError, IndexError, Boost.Python ArgumentError, or a segfault. The three
calls that crashed the process (a frame id out of range reaching
pin.updateFramePlacement through a FrameSampler or a TaskMap) run in subprocesses
so that a regression is a failure, not a crashed test run.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import parallel_dyn as pd
from parallel_dyn.errors import InvalidArgumentError, ParallelDynError
from parallel_dyn.kinematics.singularity import along, measures
from parallel_dyn.kinematics.solvers import assemble, solve_actuated, solve_task
from parallel_dyn.model.frames import FrameSampler
from parallel_dyn.model.tasks import TaskMap

rrr = pd.load_robot("3rrr")
sp = pd.reference_spiral(20)
q = rrr.working_mode().q_guess

MISUSES = {
 "load None": lambda: pd.load_robot(None),
 "load int": lambda: pd.load_robot(123),
 "load empty": lambda: pd.load_robot(""),
 "load bytes": lambda: pd.load_robot(b"3rrr"),
 "load missing path": lambda: pd.load_robot(Path("/nonexistent/robot")),
 "id robot None": lambda: pd.inverse_dynamics(None, sp),
 "id robot str": lambda: pd.inverse_dynamics("3rrr", sp),
 "id traj None": lambda: pd.inverse_dynamics(rrr, None),
 "id traj str": lambda: pd.inverse_dynamics(rrr, "spiral"),
 "id traj array": lambda: pd.inverse_dynamics(rrr, np.zeros((3, 2))),
 "id objective": lambda: pd.inverse_dynamics(rrr, sp, "max-force"),
 "id objective int": lambda: pd.inverse_dynamics(rrr, sp, 42),
 "id actuation": lambda: pd.inverse_dynamics(rrr, sp, actuation="nosuch"),
 "id actuation int": lambda: pd.inverse_dynamics(rrr, sp, actuation=3),
 "id working mode": lambda: pd.inverse_dynamics(rrr, sp, working_mode="nosuch"),
 "id working mode int": lambda: pd.inverse_dynamics(rrr, sp, working_mode=3),
 "id passive": lambda: pd.inverse_dynamics(rrr, sp, passive_joints=["Z9"]),
 "id passive str": lambda: pd.inverse_dynamics(rrr, sp, passive_joints="B1"),
 "id limits reversed": lambda: pd.inverse_dynamics(rrr, sp, limits={"A1": (1, 0)}),
 "id limits unknown": lambda: pd.inverse_dynamics(rrr, sp, limits={"Z": (0, 1)}),
 "id limits str": lambda: pd.inverse_dynamics(rrr, sp, limits="x"),
 "id limits nan": lambda: pd.inverse_dynamics(rrr, sp, limits={"A1": (float("nan"), 1)}),
 "id wrench": lambda: pd.inverse_dynamics(rrr, sp, wrench_joints=["Z"]),
 "id singular": lambda: pd.inverse_dynamics(rrr, sp, singular="maybe"),
 "id progress": lambda: pd.inverse_dynamics(rrr, sp, progress=5),
 "track None": lambda: pd.track(rrr, None),
 "track robot None": lambda: pd.track(None, sp),
 "track wm int": lambda: pd.track(rrr, sp, working_mode=3),
 "track array": lambda: pd.track(rrr, np.zeros(3)),
 "traj t None": lambda: pd.TaskTrajectory(None, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2))),
 "traj t str": lambda: pd.TaskTrajectory("ab", np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2))),
 "traj shapes": lambda: pd.TaskTrajectory([0, 1], np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((2, 2))),
 "traj coords str": lambda: pd.TaskTrajectory([0, 1], np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), "xy"),
 "traj x obj": lambda: pd.TaskTrajectory([0, 1], [[0, "a"], [0, 0]], np.zeros((2, 2)), np.zeros((2, 2))),
 "spiral n1": lambda: pd.reference_spiral(1),
 "spiral n float": lambda: pd.reference_spiral(1.5),
 "spiral n str": lambda: pd.reference_spiral("10"),
 "spiral n neg": lambda: pd.reference_spiral(-5),
 "spiral end": lambda: pd.reference_spiral(10, end=(1,)),
 "spiral duration": lambda: pd.reference_spiral(10, duration=0),
 "spiral t": lambda: pd.reference_spiral(t=[0.0, 0.0]),
 "csv None": lambda: pd.load_trajectory_csv(None),
 "csv int": lambda: pd.load_trajectory_csv(123),
 "csv dir": lambda: pd.load_trajectory_csv("/tmp"),
 "csv missing": lambda: pd.load_trajectory_csv("/nonexistent.csv"),
 "csv coords str": lambda: pd.load_trajectory_csv("/nonexistent.csv", "x"),
 "sim torques None": lambda: pd.simulate(rrr, None),
 "sim torques str": lambda: pd.simulate(rrr, "torques.csv"),
 "sim dt neg": lambda: pd.simulate(rrr, lambda t: np.zeros(2), actuation="non_redundant", t_end=0.1, dt=-1),
 "sim dt str": lambda: pd.simulate(rrr, lambda t: np.zeros(2), actuation="non_redundant", t_end=0.1, dt="x"),
 "sim engine": lambda: pd.simulate(rrr, lambda t: np.zeros(2), actuation="non_redundant", t_end=0.1, dt=0.01, engine="bullet"),
 "sim q0 shape": lambda: pd.simulate(rrr, lambda t: np.zeros(2), actuation="non_redundant", t_end=0.1, dt=0.01, q0=np.zeros(3)),
 "sim v0 shape": lambda: pd.simulate(rrr, lambda t: np.zeros(2), actuation="non_redundant", t_end=0.1, dt=0.01, v0=np.zeros(3)),
 "sim actuation": lambda: pd.simulate(rrr, lambda t: np.zeros(2), actuation="nosuch", t_end=0.1, dt=0.01),
 "sim torque fn bad": lambda: pd.simulate(rrr, lambda t: np.zeros(5), actuation="non_redundant", t_end=0.1, dt=0.01),
 "sim robot None": lambda: pd.simulate(None, lambda t: np.zeros(2)),
 "sim option": lambda: pd.simulate(rrr, lambda t: np.zeros(2), actuation="non_redundant", t_end=0.1, dt=0.01, method="euler9"),
 "ws axes": lambda: pd.workspace_map(rrr, axes=("x", "q")),
 "ws resolution1": lambda: pd.workspace_map(rrr, resolution=1),
 "ws resolution str": lambda: pd.workspace_map(rrr, resolution="10"),
 "ws range": lambda: pd.workspace_map(rrr, u_range=(1, 0), resolution=3),
 "ws fixed": lambda: pd.workspace_map(rrr, fixed={"q": 1}, resolution=3),
 "ws robot None": lambda: pd.workspace_map(None),
 "measures q shape": lambda: measures(rrr, np.zeros(3)),
 "measures set": lambda: measures(rrr, q, ["nosuch"]),
 "along shape": lambda: along(rrr, np.zeros((2, 3))),
 "solve_task x shape": lambda: solve_task(rrr, [0], q),
 "solve_task q shape": lambda: solve_task(rrr, [0, 0], np.zeros(3)),
 "solve_task nan": lambda: solve_task(rrr, [float("nan"), 0], q),
 "assemble shape": lambda: assemble(rrr, np.zeros(2)),
 "assemble None": lambda: assemble(rrr, None),
 "solve_actuated joints": lambda: solve_actuated(rrr, [0, 0], ("Z1", "Z2"), q),
 "verify objective": lambda: pd.verify(rrr, sp, ["nosuch"], engines=("pinocchio",)),
 "verify engine": lambda: pd.verify(rrr, sp, ["min-norm"], engines=("bullet",)),
 # (a single name is accepted: it is one objective; this case passed on main only because
 # the 20-sample spiral's default step diverged, which verify now halves)
 "verify objectives int": lambda: pd.verify(rrr, sp, 5, engines=("pinocchio",)),
 "robot actuation int": lambda: rrr.actuation(5),
 "robot joint_id int": lambda: rrr.joint_id(5),
 "robot wm int": lambda: rrr.working_mode(5),
 "robot selection": lambda: rrr.selection(("Z",)),
 "taskmap coord": lambda: TaskMap("P", 5, ["w"]),
 "sampler ids str": lambda: FrameSampler(["a"], rotations=False, angular_velocity=False),
}


@pytest.mark.parametrize("name", list(MISUSES))
def test_misuse_raises_the_library_error(name):
    with pytest.raises(ParallelDynError) as err:
        MISUSES[name]()
    assert str(err.value)  # a message, naming what is wrong


def test_invalid_argument_error_is_also_a_value_and_type_error():
    with pytest.raises(ValueError):
        pd.reference_spiral(1)
    with pytest.raises(TypeError):
        pd.load_robot(None)
    assert issubclass(InvalidArgumentError, ParallelDynError)


def test_messages_name_the_argument_and_what_is_valid():
    with pytest.raises(ParallelDynError, match=r"q_guess must have shape \(8,\), got \(2,\)"):
        assemble(rrr, np.zeros(2))
    with pytest.raises(ParallelDynError, match="robot must be a ParallelRobot .*load_robot"):
        pd.inverse_dynamics("3rrr", sp)
    with pytest.raises(ParallelDynError, match="trajectory must be a TaskTrajectory.*reference_spiral"):
        pd.inverse_dynamics(rrr, "spiral")
    with pytest.raises(ParallelDynError, match=r"limits: 'Z' is not an actuated joint; actuated: A1, A2, A3"):
        pd.inverse_dynamics(rrr, sp, limits={"Z": (0, 1)})


SEGFAULTS = {
    "sampler placements": "FrameSampler([rrr.model.nframes + 5], rotations=False, "
                          "angular_velocity=False).sample_positions(rrr.model, rrr.data, q[None])",
    "sampler accelerations": "FrameSampler([999], rotations=False, angular_velocity=True)"
                             ".sample_accelerations(rrr.model, rrr.data, q[None], "
                             "np.zeros((1, rrr.model.nv)), None)",
    "robot with a task frame out of range": "pd.track(dataclasses.replace(rrr, task=TaskMap('P', "
                                            "999, ['x', 'y'])), pd.reference_spiral(5))",
    "task jacobian": "TaskMap('P', 999, ['x', 'y']).jacobian(rrr.model, rrr.data)",
}


@pytest.mark.parametrize("name", list(SEGFAULTS))
def test_frame_ids_out_of_range_cannot_crash_the_process(name):
    script = textwrap.dedent(f"""
        import dataclasses
        import numpy as np
        import parallel_dyn as pd
        from parallel_dyn.model.frames import FrameSampler
        from parallel_dyn.model.tasks import TaskMap
        rrr = pd.load_robot("3rrr")
        q = rrr.working_mode().q_guess
        try:
            {SEGFAULTS[name]}
        except pd.ParallelDynError as exc:
            print("refused:", exc)
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, f"crashed with status {r.returncode}: {r.stderr[-500:]}"
    assert "refused: frame id" in r.stdout and "is not a frame of the model" in r.stdout
