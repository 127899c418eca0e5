"""Units by joint type: a revolute actuator's effort is a torque [N*m], a prismatic
one's a force [N], in every output. ``parallel_dyn.units`` holds the one table of
Pinocchio joint models; ``ParallelRobot.effort_units`` asks it; every writer asks
the robot or the result (docs/units.md)."""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from parallel_dyn import units
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import InfeasibleLimitsError, InvalidArgumentError
from parallel_dyn.importers import load_robot
from parallel_dyn.kinematics.motions import resolve_trajectory

#: The built-in robots (no third-party model) and the unit of their actuators.
BUILT_IN = {"3prr": "N", "3rrr": "N*m", "3rrr_platform": "N*m", "4rrr_platform": "N*m",
            "5bar": "N*m", "6ups": "N", "8ups": "N", "delta": "N*m", "linear_delta": "N"}


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_effort_unit_of_the_pinocchio_joint_models():
    revolute = (pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ(),
                pin.JointModelRevoluteUnaligned(0.0, 0.6, 0.8), pin.JointModelRUBX(),
                pin.JointModelRUBZ(), pin.JointModelRevoluteUnboundedUnaligned(), pin.JointModelHZ())
    prismatic = (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
                 pin.JointModelPrismaticUnaligned(0.6, 0.8, 0.0))
    for jm in revolute:
        assert units.joint_kind(jm.shortname()) == "revolute", jm.shortname()
        assert units.effort_unit(jm.shortname()) == "N*m"
    for jm in prismatic:
        assert units.joint_kind(jm.shortname()) == "prismatic", jm.shortname()
        assert units.effort_unit(jm.shortname()) == "N"
    for jm in (pin.JointModelSpherical(), pin.JointModelFreeFlyer(), pin.JointModelPlanar()):
        assert units.joint_kind(jm.shortname()) is None
        with pytest.raises(InvalidArgumentError, match="revolute .*prismatic"):
            units.effort_unit(jm.shortname())
    # every name of the tables is a Pinocchio joint model of that short name (no typo)
    for name in units.REVOLUTE_JOINT_MODELS | units.PRISMATIC_JOINT_MODELS:
        assert getattr(pin, name)().shortname() == name
    assert units.common_unit(["N", "N"]) == "N" and units.common_unit(["N", "N*m"]) == "N*m or N"
    assert units.effort_quantity(["N*m"]) == "torque" and units.effort_quantity(["N"]) == "force"
    assert units.effort_quantity(["N", "N*m"]) == "effort"


@pytest.mark.parametrize("name", sorted(BUILT_IN))
def test_the_unit_follows_the_joints_motion(name):
    """Independently of the joint model's name: a joint whose motion subspace is a pure
    rotation is revolute, a pure translation prismatic (the viewer's classification,
    from the Jacobian column)."""
    from parallel_dyn.viewer.geometry import joint_kinds
    robot = load_robot(name)
    kinds = joint_kinds(robot)
    eu = robot.effort_units()
    assert set(eu.values()) == {BUILT_IN[name]}
    for j, unit in eu.items():
        kind = kinds[robot.joint_id(j)][0]
        assert robot.joint_kind(j) == kind
        assert unit == units.EFFORT_UNITS[kind]


def _axial(robot, result, joints):
    """Per joint, the transmitted force along a prismatic joint's axis [N] or the
    transmitted moment about a revolute joint's axis [N*m], shape (n, len(joints))."""
    from parallel_dyn.viewer.geometry import joint_kinds
    kinds = joint_kinds(robot)
    data = robot.model.createData()
    out = np.zeros((len(result.t), len(joints)))
    for k, q in enumerate(result.motion.q):
        pin.forwardKinematics(robot.model, data, q)
        for i, j in enumerate(joints):
            jid = robot.joint_id(j)
            kind, axis = kinds[jid]
            w = result.joint_wrenches[k, result.dynamics.joint_index(j)]
            part = w[:3] if kind == "prismatic" else w[3:]
            out[k, i] = part @ (data.oMi[jid].rotation @ axis)
    return out


@pytest.mark.parametrize("name", ["3prr", "5bar"])
def test_an_effort_is_what_the_joint_transmits_along_its_axis(name):
    """The number in torques.csv is a force [N] for a prismatic actuator (the force its
    joint transmits along the axis) and a torque [N*m] for a revolute one (the moment
    about the axis): a second derivation from the joint wrenches."""
    robot = load_robot(name)
    traj = resolve_trajectory(robot, "auto")
    res = inverse_dynamics(robot, traj, "non-redundant", wrench_joints="all")
    assert res.units == robot.effort_units(res.actuated)
    axial = _axial(robot, res, res.actuated)
    scale = np.abs(res.tau).max()
    assert scale > 0
    assert np.abs(axial - res.tau).max() <= 1e-9 * scale


@pytest.fixture(scope="module")
def prr_result():
    robot = load_robot("3prr")
    return robot, inverse_dynamics(robot, resolve_trajectory(robot, "auto"), "non-redundant")


