"""Workspace and singularity maps: the paper's Fig 1 for the 3-RRR, and the CLI.

Independent references (paper section 3.3, closed form, not the library):
- in the paper's working mode a chain keeps its branch while 0 < |P - A_i| < l1 + l2,
  so the reachable set is the intersection of three discs of radius 488 mm;
- the type II singularity of the A1/A2 pair is beta_1 - beta_2 = k pi (distal links
  1 and 2 parallel), with the betas from the closed-form inverse kinematics.
Grid points within 1.5 cells of a disc boundary are not compared (the continuation
may stop one cell early there).
"""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from parallel_dyn.cli import main
from parallel_dyn.importers import load_robot
from parallel_dyn.kinematics.workspace import workspace_map

PIVOTS = np.array([[0.0, 0.289], [0.25, -0.144], [-0.25, -0.144]])
L1 = L2 = 0.244


@pytest.fixture(scope="module")
def fig1():
    robot = load_robot("3rrr")
    return robot, workspace_map(robot, resolution=51)


def _grid(wmap):
    U, V = np.meshgrid(wmap.u, wmap.v)
    return np.stack([U, V], axis=-1)  # (nv, nu, 2)


def _beta(point, pivot, sign=1):
    d = point - pivot
    r = np.hypot(d[..., 0], d[..., 1])
    alpha = np.arctan2(d[..., 1], d[..., 0]) + sign * np.arccos(
        np.clip((L1**2 + r**2 - L2**2) / (2 * L1 * r), -1, 1))
    return np.arctan2(d[..., 1] - L1 * np.sin(alpha), d[..., 0] - L1 * np.cos(alpha))


def test_reachable_set_is_the_disc_intersection(fig1):
    _, wmap = fig1
    P = _grid(wmap)
    dist = np.stack([np.linalg.norm(P - a, axis=-1) for a in PIVOTS])
    inside = np.all(dist < L1 + L2, axis=0)
    h = wmap.u[1] - wmap.u[0]
    clear = np.all(np.abs(dist - (L1 + L2)) > 1.5 * h, axis=0)
    assert inside.sum() > 500
    np.testing.assert_array_equal(wmap.reachable[clear], inside[clear])


def test_type_II_curve_of_A1_A2_inside_and_absent_with_three(fig1):
    _, wmap = fig1
    P = _grid(wmap)
    s = np.sin(_beta(P, PIVOTS[0]) - _beta(P, PIVOTS[1]))  # zero on the type II curve
    det = wmap.det_II["non_redundant"]
    ok = wmap.reachable & (np.abs(s) > 0.05)
    agree = np.sign(det[ok]) * np.sign(s[ok])
    # the map's determinant changes sign exactly where the distal links 1, 2 turn parallel
    assert abs(agree.sum()) == agree.size
    assert (s[ok] > 0).any() and (s[ok] < 0).any()  # the curve crosses the workspace
    t2 = wmap.type_II
    red_min = np.nanmin(t2["redundant"][wmap.reachable])
    nonred_min = np.nanmin(t2["non_redundant"][wmap.reachable])
    assert red_min > 0.02  # no type II singularity with the three actuators
    assert nonred_min < 0.05 * red_min  # A1/A2 reach one on the grid's curve
    assert np.all(np.isnan(wmap.det_II["redundant"]))  # non-square: measure only


