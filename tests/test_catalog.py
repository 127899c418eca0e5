"""The catalog: every robot loads (or fails for its documented reason) and passes the
physics checks; ``parallel-dyn list`` and ``parallel-dyn check``.

Physics per entry: loop residual after assembly below 1e-10; the mass matrix and
RNEA agree (M a + h = rnea(q, v, a) to 1e-12 relative: a model whose joint
subtrees are not contiguous breaks Pinocchio's crba); K and J_task against central
finite differences of the loop residual and of the task error the solvers zero, and
both drifts (h = 1e-6: ~1e-8 expected, bound 1e-6; catalog.jacobian_errors);
inverse dynamics on a small actuated motion and the round trip through
``pin.forwardDynamics`` below 1e-8 relative.
"""
from __future__ import annotations

import json
import shutil

import numpy as np
import pinocchio as pin
import pytest
import yaml

from conftest import REQUIRE_THIRDPARTY_ENV, thirdparty_param
from parallel_dyn.importers.catalog import (GEPETTO_PREFIX, THIRDPARTY_ENV, actuated_motion, catalog,
                                  entries, jacobian_errors, load_entry, round_trip,
                                  start_configuration, thirdparty_dir, thirdparty_hint)
from parallel_dyn.cli import main
from parallel_dyn.importers.native import robots_dir
from parallel_dyn.errors import AssemblyError
from parallel_dyn.kinematics.solvers import loop_residual
from parallel_dyn.dynamics.pipeline import inverse_dynamics

pytestmark = pytest.mark.filterwarnings("ignore::parallel_dyn.importers.gepetto.ModelWarning")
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
    assert builtin <= names
    assert {"delta", "3rrr_platform", "4rrr_platform"} <= names
    if thirdparty_dir() is not None:  # every expected Gepetto robot is listed
        assert {GEPETTO_PREFIX + n for n in GEPETTO_ROBOTS} <= names
    for e in catalog():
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
                           *args], capture_output=True, text=True, env=env, timeout=300,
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
