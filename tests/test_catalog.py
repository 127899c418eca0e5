"""The catalog: every robot loads (or fails for its documented reason) and passes the
physics checks; ``parallel-dyn list`` and ``parallel-dyn check``.

Physics per entry: loop residual after assembly below 1e-10; the mass matrix and
RNEA agree (M a + h = rnea(q, v, a) to 1e-12 relative: a model whose joint
subtrees are not contiguous breaks Pinocchio's crba); K and J_task against central
finite differences of the loop residual and of the task error the solvers zero, and
both drifts (h = 1e-6: ~1e-8 expected, bound 1e-6; checks.jacobian_errors);
inverse dynamics on a small actuated motion and the round trip through
``pin.forwardDynamics`` below 1e-8 relative.
"""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pinocchio as pin
import pytest
import yaml

from conftest import REQUIRE_THIRDPARTY_ENV, thirdparty_param
from parallel_dyn.cli import main
from parallel_dyn.errors import AssemblyError, RobotDescriptionError, UnknownNameError
from parallel_dyn.importers import catalog_summaries, entries, load_entry, load_robot, native
from parallel_dyn.importers.catalog import GEPETTO_PREFIX, THIRDPARTY_ENV, thirdparty_dir, thirdparty_hint
from parallel_dyn.importers.search_path import ROBOTS_ENV, robots_dir
from parallel_dyn.studies.checks import (actuated_motion, jacobian_errors, round_trip,
                                         start_configuration)
from parallel_dyn.kinematics.solvers import loop_residual
from parallel_dyn.dynamics.pipeline import inverse_dynamics

pytestmark = pytest.mark.filterwarnings("ignore::parallel_dyn.importers.reduction.ModelWarning")
#: Entries that cannot load, and why (docs/robot-library.md).
KNOWN_FAILURES = {"gepetto/kangaroo_like": (AssemblyError, "cannot all be closed")}
#: The third-party robots the catalog must hold (docs/robot-library.md), and what
#: provides them: absent ones are skipped with that reason, not left out.
GEPETTO_ROBOTS = ("5bar_linkage_iso6d", "cassie_like", "digit_like", "disney_like",
                  "kangaroo_like", "robot_delta", "talos_like")
TP = thirdparty_dir()
THIRD_PARTY = {"cassie": "example-robot-data is not installed (pip install example-robot-data)",
               **{GEPETTO_PREFIX + n: thirdparty_hint() if TP is None else
                  f"example-parallel-robots at {TP} has no usable '{n}' folder"
                  for n in GEPETTO_ROBOTS}}
NAMES = [e.name for e in entries()]


def _params(names):
    """Catalog names as parameters: a third-party name absent here skips with its reason."""
    return [thirdparty_param(n, n in NAMES, f"{n}: {THIRD_PARTY[n]}") if n in THIRD_PARTY
            else n for n in names]


LOADABLE = _params([n for n in dict.fromkeys(NAMES + list(THIRD_PARTY))
                    if n not in KNOWN_FAILURES])


def test_catalog_covers_builtin_and_third_party():
    names = set(NAMES)
    builtin = {p.name for p in robots_dir().iterdir() if (p / "robot.yaml").is_file()}
    assert builtin - set(THIRD_PARTY) <= names  # cassie: when example-robot-data is there
    assert {"delta", "3rrr_platform", "4rrr_platform"} <= names
    if thirdparty_dir() is not None:  # every expected Gepetto robot is listed
        assert {GEPETTO_PREFIX + n for n in GEPETTO_ROBOTS} <= names
    for e in catalog_summaries():
        if e["name"] in KNOWN_FAILURES:
            assert "error" in e
        else:
            assert "error" not in e, e
            assert e["dof"] >= 1 and e["loops"] >= 1 and e["actuation_sets"]


@pytest.mark.parametrize("name", _params(sorted(KNOWN_FAILURES)))
def test_known_failures_fail_for_their_reason(name):
    cls, text = KNOWN_FAILURES[name]
    with pytest.raises(cls, match=text):
        load_entry(name)


