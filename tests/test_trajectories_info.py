"""``parallel-dyn info``: what a user needs to write a trajectory by hand (issue 11, part 2)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from parallel_dyn.dynamics.describe import robot_info
from parallel_dyn.kinematics.motions import resolve_trajectory
from parallel_dyn.kinematics.solvers import track


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_info_json_is_what_a_trajectory_needs(rrr):
    r = cli("info", "3rrr_platform", "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert [c["name"] for c in info["task"]["coordinates"]] == ["x", "y", "rz"]
    assert [c["unit"] for c in info["task"]["coordinates"]] == ["m", "m", "rad"]
    assert info["actuation_sets"][0]["objectives"] == ["non-redundant"]
    mode = info["working_modes"][0]
    assert set(mode["task"]) == {"x", "y", "rz"} and len(mode["configuration"]) == 9
    reach = info["reach"]["coordinates"]
    assert all(v["minus"] > 0.05 and v["plus"] > 0.05 for v in reach.values())
    # a figure written from these numbers alone is followed: a circle of 80 % of the
    # smallest printed reach in x, y, starting at the printed task point
    radius = 0.4 * min(min(reach[c]["minus"], reach[c]["plus"]) for c in ("x", "y"))
    from parallel_dyn.importers import load_robot
    robot = load_robot("3rrr_platform")
    traj = resolve_trajectory(robot, f"circle:radius={radius},samples=40")
    np.testing.assert_allclose(traj.x[0], [mode["task"][c] for c in ("x", "y", "rz")], atol=1e-12)
    track(robot, traj)
    assert info["suggested_trajectory"] == "circle:size=0.2"


def test_info_text_and_redundant_sets(rrr):
    info = robot_info(rrr, reach=False)
    sets = {a["name"]: a for a in info["actuation_sets"]}
    assert sets["redundant"]["redundancy"] == 1
    assert sets["redundant"]["objectives"] == ["min-force", "min-power", "min-norm"]
    np.testing.assert_allclose(list(info["working_modes"][0]["task"].values()), [0, 0], atol=1e-12)
    r = cli("info", "3rrr", "--no-reach")
    assert r.returncode == 0 and "redundancy 1" in r.stdout and "paper (the default)" in r.stdout
    r = cli("info", "no_such_robot")
    assert r.returncode == 2 and "unknown robot" in r.stderr and "Traceback" not in r.stderr
