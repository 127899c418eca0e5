"""Every door guarded (issue 18, parts 1, 2, 3, 8): the outputs of every command, the
documents every command reads, the controller's solvers, the messages, the live view's
signals and the API's errors. Each test reproduces a case a hostile user found."""
from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

import parallel_dyn as pd
from parallel_dyn.errors import (InvalidArgumentError, ParallelDynError, ResourceLimitError,
                                 RobotDescriptionError, TrajectoryError)
from parallel_dyn.importers.native import robots_dir
from parallel_dyn.studies.bench.manifest import ManifestError, load_manifest
from parallel_dyn.studies.design.manifest import load_study
from parallel_dyn.studies.design.study import StudyError


def cli(*args, cwd=None, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=cwd,
                          env=None if env is None else {**os.environ, **env})


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# -- part 1: one output guard for every command -------------------------------------------

def test_export_mjcf_refuses_an_existing_file_without_force(tmp_path):
    out = tmp_path / "mine.xml"
    out.write_text("<mujoco>my own model</mujoco>")
    r = cli("export-mjcf", "3rrr", "-o", out)
    assert r.returncode == 2 and "the file exists; give --force" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and out.read_text() == "<mujoco>my own model</mujoco>"
    r = cli("export-mjcf", "3rrr", "-o", out, "--force")
    assert r.returncode == 0, r.stderr
    assert out.read_text().startswith("<mujoco")


def test_export_mjcf_never_writes_over_the_robots_own_files(tmp_path):
    """Not even with --force: a robot folder belongs to its robot; an MJCF robot's file is
    its input."""
    folder = tmp_path / "r3"
    shutil.copytree(robots_dir() / "3rrr", folder)
    first = cli("export-mjcf", folder, "-o", tmp_path / "r3.xml")
    assert first.returncode == 0, first.stderr
    before = snapshot(tmp_path)
    for robot, target in ((folder, folder / "robot.xml"), (folder, folder / "robot.yaml.xml"),
                          (tmp_path / "r3.xml", tmp_path / "r3.xml")):
        r = cli("export-mjcf", robot, "-o", target, "--force")
        assert r.returncode == 2 and "never written over, even with --force" in r.stderr, r.stderr
    assert snapshot(tmp_path) == before


def test_an_output_folder_holding_the_commands_input_is_refused_before_it_is_touched(tmp_path):
    """A suite's manifest inside an earlier output of that suite (its suite.yaml): the
    input is known before the folder is replaced, and nothing there changes."""
    m = tmp_path / "m.yaml"
    m.write_text(yaml.safe_dump({"robots": ["3rrr"], "trajectories": ["circle:samples=20"],
                                 "distributions": ["min-norm"]}))
    out = tmp_path / "out"
    assert cli("bench", m, "-o", out, "--no-report").returncode == 0
    before = snapshot(out)
    r = cli("bench", out / "suite.yaml", "-o", out, "--fresh", "--no-report")
    assert r.returncode == 2 and "contains the input" in r.stderr, r.stderr
    assert snapshot(out) == before


# -- part 2: one input validation for every document --------------------------------------

BOMB = ("a: &a [x, x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
        "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
        "e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]\nf: [*e, *e, *e, *e, *e, *e, *e, *e, *e, *e]\n")


@pytest.mark.parametrize("text, match", [
    ("robots: [3rrr]\nsamples: [20]\nsamples: [40]\n", "'samples' is given twice"),
    ("robots: [3rrr]\n" + BOMB, "alias bomb"),
    ("robots: [3rrr]\nlimits: [{peak_fraction: 0_0.5}]\n", "written with an underscore"),
    ("robots: [3rrr]\nrepeats: 1:30\n", "base 60"),
    ("robots: [3rrr]\nsamples: [2000000]\n", "'samples' limit"),
    ("robots: [3rrr]\ntrajectories: [{builder: circle, samples: 1000000000}]\n", "'samples' limit"),
    ("robots: [3rrr]\n" + "x: " + "[" * 1000 + "]" * 1000 + "\n", "nested too deeply|unknown key"),
])
def test_manifests_are_read_by_the_strict_yaml_reader_with_the_limits(tmp_path, text, match):
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(ManifestError, match=match):
        load_manifest(path)
    r = cli("bench", path, "-o", tmp_path / "out")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()  # nothing started