@pytest.fixture(scope="module")
def loaded():
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = load_entry(name)
        return cache[name]
    return get


@pytest.mark.parametrize("name", LOADABLE)
def test_entry_physics(name, loaded):
    robot = loaded(name)
    q = start_configuration(robot)
    assert np.abs(loop_residual(robot, q)).max() < 1e-10
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
    M = pin.crba(model, data, q).copy()
    M = np.triu(M) + np.triu(M, 1).T
    b = pin.rnea(model, data, q, v, a)
    assert np.abs(M @ a + pin.nle(model, data, q, v) - b).max() < 1e-12 * max(np.abs(b).max(), 1)
    motion = actuated_motion(robot, amplitude=0.03, samples=7)
    err = jacobian_errors(robot, motion.q[3], motion.v[3])
    set_name = robot.actuation_name("non_redundant")
    res = inverse_dynamics(robot, motion, "non-redundant", actuation=set_name)
    rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
    assert rt.acceleration < 1e-8 and rt.loop_forces < 1e-8, rt
    bad = {k: v for k, v in err.items() if not v < (1e-10 if k == "task_zero" else 1e-6)}
    assert not bad, err


def test_jacobian_check_sees_a_wrong_task_jacobian_or_drift(monkeypatch):
    """The check differentiates the task error the solvers zero, not Pinocchio's frame
    pose: a task Jacobian 1% off, or a task drift 1% off, is caught."""
    robot = load_entry("5bar")  # its task frame, a chain's tip, has a non-zero drift
    motion = actuated_motion(robot, amplitude=0.03, samples=3)
    q, v = motion.q[1], motion.v[1]
    good = jacobian_errors(robot, q, v)
    assert max(good.values()) < 1e-6, good
    jacobian_batch = robot.task.jacobian_batch
    monkeypatch.setattr(robot.task, "jacobian_batch", lambda fb: 1.01 * jacobian_batch(fb))
    assert jacobian_errors(robot, q, v)["task"] > 1e-3
    monkeypatch.undo()
    drift = robot.task.drift
    monkeypatch.setattr(robot.task, "drift", lambda m, d: 1.01 * drift(m, d))
    err = jacobian_errors(robot, q, v)
    assert np.abs(drift(robot.model, robot.data)).max() > 0
    assert err["task_drift"] > 1e-3 and err["task"] < 1e-6