def test_the_inverse_dynamics_outputs_of_prismatic_actuators(prr_result, tmp_path):
    from parallel_dyn.report.tables import write_inverse_dynamics
    robot, res = prr_result
    summary = write_inverse_dynamics(res, tmp_path, plots=False)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    assert on_disk["effort_units"] == {"P1": "N", "P2": "N", "P3": "N"}
    assert on_disk["max_effort_peak_unit"] == "N"
    assert on_disk["effort_paper_units"] == {"P1": "uN", "P2": "uN", "P3": "uN"}
    assert not any("torque" in k or k.endswith("_N_m") for k in on_disk)
    with open(tmp_path / "torques.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    table = np.array(rows[1:], float)
    for k, j in enumerate(res.actuated):
        peak = np.abs(table[:, 1 + k]).max()
        assert on_disk["effort_peak"][j] == peak
        assert on_disk["effort_peak_paper"][j] == pytest.approx(peak * 1e6, rel=1e-15)
    assert on_disk["max_effort_peak"] == max(on_disk["effort_peak"].values())
    df_cols = None
    try:
        df_cols = list(res.to_dataframe().columns)
    except Exception:  # pandas is optional
        pass
    if df_cols is not None:
        assert df_cols[:3] == ["tau_P1 [N]", "tau_P2 [N]", "tau_P3 [N]"]


def test_figure_labels_by_unit(prr_result, monkeypatch, tmp_path):
    from parallel_dyn.report import plots
    assert plots.effort_axis(["N*m", "N*m"]) == ("driving torque", "N·m", 1.0)
    assert plots.effort_axis(["N*m"], paper_units=True) == ("driving torque", "µN·mm", 1e9)
    assert plots.effort_axis(["N", "N"]) == ("driving force", "N", 1.0)
    assert plots.effort_axis(["N"], paper_units=True) == ("driving force", "µN", 1e6)
    assert plots.effort_axis(["N", "N*m"]) == ("driving effort", "N·m or N", 1.0)
    seen = {}

    def panels(results, path, series, quantity, unit, scale, svg):
        seen.update(quantity=quantity, unit=unit, labels=[lab for lab, _ in
                                                         series(next(iter(results.values())))])
    monkeypatch.setattr(plots, "_mode_panels", panels)
    plots.plot_torques({"non-redundant": prr_result[1]}, tmp_path / "t.png")
    assert seen == {"quantity": "driving force", "unit": "N", "labels": ["f P1", "f P2", "f P3"]}


def test_the_bench_figures_of_prismatic_actuators(prr_result):
    from parallel_dyn.studies.bench.figures import figures, result_stats
    from parallel_dyn.studies.bench.table import joint_rows
    robot, res = prr_result
    fig = figures(result_stats(robot, res, task_trajectory=True))
    assert fig["effort_unit"] == "N"
    assert fig["effort_peak"] == float(np.abs(res.tau).max())
    assert fig["per_joint"]["effort_units"] == {"P1": "N", "P2": "N", "P3": "N"}
    rows = joint_rows([{"status": "ok", "run_id": 1, "robot": "3prr", **fig}])
    assert [r["effort_unit"] for r in rows if r["role"] == "actuated"] == ["N"] * 3


def test_infeasible_limits_are_named_in_the_joints_unit(prr_result):
    robot, res = prr_result
    small = 0.1 * float(np.abs(res.tau).max())
    with pytest.raises(InfeasibleLimitsError) as err:
        inverse_dynamics(robot, res.motion, "non-redundant",
                         limits={j: (-small, small) for j in res.actuated})
    assert err.value.unit == "N"
    assert " N beyond its limit of " in str(err.value) and "N*m" not in str(err.value)


def test_info_prints_forces_for_prismatic_actuators():
    r = cli("info", "3prr", "--no-reach")
    assert r.returncode == 0, r.stderr
    assert "P1 [-200, 200] N," in r.stdout and "N*m" not in r.stdout
    assert "3 actuators, forces [N]" in r.stdout
    r = cli("info", "3rrr", "--no-reach", "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["effort_units"] == {"A1": "N*m", "A2": "N*m", "A3": "N*m"}
    assert "limits_N_m" not in info
    assert {a["name"]: a["effort_unit"] for a in info["actuation_sets"]} == {
        "redundant": "N*m", "non_redundant": "N*m"}


def test_a_bench_folder_written_before_the_rename_compares(tmp_path):
    """Rows with the old column names (torque_peak_N_m, torque_rms_N_m, limit_N_m) are
    read under the new ones, by the journal (resume) and by bench compare."""
    from parallel_dyn.studies.bench import journal
    from parallel_dyn.studies.bench.compare import read_results
    old = {"run_id": "r1", "status": "ok", "torque_peak_N_m": 1.5, "torque_rms_N_m": 0.5,
           "limit_N_m": 2.0, "passive_force_peak_N": 3.0,
           "per_joint": {"torque_peak_N_m": {"A1": 1.5}, "torque_rms_N_m": {"A1": 0.5}}}
    journal.append(tmp_path / journal.JOURNAL, old)
    (tmp_path / "results.json").write_text(json.dumps({"runs": [old]}))
    for row in (journal.read(tmp_path / journal.JOURNAL)["r1"], read_results(tmp_path)["r1"]):
        assert row["effort_peak"] == 1.5 and row["effort_rms"] == 0.5
        assert row["effort_limit"] == 2.0 and row["passive_force_peak_N"] == 3.0
        assert row["per_joint"] == {"effort_peak": {"A1": 1.5}, "effort_rms": {"A1": 0.5}}
        assert not any(k.startswith("torque") or k == "limit_N_m" for k in row)