def test_a_manifest_lists_all_its_problems_at_once(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("robots: [3rrr, nosuch]\nsamples: [3000000]\nrepeats: 0\n")
    with pytest.raises(ManifestError) as err:
        load_manifest(path)
    assert len(err.value.problems) == 3, err.value.problems


def test_the_memory_estimate_of_a_run_is_checked_before_any_run(tmp_path):
    """Within the samples limit, but beyond the memory this computation may plan to use."""
    from parallel_dyn import resources
    from parallel_dyn.studies.bench.plan import plan
    path = tmp_path / "m.yaml"
    path.write_text("robots: [3rrr]\ntrajectories: [circle]\nsamples: [900000]\n"
                    "distributions: [min-norm]\n")
    suite = load_manifest(path)
    with resources.limits(memory_gb=0.5), pytest.raises(ManifestError, match="memory_gb"):
        plan(suite)


STUDY = """schema: 1
family: 3rrr
parameters:
  vary:
    l1: [0.2, 0.3]
motion:
  trajectory: {type: spiral, samples: 50}
objectives: [peak_torque]
search: {method: random, samples: 2}
report: {best: 1, workspace_resolution: 11}
"""


@pytest.mark.parametrize("edit, match", [
    (("family: 3rrr", "family: 3rrr\nfamily: 5bar"), "'family' is given twice"),
    (("l1: [0.2, 0.3]", "l1: [0.2, 1e300]"), "plausible magnitude of a length"),
    (("samples: 50}", "samples: 1000000000}"), "'samples' limit"),
    (("samples: 2}", "samples: 2000000}"), "designs; at most"),
    (("l1: [0.2, 0.3]", "l1: [0_0.2, 0.3]"), "underscore"),
    (("l1: [0.2, 0.3]", "l1: ['0_0.2', 0.3]"), "finite numbers"),
    (("schema: 1", "schema: 1\n" + BOMB), "alias bomb"),
])
def test_design_studies_are_read_by_the_same_reader_and_limits(tmp_path, edit, match):
    path = tmp_path / "s.yaml"
    path.write_text(STUDY.replace(*edit))
    with pytest.raises(StudyError, match=match):
        load_study(path)


def test_a_robot_yaml_number_with_an_underscore_is_refused(tmp_path):
    folder = tmp_path / "r"
    shutil.copytree(robots_dir() / "5bar", folder)
    text = (folder / "robot.yaml").read_text()
    (folder / "robot.yaml").write_text(text + "\nextra_number: 0_0.0\n")
    with pytest.raises(RobotDescriptionError, match="underscore"):
        pd.load_robot(folder)


def test_csv_and_command_line_numbers_with_underscores_are_refused(tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("t,x,vx,ax\n0,0.0,0,0\n0_0.5,0.001,0,0\n1,0.002,0,0\n")
    with pytest.raises(TrajectoryError, match="written with '_'"):
        pd.load_trajectory_csv(csv)
    with pytest.raises(TrajectoryError, match="written with '_'"):
        from parallel_dyn.trajectories.spec import parse_spec
        parse_spec("circle:size=0_0.2")
    r = cli("export-mjcf", "3rrr", "-o", tmp_path / "a.xml", "--timestep", "0_0.1")
    assert r.returncode == 2 and "written with '_'" in r.stderr


# -- part 3: the controller's solvers are bounded ------------------------------------------

CONTROLLER_SCRIPT = """
import json, numpy as np, parallel_dyn as pd
from parallel_dyn.trajectories.base import reference_spiral
robot = pd.load_robot("3rrr")
traj = reference_spiral(25)
out = {}
from parallel_dyn import kernels
for backend in ("compiled", "python") if kernels.compiled_or_none() is not None else ("python",):
    for mag in (1e8, 1e10, 1e12, 1e15, 1e300):
        for path in ("task", "joints"):
            ctl = pd.InverseDynamicsController(robot, "min-force", backend=backend)
            ctl(traj.x[5], traj.x_dot[5], traj.x_ddot[5])
            try:
                if path == "task":
                    ctl(traj.x[5], traj.x_dot[5], np.full(2, mag))
                else:
                    ctl.from_joints(ctl.q.copy(), ctl.v.copy(), np.full(robot.model.nv, mag))
                out[f"{backend} {path} {mag:g}"] = "returned"
            except pd.ParallelDynError as exc:
                out[f"{backend} {path} {mag:g}"] = type(exc).__name__ + ": " + str(exc)[:200]
print(json.dumps(out))
"""


def test_absurd_accelerations_end_in_an_error_naming_the_input_on_both_backends():
    """1e12 and above never returned (ProxSuite iterating on the infeasibility diagnosis
    or the bound QP without end): now bounded. In a child process, so that a hang is a
    failure, not a stuck test run."""
    from parallel_dyn import kernels
    r = subprocess.run([sys.executable, "-c", CONTROLLER_SCRIPT], capture_output=True,
                       text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    backends = ("compiled", "python") if kernels.compiled_or_none() is not None else ("python",)
    for backend in backends:
        for path in ("task", "joints"):
            for mag in ("1e+08", "1e+10", "1e+12", "1e+15"):
                assert out[f"{backend} {path} {mag}"].startswith(("InfeasibleLimitsError",
                                                                  "InvalidArgumentError"))
            name = "xdd" if path == "task" else "a"
            assert out[f"{backend} {path} 1e+12"].startswith("InvalidArgumentError"), out
            assert f"{name} holds 1e+12, beyond the plausible magnitude of an acceleration" in \
                out[f"{backend} {path} 1e+12"]
            assert "1e+10" in out[f"{backend} {path} 1e+300"]  # the bound named


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_the_scaled_infeasibility_diagnosis_names_the_exact_excess(backend):
    """The diagnosis now runs in scaled units: on a square actuation set the torques are
    unique, so the excess it names must be |tau_j| - limit of those torques, computed
    here independently by the same controller with limits out of reach."""
    from parallel_dyn import kernels
    from parallel_dyn.errors import InfeasibleLimitsError
    if backend == "compiled" and kernels.compiled_or_none() is None:
        pytest.skip("compiled kernels not built")
    traj = pd.reference_spiral(25)
    k, xdd = 5, np.array([3e9, -1e9])
    free = pd.InverseDynamicsController(rrr, "non-redundant", backend=backend,
                                        limits={j: (-1e12, 1e12) for j in
                                                rrr.actuation("non_redundant")})
    free(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
    tau = free(traj.x[k], traj.x_dot[k], xdd)[0].copy()
    lim = pd.InverseDynamicsController(rrr, "non-redundant", backend=backend,
                                       limits={j: (-1000.0, 1000.0) for j in
                                               rrr.actuation("non_redundant")})
    lim(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
    with pytest.raises(InfeasibleLimitsError) as err:
        lim(traj.x[k], traj.x_dot[k], xdd)
    over = np.abs(tau) - 1000.0
    j = int(np.argmax(over))
    assert err.value.joint == rrr.actuation("non_redundant")[j]
    assert err.value.excess == pytest.approx(over[j], rel=1e-6)


# -- part 8: messages name the real cause -------------------------------------------------

def _circle(n=50):
    t = np.linspace(0, 1, n)
    w = 2 * np.pi
    x, y = 0.02 * np.cos(w * t), 0.02 * np.sin(w * t)
    return t, x, y, -w * y, w * x, -w * w * x, -w * w * y


def test_a_jump_in_the_samples_is_named_a_jump(tmp_path):
    t, x, y, vx, vy, ax, ay = _circle()
    x = x.copy()
    x[25] = 5.0
    path = tmp_path / "jump.csv"
    np.savetxt(path, np.c_[t, x, y, vx, vy, ax, ay], delimiter=",",
               header="t,x,y,vx,vy,ax,ay", comments="")
    from parallel_dyn.trajectories.files import load_trajectory_file
    with pytest.raises(TrajectoryError, match=r"positions jump between samples 24 and 25") as err:
        load_trajectory_file(path, ("x", "y"), derivatives="check")
    assert "too few samples" not in str(err.value)
    r = cli("inverse-dynamics", "3rrr", "--trajectory", path, "--distribution", "min-norm",
            "-o", tmp_path / "out")
    assert r.returncode == 2 and "jump between samples 24 and 25" in r.stderr


@pytest.mark.parametrize("n", [21, 50, 200])
def test_a_constant_pose_with_exact_zero_derivatives_is_accepted(tmp_path, n):
    """Nothing moves and the file says so: a valid (static) trajectory, whose torques
    hold the robot against gravity: the same as the same pose given without derivatives."""
    t = np.linspace(0, 1, n)
    z = np.zeros(n)
    path = tmp_path / "still.csv"
    np.savetxt(path, np.c_[t, z + 0.01, z - 0.02, z, z, z, z], delimiter=",",
               header="t,x,y,vx,vy,ax,ay", comments="")
    from parallel_dyn.trajectories.files import load_trajectory_file
    robot = pd.load_robot("3rrr")
    traj = load_trajectory_file(path, ("x", "y"), derivatives="check")
    assert np.all(traj.x_dot == 0) and np.all(traj.x_ddot == 0)
    res = pd.inverse_dynamics(robot, traj, "min-norm")
    assert np.ptp(res.tau, axis=0).max() <= 1e-12 * max(1.0, np.abs(res.tau).max())


def test_random_bytes_named_sdf_and_a_loop_free_sdf(tmp_path):
    rnd = tmp_path / "noise.sdf"
    rnd.write_bytes(bytes(np.random.default_rng(3).integers(0, 256, 3000, dtype=np.uint8)))
    r = cli("check", rnd)
    assert r.returncode in (2, 3) and "cannot read the SDF file" in r.stdout + r.stderr
    assert "names no actuated joints" not in r.stdout + r.stderr
    inertia = ("<inertial><mass>1</mass><inertia><ixx>0.1</ixx><iyy>0.1</iyy><izz>0.1</izz>"
               "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>")
    (tmp_path / "arm.sdf").write_text(
        f'<sdf version="1.6"><model name="arm"><link name="base">{inertia}</link>'
        f'<link name="l1"><pose>0 0 0.1 0 0 0</pose>{inertia}</link>'
        '<joint name="j1" type="revolute"><parent>base</parent><child>l1</child>'
        '<axis><xyz>0 0 1</xyz></axis></joint></model></sdf>')
    (tmp_path / "robot.yaml").write_text("name: arm\nsdf: arm.sdf\nactuation:\n  motors: [j1]\n")
    r = cli("check", tmp_path)
    assert "Traceback" not in r.stderr and r.returncode in (2, 3), r.stderr
    assert "no closed loop" in r.stdout + r.stderr


def test_an_unknown_robots_folder_is_refused(tmp_path):
    """Was ignored without a word; now one error naming the variable (cli.environment)."""
    for command in (("list",), ("info", "3rrr")):
        r = cli(*command, env={"PARALLEL_DYN_ROBOTS": str(tmp_path / "nosuch")})
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert r.stderr.count("PARALLEL_DYN_ROBOTS names") == 1, r.stderr  # once, not hidden
        assert "not a folder" in r.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="preexec_fn, /proc")
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_the_live_view_ends_on_sigint_even_when_started_in_the_background(sig, code):
    """A background job of a non-interactive shell inherits SIGINT ignored: the view then
    never ended on kill -INT (SIGKILL was needed)."""
    proc = subprocess.Popen([sys.executable, "-m", "parallel_dyn", "view", "3rrr"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(s.decode()) for s in proc.stderr],
                     daemon=True).start()
    try:
        seen = ""
        while "meshcat: open" not in seen:
            seen += lines.get(timeout=60)
        proc.send_signal(sig)
        assert proc.wait(timeout=20) == code
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# -- part 8: the Python API raises the library's errors ------------------------------------

rrr = pd.load_robot("3rrr")
sp = pd.reference_spiral(20)
NQ, NV = rrr.model.nq, rrr.model.nv


def _ctl():
    return pd.InverseDynamicsController(rrr, "min-force")


MISUSES = {
    "controller x text": lambda: _ctl()("ab", [0, 0], [0, 0]),
    "controller x holds text": lambda: _ctl()([0, "a"], [0, 0], [0, 0]),
    "controller xdd complex": lambda: _ctl()(sp.x[3], [0, 0], [1j, 0]),
    "controller joints text": lambda: _ctl().from_joints("q", "v", "a"),
    "controller xdd 1e12": lambda: _ctl()(sp.x[3], sp.x_dot[3], [1e12, 0]),
    "controller xd 1e7": lambda: _ctl()(sp.x[3], [1e7, 0], sp.x_ddot[3]),
    "controller x 1e5": lambda: _ctl()([1e5, 0], [0, 0], [0, 0]),
    "controller robot None": lambda: pd.InverseDynamicsController(None),
    "controller objective None": lambda: pd.InverseDynamicsController(rrr, None),
    "controller limits text": lambda: pd.InverseDynamicsController(rrr, limits="x"),
    "controller q_start shape": lambda: pd.InverseDynamicsController(rrr, q_start=np.zeros(3)),
    "controller reset text": lambda: _ctl().reset("abc"),
    "verify objectives int": lambda: pd.verify(rrr, sp, 5, engines=("pinocchio",)),
    "verify engines int": lambda: pd.verify(rrr, sp, ["min-norm"], engines=5),
    "verify objectives numbers": lambda: pd.verify(rrr, sp, [1, 2], engines=("pinocchio",)),
    "robot selection int": lambda: rrr.selection(5),
    "robot selection numbers": lambda: rrr.selection([1, 2]),
    "csv coordinates int": lambda: pd.load_trajectory_csv("/nonexistent.csv", 5),
    "csv coordinates numbers": lambda: pd.load_trajectory_csv("/nonexistent.csv", [1, 2]),
    "simulate torque function raises": lambda: pd.simulate(
        rrr, lambda t: 1 / 0, actuation="non_redundant", t_end=0.01, dt=0.005),
    "simulate torque function text": lambda: pd.simulate(
        rrr, lambda t: "ab", actuation="non_redundant", t_end=0.01, dt=0.005),
    "targets negative": lambda: pd.VerificationTargets(ee_error=-1),
    "targets text": lambda: pd.VerificationTargets(ee_error="x"),
    "spiral end nan": lambda: pd.reference_spiral(10, end=(float("nan"), 0)),
    "trajectory nan": lambda: pd.TaskTrajectory([0, 1], [[np.nan, 0], [0, 0]],
                                                np.zeros((2, 2)), np.zeros((2, 2))),
    "workspace resolution huge": lambda: pd.workspace_map(rrr, resolution=10 ** 7),
}


@pytest.mark.parametrize("name", list(MISUSES))
def test_api_misuse_raises_the_library_error(name):
    with pytest.raises(ParallelDynError) as err:
        MISUSES[name]()
    assert str(err.value)


def test_the_misuse_messages_name_the_input():
    with pytest.raises(InvalidArgumentError, match="x, xd, xdd must be arrays of real numbers"):
        _ctl()("ab", [0, 0], [0, 0])
    with pytest.raises(InvalidArgumentError, match="objectives must hold names"):
        pd.verify(rrr, sp, [1, 2], engines=("pinocchio",))
    with pytest.raises(ParallelDynError, match=r"<lambda>\(0.0\) raised ZeroDivisionError"):
        MISUSES["simulate torque function raises"]()
    with pytest.raises(ResourceLimitError):
        pd.workspace_map(rrr, resolution=10 ** 7)