def test_cli_list_text_and_json(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    for name in NAMES:
        assert name in text
    for name in KNOWN_FAILURES:
        if name in NAMES:
            assert f"{name}" in text and "fails to load" in text
    assert main(["list", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [e["name"] for e in data] == NAMES
    delta = next(e for e in data if e["name"] == "delta")
    assert delta["dof"] == 3 and delta["loops"] == 6 and delta["constraint_rows"] == 18
    kinds = {e["name"]: e["kind"] for e in data}
    assert {kinds[n] for n in NAMES if n.startswith(GEPETTO_PREFIX)} <= {"gepetto"}
    if "cassie" in kinds:  # robots/cassie/robot.yaml names example-robot-data's file
        cassie = next(e for e in data if e["name"] == "cassie")
        assert cassie["kind"] == "sdf" and cassie["path"].endswith("cassie_v2.sdf")
        assert cassie["dof"] == 10 and cassie["actuation_sets"]["motors"][0] == "left-roll-op"
        assert NAMES.index("cassie") > max(NAMES.index(n) for n, k in kinds.items()
                                           if k == "builtin")


def test_cli_check_valid_robot(capsys):
    assert main(["check", "3rrr_platform"]) == 0
    out = capsys.readouterr().out
    assert "valid; dof 3" in out and "round trip" in out


def test_cli_check_unknown_path_is_a_user_error(capsys):
    assert main(["check", "no_such_robot"]) == 2
    err = capsys.readouterr().err
    assert "unknown robot 'no_such_robot'" in err and "3rrr" in err


@pytest.mark.parametrize("failing", _params(sorted(KNOWN_FAILURES)))
def test_cli_check_exit_status_of_a_failing_robot(capsys, failing):
    """3: the robot has problems (the check ran, its verdict is negative)."""
    assert main(["check", failing, "--no-physics"]) == 3
    assert "1 problem(s)" in capsys.readouterr().err


def _bad_copy(tmp_path, name, edit):
    folder = tmp_path / name
    shutil.copytree(robots_dir() / "3rrr", folder)
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    edit(spec)
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))
    return folder


def test_cli_check_lists_every_problem(tmp_path, capsys):
    def loops(spec):
        spec["loops"][0]["type"] = "hinge"
        spec["loops"][1]["frame_b"] = "distal2"
        spec["end_effector"]["coordinates"] = ["x", "q"]
    folder = _bad_copy(tmp_path, "loops", loops)
    assert main(["check", str(folder)]) == 3
    err = capsys.readouterr().err
    assert "3 problem(s)" in err
    assert "unknown closure type 'hinge'; valid types: planar_point, point, revolute, frame" in err
    assert "are on the same body" in err
    assert "unknown coordinate(s) ['q']; the frame has: x, y, z, rx, ry, rz" in err
    assert "checked once every loop is valid" in err

    def actuation(spec):
        spec["actuation"] = {"redundant": ["A1", "A2", "A3"], "one": ["A1"]}
        spec["end_effector"]["coordinates"] = ["x", "q"]
    folder = _bad_copy(tmp_path, "actuation", actuation)
    assert main(["check", str(folder)]) == 3
    err = capsys.readouterr().err
    assert "2 problem(s)" in err
    assert "actuation set 'one' has 1 actuators, fewer than the mobility 2" in err
    assert "unknown coordinate(s) ['q']" in err


@pytest.mark.thirdparty
def test_cli_check_gepetto_folder(tmp_path, capsys):
    tp = TP
    if tp is None:
        pytest.skip(thirdparty_hint())
    shutil.copy(tp / "robot_delta" / "robot.urdf", tmp_path / "robot.urdf")
    spec = yaml.safe_load((tp / "robot_delta" / "robot.yaml").read_text())
    spec["type"] = ["6d", "2d", "6d"]
    spec["name_mot"] = ["mot1_rod1", "nope"]
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(spec))
    assert main(["check", str(tmp_path)]) == 3
    err = capsys.readouterr().err
    assert "unknown closure type '2d'; valid types: 3d, 3D, 6d, 6D" in err
    assert "name_mot: unknown joint 'nope'" in err


def _run_pytest(env_update, *args):
    import os
    import subprocess
    import sys
    env = {**os.environ, **env_update}
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           *args], capture_output=True, text=True, env=env, timeout=1800,
                          cwd=robots_dir().resolve().parent)


def test_missing_third_party_skips_visibly_and_fails_when_required(tmp_path):
    """Without the Gepetto folder the third-party parameters are skipped with the reason
    (not dropped); with $PARALLEL_DYN_REQUIRE_THIRDPARTY=1 (as in CI) the run fails."""
    absent = {THIRDPARTY_ENV: str(tmp_path / "no_such_folder"), REQUIRE_THIRDPARTY_ENV: ""}
    selection = ["tests/test_catalog.py", "-k", "known_failures", "-rs"]
    r = _run_pytest(absent, *selection)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 skipped" in r.stdout and "example-parallel-robots not found" in r.stdout
    r = _run_pytest({**absent, REQUIRE_THIRDPARTY_ENV: "1"}, *selection)
    assert r.returncode != 0
    assert "third-party models are missing" in r.stdout + r.stderr
    if TP is None:
        return
    # the folder is there but one robot is not: its skip becomes a failure when required
    partial = tmp_path / "robots"
    partial.mkdir()
    (partial / "robot_delta").symlink_to(TP / "robot_delta", target_is_directory=True)
    r = _run_pytest({THIRDPARTY_ENV: str(partial), REQUIRE_THIRDPARTY_ENV: "1"}, *selection)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "1 error" in r.stdout and "this third-party test was skipped" in r.stdout
    assert "has no usable 'kangaroo_like' folder" in r.stdout


