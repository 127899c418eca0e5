"""What a user sees on a long run: progress on stderr off a terminal too (plain lines,
one per stage or per 5 %), nothing with --quiet or --json; and a workspace map cut by
its range says so."""
from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from parallel_dyn.cli._common import PLAIN_STEP, progress


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_plain_lines_per_stage_and_per_step(capsys):
    """Off a terminal (pytest's captured stderr is not one): a line per stage as it
    starts, or one per 5 % of the items however many there are."""
    with progress("study", 3, stages=["tracking", "dynamics", "figures"]) as advance:
        for k in range(3):
            advance(k)
    lines = capsys.readouterr().err.splitlines()
    assert [re.sub(r", \d+ s$", "", x) for x in lines] == [
        "study: stage 1/3: tracking", "study: stage 2/3: dynamics", "study: stage 3/3: figures",
        "study: all 3 stages done"]
    for n in (7, 1001, 100_000):
        with progress("samples", n) as advance:
            for k in range(n):
                advance(k)
            advance(n // 2)  # a later stage reporting items already counted: no line
        lines = capsys.readouterr().err.splitlines()
        assert lines[0].startswith(f"samples: 0/{n},") and f"{n}/{n} (100 %)" in lines[-1]
        assert len(lines) <= 2 + 1 / PLAIN_STEP
        done = [int(re.match(r"samples: (\d+)/", x).group(1)) for x in lines]
        assert done == sorted(set(done))  # increasing, no repeats
        assert max(np.diff(done)) <= max(1, np.ceil(PLAIN_STEP * n))
    with progress("designs", 0) as advance:  # total unknown
        for _ in range(30):
            advance()
    lines = capsys.readouterr().err.splitlines()
    assert [int(m.group(1)) for x in lines if (m := re.match(r"designs: (\d+) done", x))] == \
        [1, 2, 5, 10, 20, 30]
    with progress("quiet", 10, quiet=True) as advance:
        advance(9)
    assert capsys.readouterr().err == ""


@pytest.fixture(scope="module")
def five_bar_runs(tmp_path_factory):
    """The 5-bar's default workspace map with stderr captured (not a terminal): the
    program itself, plain; then in this process (stderr a pipe of pytest's too) with
    --quiet and with --json."""
    base = tmp_path_factory.mktemp("ws")
    out = {"": (cli("workspace", "5bar", "-o", base / "plain", "--resolution", "21"),
                base / "plain")}
    for flag in ("--quiet", "--json"):
        folder = base / flag.strip("-")
        out[flag] = (_in_process("workspace", "5bar", "-o", folder, "--resolution", "21", flag),
                     folder)
    return out


def _in_process(*args):
    """``main(args)`` in this process, its stdout and stderr captured (not terminals)."""
    import contextlib
    import io

    from parallel_dyn.cli import main
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        code = main([str(a) for a in args])
    return subprocess.CompletedProcess(args, code, std.getvalue(), err.getvalue())


def test_a_command_shows_progress_off_a_terminal(five_bar_runs):
    r, _ = five_bar_runs[""]
    assert r.returncode == 0, r.stderr
    steps = [x for x in r.stderr.splitlines() if x.startswith("workspace: ")]
    assert steps[0].startswith("workspace: 0/441,") and "441/441 (100 %)" in steps[-1]
    assert 3 <= len(steps) <= 2 + 1 / PLAIN_STEP
    for flag in ("--quiet", "--json"):
        r, _ = five_bar_runs[flag]
        assert r.returncode == 0, r.stderr
        assert not [x for x in r.stderr.splitlines() if x.startswith("workspace: ")], flag


def test_a_workspace_map_cut_by_its_range_says_so(five_bar_runs, tmp_path):
    """The 5-bar's default range cuts its reachable set at the lower side (y about
    -79 mm): a warning names the side and a wider --v-range, workspace.json lists it;
    with that range the map is whole and silent."""
    r, out = five_bar_runs["--quiet"]
    summary = json.loads((out / "workspace.json").read_text())
    table = np.loadtxt(out / "workspace.csv", delimiter=",", skiprows=1)
    reach = table[:, 2] > 0.5
    # independent of cut_sides: the reachable grid points on each side of the range
    sides = {("x", "min"): table[:, 0] == table[:, 0].min(),
             ("x", "max"): table[:, 0] == table[:, 0].max(),
             ("y", "min"): table[:, 1] == table[:, 1].min(),
             ("y", "max"): table[:, 1] == table[:, 1].max()}
    expected = [{"axis": a, "side": s, "at": float(table[m, 0 if a == "x" else 1][0]),
                 "points": int((reach & m).sum())} for (a, s), m in sides.items() if (reach & m).any()]
    assert summary["cut_by_range"] == expected
    assert [(c["axis"], c["side"]) for c in expected] == [("y", "min")]
    assert summary["cut_by_range"][0]["at"] == pytest.approx(-0.0795, abs=1e-3)
    warn = [x for x in r.stderr.splitlines() if "warning" in x]
    assert len(warn) == 1 and "lower side" in warn[0] and "y = -0.0794733 m" in warn[0]
    m = re.search(r"--v-range (\S+) (\S+)", warn[0])
    lo, hi = float(m.group(1)), float(m.group(2))
    assert lo < summary["v_range"][0] and hi == pytest.approx(summary["v_range"][1], abs=1e-6)
    r2 = _in_process("workspace", "5bar", "-o", tmp_path / "wide", "--resolution", "21",
                     "--quiet", "--v-range", lo, hi)
    assert r2.returncode == 0, r2.stderr
    wide = json.loads((tmp_path / "wide" / "workspace.json").read_text())
    assert wide["cut_by_range"] == [] and "warning" not in r2.stderr
    assert wide["reachable_area"] > summary["reachable_area"]


def test_simulate_shows_its_stages_off_a_terminal(tmp_path):
    """simulate: a line as each stage starts (reading, tracking the plan when given,
    integrating, writing) and one when all are done, from the program off a terminal;
    nothing of it with --quiet or --json, and the same files either way."""
    from parallel_dyn import inverse_dynamics, load_robot
    from parallel_dyn.report.tables import torques_table, write_csv
    from parallel_dyn.trajectories.base import reference_spiral
    robot = load_robot("3rrr")
    spiral = reference_spiral(60)
    write_csv(tmp_path / "torques.csv", *torques_table(inverse_dynamics(robot, spiral, "min-force")))
    write_csv(tmp_path / "spiral.csv", *spiral.to_csv_rows())
    args = ["simulate", "3rrr", "--torques", tmp_path / "torques.csv"]
    r = cli(*args, "--trajectory", tmp_path / "spiral.csv", "-o", tmp_path / "plain")
    assert r.returncode == 0, r.stderr
    lines = [re.sub(r", \d+ s$", "", x) for x in r.stderr.splitlines() if x.startswith("simulate: ")]
    assert lines == ["simulate: stage 1/4: reading the robot and the torques",
                     "simulate: stage 2/4: tracking the planned trajectory",
                     "simulate: stage 3/4: integrating in pinocchio",
                     "simulate: stage 4/4: writing simulation.csv and summary.json",
                     "simulate: all 4 stages done"]
    r = cli(*args, "-o", tmp_path / "no_plan")
    assert r.returncode == 0, r.stderr
    assert [re.sub(r", \d+ s$", "", x) for x in r.stderr.splitlines()
            if x.startswith("simulate: ")] == [
        "simulate: stage 1/3: reading the robot and the torques",
        "simulate: stage 2/3: integrating in pinocchio",
        "simulate: stage 3/3: writing simulation.csv and summary.json",
        "simulate: all 3 stages done"]
    for flag in ("--quiet", "--json"):
        q = _in_process(*args, "-o", tmp_path / flag.strip("-"), flag)
        assert q.returncode == 0, q.stderr
        assert not [x for x in q.stderr.splitlines() if x.startswith("simulate: ")], flag
        assert (tmp_path / flag.strip("-") / "simulation.csv").read_text() == \
            (tmp_path / "no_plan" / "simulation.csv").read_text()
