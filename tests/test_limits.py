"""Resource limits refuse the work before it starts, and can be raised (issue 9, part 4)."""
from __future__ import annotations

import json
import math
import shutil
import time

import numpy as np
import pytest

from parallel_dyn import resources
from parallel_dyn.cli import main
from parallel_dyn.errors import ResourceLimitError
from parallel_dyn.importers.native import load_robot, robots_dir
from parallel_dyn.trajectories.base import reference_spiral


def run(capsys, *args):
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


@pytest.fixture
def robot_copy(tmp_path):
    dst = tmp_path / "robot"
    shutil.copytree(robots_dir() / "3rrr", dst)
    return dst


def test_a_50_mb_urdf_is_refused_at_once(robot_copy):
    urdf = robot_copy / "robot.urdf"
    text = urdf.read_text()
    with urdf.open("w") as fh:
        fh.write(text.replace("</robot>", ""))
        pad = "<!-- " + "x" * (1 << 20) + " -->\n"
        for _ in range(50):
            fh.write(pad)
        fh.write("</robot>\n")
    start = time.process_time()  # CPU time: the machine's load does not count
    with pytest.raises(ResourceLimitError, match=r"is 52.4 MB, larger than allowed.*file_mb") as e:
        load_robot(robot_copy)
    assert time.process_time() - start < 2 and e.value.limit == "file_mb"
    with resources.limits(file_mb=64):  # raised: the padding is only comments
        assert load_robot(robot_copy).dof == 2


def test_many_links_are_refused_before_urdfdom_parses_them(robot_copy):
    """6,000 extra links (each welded by a fixed joint) make 12,000 more frames:
    refused by the 'frames' limit after lxml counted them, before urdfdom's parse
    (superlinear: about 10 s for 16,000 links)."""
    urdf = robot_copy / "robot.urdf"
    extra = "".join(f'<link name="x{i}"/><joint name="xj{i}" type="fixed"><parent link="base"/>'
                    f'<child link="x{i}"/></joint>' for i in range(6000))
    urdf.write_text(urdf.read_text().replace("</robot>", extra + "</robot>"))
    start = time.process_time()  # CPU time: the machine's load does not count
    with pytest.raises(ResourceLimitError, match="frames") as e:
        load_robot(robot_copy)
    assert time.process_time() - start < 3
    assert e.value.needed > 12000 and e.value.allowed == 5000


def test_generated_3rrr_with_500_pivots_is_refused_before_allocating(tmp_path, capsys):
    pivots = json.dumps([[0.3 * math.cos(2 * math.pi * k / 500), 0.3 * math.sin(2 * math.pi * k / 500)]
                         for k in range(500)])
    start = time.process_time()  # CPU time: the machine's load does not count
    code, err = run(capsys, "generate", "3rrr", "-o", tmp_path / "g", "--pivots", pivots)
    assert code == 2 and "1002 joints, more than allowed" in err and "--limit joints=" in err
    code, err = run(capsys, "generate", "3rrr", "-o", tmp_path / "g", "--pivots", pivots,
                    "--limit", "joints=1e5")
    assert code == 2 and "would need about 211 GB of memory" in err and "memory_gb" in err
    assert time.process_time() - start < 5 and not (tmp_path / "g").exists()


def test_the_memory_estimate_of_pinocchio_data_bounds_the_measured_size():
    """createData of a 120-dof branching model, measured by its resident memory, is
    below the estimate (which then refuses only what would not fit)."""
    import gc
    import resource as res_mod

    import pinocchio as pin
    model = pin.Model()
    for i in range(120):
        jid = model.addJoint(0 if i % 2 == 0 else i, pin.JointModelRZ(),
                             pin.SE3(np.eye(3), np.array([0.1, 0, 0])), f"j{i}")
        model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    gc.collect()
    before = res_mod.getrusage(res_mod.RUSAGE_SELF).ru_maxrss * 1024
    datas = [model.createData() for _ in range(resources.PIN_DATAS)]
    grown = res_mod.getrusage(res_mod.RUSAGE_SELF).ru_maxrss * 1024 - before
    assert len(datas) == resources.PIN_DATAS
    assert grown < resources.pinocchio_memory(model.nv, model.njoints)


def test_samples_in_memory_are_bounded_and_the_bound_can_be_raised(rrr):
    from parallel_dyn.dynamics.pipeline import inverse_dynamics
    spiral = reference_spiral(200)
    need = 200 * resources.robot_bytes_per_sample(rrr)
    with resources.limits(memory_gb=need / 2 / 1e9):
        with pytest.raises(ResourceLimitError, match="200 samples.*memory") as e:
            inverse_dynamics(rrr, spiral, "min-norm")
    assert e.value.limit == "memory_gb"
    with resources.limits(memory_gb=2 * need / 1e9):
        assert inverse_dynamics(rrr, spiral, "min-norm").tau.shape == (200, 3)
    with resources.limits(samples=100):
        with pytest.raises(ResourceLimitError, match="200 samples, more than allowed"):
            inverse_dynamics(rrr, spiral, "min-norm")


def test_simulation_steps_are_bounded(rrr):
    from parallel_dyn.simulation.simulate import simulate
    from parallel_dyn.simulation.torques import TorqueTable
    t = np.linspace(0.0, 0.5, 11)
    table = TorqueTable(t, np.zeros((11, 2)), ("A1", "A2"))
    with pytest.raises(ResourceLimitError, match=r"5e\+08 steps.*larger --dt") as e:
        simulate(rrr, table, actuation="non_redundant", dt=1e-9)
    assert e.value.limit == "steps"
    with resources.limits(steps=1e3):
        with pytest.raises(ResourceLimitError, match="5000 steps"):
            simulate(rrr, table, actuation="non_redundant", dt=1e-4)


def test_limits_are_validated_and_restored():
    before = resources.get_limit("steps")
    with pytest.raises(Exception, match="unknown resource limit 'step'"):
        resources.set_limits(step=5)
    with resources.limits(steps=42):
        assert resources.get_limit("steps") == 42
    assert resources.get_limit("steps") == before
    assert resources.parse_limit_option("memory-gb=16") == ("memory_gb", 16.0)