def test_cli_writes_csv_png_json(tmp_path, capsys):
    out = tmp_path / "ws"
    assert main(["workspace", "3rrr", "-o", str(out), "--resolution", "21", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary.pop("output") == str(out)
    assert summary["actuation_sets"]["non_redundant"]["type_II_sign_change_inside"] is True
    assert summary["actuation_sets"]["redundant"]["type_II_sign_change_inside"] is False
    with open(out / "workspace.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["x", "y", "reachable", "type_I"]
    assert "type_II_non_redundant" in rows[0] and "conditioning_redundant" in rows[0]
    assert len(rows) == 1 + 21 * 21
    assert (out / "workspace.png").stat().st_size > 10_000
    assert json.loads((out / "workspace.json").read_text()) == summary


def test_cli_three_dof_slice_and_bad_axes(tmp_path, capsys):
    out = tmp_path / "plat"
    assert main(["workspace", "3rrr_platform", "-o", str(out), "--resolution", "15",
                 "--fixed", "rz=0.1", "--u-range", "-0.1", "0.1", "--v-range", "-0.1", "0.1",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["fixed"] == {"rz": 0.1} and summary["reachable_points"] > 50
    assert main(["workspace", "3rrr", "-o", str(tmp_path / "bad"), "--axes", "x", "q"]) == 2
    err = capsys.readouterr().err
    assert "two of the task coordinates" in err and "'x', 'y'" in err
    assert not (tmp_path / "bad").exists()
    assert main(["workspace", "3rrr", "-o", str(tmp_path / "bad"), "--fixed", "w=1"]) == 2
    assert "COORD one of x, y" in capsys.readouterr().err


@pytest.mark.parametrize("robot,options,match", [
    ("3rrr", ["--u-range", "nan", "1"], "--u-range: the range must be two finite numbers"),
    ("3rrr", ["--v-range", "0", "inf"], "--v-range: the range must be two finite numbers"),
    ("3rrr", ["--u-range", "0.1", "-0.1"], "--u-range: MIN must be less than MAX"),
    ("3rrr", ["--axes", "x", "x"], "the two axes must be different task coordinates"),
    ("3rrr", ["--fixed", "x=0.1"], "x is a mapped axis (--axes x y), it cannot also be fixed"),
    ("3rrr_platform", ["--axes", "x", "rz", "--fixed", "rz=0.1"], "rz is a mapped axis"),
    ("3rrr_platform", ["--fixed", "rz=0.1", "--fixed", "rz=0.2"], "rz is fixed twice"),
    ("3rrr_platform", ["--fixed", "rz=nan"], "the value must be finite"),
    ("3rrr", ["--working-mode", "nope"], "unknown working mode 'nope'"),
])
def test_cli_bad_options_fail_before_computing(tmp_path, capsys, monkeypatch, robot, options,
                                                match):
    import parallel_dyn.kinematics.workspace as ws

    def no_work(*a, **k):
        raise AssertionError("the map was computed before the options were checked")
    monkeypatch.setattr(ws, "workspace_map", no_work)
    out = tmp_path / "bad"
    assert main(["workspace", robot, "-o", str(out), "--resolution", "5", *options]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
    assert not out.exists()


def test_cli_foreign_output_folder_refused_before_computing(tmp_path, capsys, monkeypatch):
    import parallel_dyn.kinematics.workspace as ws
    monkeypatch.setattr(ws, "workspace_map", lambda *a, **k: pytest.fail("computed"))
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    assert main(["workspace", "3rrr", "-o", str(foreign), "--resolution", "5"]) == 2
    assert "not written by parallel_dyn" in capsys.readouterr().err
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]


def test_cli_empty_slice_warns_and_exits_3(tmp_path, capsys):
    """A slice far outside the 3-RRR's reach (its chains are 488 mm long, the pivots
    within 0.29 m of the origin): the files are written, nothing is reachable, a
    warning line on stderr and exit status 3."""
    far = PIVOTS[:, 0].max() + 4 * (L1 + L2)
    out = tmp_path / "far"
    assert main(["workspace", "3rrr", "-o", str(out), "--resolution", "5",
                 "--u-range", str(far), str(far + 0.1), "--json"]) == 3
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    summary.pop("output")
    assert summary["reachable_points"] == 0
    warning = [line for line in captured.err.splitlines() if "warning" in line]
    assert len(warning) == 1 and "no grid point of the slice is reachable" in warning[0]
    assert json.loads((out / "workspace.json").read_text()) == summary
    assert (out / "workspace.csv").exists() and (out / "workspace.png").exists()


def test_delta_horizontal_slice():
    """A spatial robot: an x-y slice of the delta at the home height."""
    robot = load_robot("delta")
    wmap = workspace_map(robot, resolution=9, u_range=(-0.1, 0.1), v_range=(-0.1, 0.1))
    assert wmap.fixed == {"z": pytest.approx(-0.44)}
    assert wmap.reachable.all()
    assert math.isfinite(float(np.nanmin(wmap.type_II["non_redundant"])))


def test_cli_stdout_is_quiet_without_json(tmp_path, capsys):
    """The stdout policy: a command that writes files prints nothing on stdout."""
    assert main(["workspace", "3rrr", "-o", str(tmp_path / "q"), "--resolution", "5"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and "wrote workspace.csv" in captured.err
