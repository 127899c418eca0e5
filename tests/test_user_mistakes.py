"""Every user mistake reachable from the command line ends in one message and exit 2
(issue 9, parts 6 and 7): no traceback from MuJoCo, OverflowError, LinAlgError or
MemoryError; YAML duplicate keys and alias bombs, CSV duplicate columns and byte-order
marks, negative numbers in scientific notation, bad output paths before the work.

Most cases run ``parallel_dyn.cli.main([...])`` in this process (the same code path as
the program, without the supervising child process); a few run the real program.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from parallel_dyn.cli import main
from parallel_dyn.errors import RobotDescriptionError, TrajectoryError
from parallel_dyn.importers.native import load_robot, robots_dir
from parallel_dyn.trajectories.base import TaskTrajectory, load_trajectory_csv


def run(capsys, *args) -> tuple[int, str]:
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


@pytest.fixture
def robot_copy(tmp_path):
    dst = tmp_path / "robot"
    shutil.copytree(robots_dir() / "3rrr", dst)
    return dst


# -- MJCF that MuJoCo refuses -------------------------------------------------------------------

@pytest.fixture(scope="module")
def good_mjcf():
    pytest.importorskip("mujoco")
    from test_mjcf_import import five_bar_xml
    return five_bar_xml()


MJCF_MISTAKES = {
    "repeated name": (lambda g: g.replace('<body name="proximal2"', '<body name="proximal1"'),
                      "repeated name 'proximal1'"),
    "missing mesh": (lambda g: g.replace('<site name="tip1"/>', '<site name="tip1"/><geom '
                                         'type="mesh" mesh="m1"/>').replace(
        "<worldbody>", '<asset><mesh name="m1" file="nothere.stl"/></asset><worldbody>'),
        "nothere.stl"),
    "zero quaternion": (lambda g: g.replace('<body name="distal1" pos="0.2 0 0">',
                                            '<body name="distal1" pos="0.2 0 0" quat="0 0 0 0">'),
                        "zero quaternion"),
    "unknown actuator target": (lambda g: g.replace('<motor joint="A2"/>', '<motor joint="A9"/>'),
                                "'A9'"),
    "self weld": (lambda g: g.replace('<connect name="C" site1="tip1" site2="tip2"/>',
                                      '<connect name="C" site1="tip1" site2="tip2"/><weld '
                                      'name="W" body1="distal1" body2="distal1"/>'), "'distal1'"),
    "absurd mass": (lambda g: g.replace('mass="0.02"', 'mass="1e300"'), "plausible magnitude"),
}


@pytest.mark.parametrize("case", MJCF_MISTAKES)
def test_mjcf_mistakes_are_one_message(tmp_path, capsys, good_mjcf, case):
    edit, expected = MJCF_MISTAKES[case]
    xml = tmp_path / "robot.xml"
    xml.write_text(edit(good_mjcf))
    code, err = run(capsys, "inverse-dynamics", xml, "--trajectory", "spiral",
                    "--distribution", "non-redundant", "-o", tmp_path / "out")
    assert code == 2 and expected in err and err.count("\n") <= 3, err
    assert not (tmp_path / "out").exists()


# -- overflow, singular inertia, memory ---------------------------------------------------------

@pytest.mark.parametrize("option, value, expected", [
    ("--l1", "1e308", "l1 is 1e+308, beyond the plausible magnitude of a length"),
    ("--density", "1e300", "density is 1e+300"),
    ("--mass", "1e30", "beyond the plausible magnitude of a mass"),
    ("--pivots", "[[0,0],[1,0],[0,1e308]]", "pivots[2][1]"),
])
def test_generate_refuses_absurd_parameters(tmp_path, capsys, option, value, expected):
    code, err = run(capsys, "generate", "3rrr", "-o", tmp_path / "g", option, value)
    assert code == 2 and expected in err
    assert not (tmp_path / "g").exists() and list(tmp_path.iterdir()) == []


def test_analytic_lengths_and_gravity_of_1e308_are_refused_in_robot_yaml(robot_copy):
    spec = yaml.safe_load((robot_copy / "robot.yaml").read_text())
    spec["analytic_ik"]["chains"][0]["l1"] = 1e308
    spec["gravity"] = [0, 0, -1e300]
    (robot_copy / "robot.yaml").write_text(yaml.safe_dump(spec))
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(robot_copy)
    text = "\n".join(err.value.problems)
    assert "'l1' must be a positive length of at most 1e4 m" in text and "'gravity'" in text


def test_infinite_inertia_in_a_urdf_is_refused(robot_copy, capsys, tmp_path):
    urdf = robot_copy / "robot.urdf"
    urdf.write_text(urdf.read_text().replace('izz="0.00013074105600000002"', 'izz="inf"', 1))
    code, err = run(capsys, "inverse-dynamics", robot_copy, "--trajectory", "spiral",
                    "--distribution", "min-norm", "-o", tmp_path / "o")
    assert code == 2 and "izz" in err and "finite" in err


def test_tiny_dt_and_dev_zero_are_refused_before_the_work(tmp_path, capsys, spiral):
    from parallel_dyn.report.tables import write_csv
    torques = tmp_path / "torques.csv"
    t = spiral.t
    write_csv(torques, ["t", "A1", "A2"], np.column_stack([t, 0 * t, 0 * t]))
    start = time.process_time()  # CPU time: the machine's load does not count
    code, err = run(capsys, "simulate", "3rrr", "--torques", torques, "--dt", "1e-9",
                    "-o", tmp_path / "s")
    assert code == 2 and "steps" in err and "--limit steps=" in err
    code, err = run(capsys, "inverse-dynamics", "3rrr", "--trajectory", "/dev/zero",
                    "--distribution", "min-norm", "-o", tmp_path / "z")
    assert code == 2 and "/dev/zero" in err
    assert time.process_time() - start < 20


def test_too_many_samples_is_refused_with_the_option_to_raise_it(capsys, tmp_path):
    code, err = run(capsys, "paper", "-o", tmp_path / "p", "--samples", "5000000",
                    "--no-verification")
    assert code == 2 and "5000000 samples" in err and "--limit samples=" in err


# -- YAML ---------------------------------------------------------------------------------------

def test_duplicate_yaml_key_is_refused_naming_key_and_lines(robot_copy):
    text = (robot_copy / "robot.yaml").read_text()
    text = text.replace("  non_redundant: [A1, A2]\n", "  non_redundant: [A1, A2]\n  redundant: [A1, A3]\n")
    (robot_copy / "robot.yaml").write_text(text)
    first = text.splitlines().index("  redundant: [A1, A2, A3]") + 1
    with pytest.raises(RobotDescriptionError,
                       match=rf"robot.yaml:{first + 2}: the key 'redundant' is given twice in one "
                             rf"mapping \(first at line {first}\)"):
        load_robot(robot_copy)


def test_yaml_alias_bomb_is_refused_quickly(robot_copy):
    bomb = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 10) + "]\n"
        for i in range(8))
    assert len(bomb) < 1000
    (robot_copy / "robot.yaml").write_text(bomb + (robot_copy / "robot.yaml").read_text())
    start = time.process_time()  # CPU time: the machine's load does not count
    with pytest.raises(RobotDescriptionError, match="alias"):
        load_robot(robot_copy)
    assert time.process_time() - start < 2


def test_yaml_byte_order_mark_and_deep_nesting(robot_copy):
    path = robot_copy / "robot.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert load_robot(robot_copy).dof == 2
    path.write_text("a: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(RobotDescriptionError, match="nested too deeply|YAML"):
        load_robot(robot_copy)


# -- CSV ----------------------------------------------------------------------------------------

def test_csv_duplicate_column_is_refused_and_a_bom_stripped(tmp_path):
    f = tmp_path / "traj.csv"
    f.write_text("t,x,y,vx,vy,ax,ay,x\n0,0,0,0,0,0,0,1\n0.1,0,0,0,0,0,0,1\n")
    with pytest.raises(TrajectoryError, match=r"line 1: column\(s\) \['x'\] appear more than "
                                              r"once \(column 'x' at positions 2, 8\)"):
        load_trajectory_csv(f, ("x", "y"))
    f.write_bytes(b"\xef\xbb\xbft,x,y,vx,vy,ax,ay\n0,0,0,0,0,0,0\n0.1,0.001,0,0,0,0,0\n")
    traj = load_trajectory_csv(f, ("x", "y"))
    assert traj.x[1, 0] == 0.001


def test_absurd_velocities_are_a_trajectory_error_not_a_qp_failure():
    t = np.array([0.0, 0.1])
    with pytest.raises(TrajectoryError, match=r"x_dot\[0\] is 1e\+300, beyond the plausible"):
        TaskTrajectory(t, np.zeros((2, 2)), np.array([[0.0, 0], [1e300, 0]]), np.zeros((2, 2)))


# -- options and output paths -------------------------------------------------------------------

def test_negative_scientific_notation_in_every_numeric_option(tmp_path, capsys):
    from parallel_dyn.cli import build_parser
    parser = build_parser()
    a = parser.parse_args(["workspace", "3rrr", "-o", "w", "--u-range", "-1e-1", "0.1",
                           "--v-range", "-2.5E-2", "+1e-1"])
    assert a.u_range == [-0.1, 0.1] and a.v_range == [-0.025, 0.1]
    a = parser.parse_args(["simulate", "3rrr", "--torques", "t.csv", "-o", "s", "--t-end", "-1e-3"])
    assert a.t_end == -1e-3
    code, _ = run(capsys, "workspace", "3rrr", "-o", tmp_path / "ws", "--resolution", "5",
                  "--u-range", "-1e-1", "1e-1", "--v-range", "-1e-1", "1e-1")
    assert code == 0


def _children_cpu() -> float:
    """CPU seconds of this process's finished children (user + system): unlike the wall
    clock, not stretched by other work on the machine."""
    import resource
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def test_output_paths_are_checked_before_the_work(tmp_path):
    """The real program: a 300-character name and an unwritable place fail at once."""
    for out in (tmp_path / ("n" * 300), Path("/proc/parallel_dyn_out")):
        before = _children_cpu()
        r = subprocess.run([sys.executable, "-m", "parallel_dyn", "paper", "-o", str(out)],
                           capture_output=True, text=True, timeout=1800)
        assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1
        assert _children_cpu() - before < 15  # CPU s; the paper study itself takes far longer


def test_limit_option_is_validated(capsys, tmp_path):
    code, err = run(capsys, "generate", "3rrr", "-o", tmp_path / "g", "--limit", "bogus=1")
    assert code == 2 and "NAME one of" in err
    code, err = run(capsys, "generate", "3rrr", "-o", tmp_path / "g", "--limit", "steps=-1")
    assert code == 2 and "positive" in err