# -- the one loader, and robot folders it refuses -------------------------------------------

def test_loader_accepts_a_name_a_folder_and_its_robot_yaml():
    by_name = load_robot("5bar")
    for source in (robots_dir() / "5bar", robots_dir() / "5bar" / "robot.yaml",
                   str(robots_dir() / "5bar")):
        robot = load_robot(source)
        assert robot.summary() == by_name.summary()
        np.testing.assert_array_equal(robot.working_mode().q_guess, by_name.working_mode().q_guess)
    with pytest.raises(UnknownNameError, match=r"unknown robot 'no_such'.*3rrr.*5bar"):
        load_robot("no_such")


def _urdf_only(tmp_path):
    folder = tmp_path / "tree_only"
    folder.mkdir()
    shutil.copy(robots_dir() / "3rrr" / "robot.urdf", folder / "robot.urdf")
    return folder


def test_folder_without_robot_yaml_or_bare_urdf_is_told_what_to_add(tmp_path, capsys):
    """Not a raw file error: what is missing, what to write, where it is documented."""
    folder = _urdf_only(tmp_path)
    for load in (load_robot, native.load_robot):
        with pytest.raises(RobotDescriptionError) as exc:
            load(folder)
        text = str(exc.value)
        assert "no robot.yaml (it holds robot.urdf)" in text
        for what in ("loops", "actuation", "end_effector", "docs/robot-format.md"):
            assert what in text, text
        with pytest.raises(RobotDescriptionError) as exc:
            load(folder / "robot.urdf")
        text = str(exc.value)
        assert "robot.urdf is a bare URDF" in text and "docs/robot-format.md" in text
        assert "end_effector" in text
    assert main(["check", str(folder)]) == 3
    err = capsys.readouterr().err
    assert "1 problem(s)" in err and "no robot.yaml" in err and "Traceback" not in err
    assert main(["check", str(folder / "robot.urdf")]) == 3
    assert "bare URDF" in capsys.readouterr().err
    (folder / "notes.txt").write_text("not a robot")
    with pytest.raises(RobotDescriptionError, match="'notes.txt' is not a robot description"):
        load_robot(folder / "notes.txt")


def test_native_reader_refuses_other_formats(tmp_path):
    """importers.native reads schema 1 only and points to the loader for the rest."""
    folder = tmp_path / "sdf_robot"
    folder.mkdir()
    (folder / "robot.yaml").write_text(yaml.safe_dump({"sdf": "model.sdf"}))
    with pytest.raises(RobotDescriptionError, match="describes a sdf robot.*importers.load_robot"):
        native.load_robot(folder)
    with pytest.raises(RobotDescriptionError, match="the SDF file 'model.sdf' named in robot.yaml"):
        load_robot(folder)


def test_robot_search_path_adds_to_the_builtin_robots(tmp_path, monkeypatch):
    """$PARALLEL_DYN_ROBOTS (os.pathsep-separated) adds folders; built-ins stay, and a
    built-in name is not shadowed by a folder of the same name."""
    first, second = tmp_path / "first", tmp_path / "second"
    for d in (first, second):
        d.mkdir()
    shutil.copytree(robots_dir() / "5bar", first / "my_5bar")
    shutil.copytree(robots_dir() / "3rrr", second / "my_3rrr")
    shutil.copytree(robots_dir() / "3rrr", first / "5bar")  # same name as a built-in
    monkeypatch.setenv(ROBOTS_ENV, f"{first}{os.pathsep}{second}{os.pathsep}")
    names = [e.name for e in entries()]
    assert set(NAMES) <= set(names)  # every built-in (and third-party) robot is still there
    assert {"my_5bar", "my_3rrr"} <= set(names) and names.count("5bar") == 1
    assert load_robot("my_3rrr").dof == 2 and load_robot("my_3rrr").loops.rows == 6
    assert load_robot("5bar").folder == robots_dir() / "5bar"
    assert native.load_robot("my_5bar").folder == first / "my_5bar"
    with pytest.raises(UnknownNameError, match="my_3rrr"):
        load_robot("my_4rrr")
