"""Benchmark suites: manifests, runs, tables, resume, interruption (issue 11, part 3)."""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from parallel_dyn.importers.catalog import entries
from parallel_dyn.studies.bench import journal
from parallel_dyn.studies.bench.manifest import ManifestError, load_manifest, parse_manifest
from parallel_dyn.studies.bench.runner import run_suite
from parallel_dyn.studies.bench.table import QUALITY

ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=600, **kw)


def manifest(tmp_path: Path, doc: dict, name: str = "suite.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def catalog_run(tmp_path_factory):
    """The built-in catalog suite at 10 samples (shared by the checks below)."""
    suite = load_manifest("catalog")
    suite.samples = [10]
    out = tmp_path_factory.mktemp("bench") / "catalog"
    outcome = run_suite(suite, out)
    return out, outcome


def test_catalog_suite_runs_every_robot(catalog_run):
    out, outcome = catalog_run
    rows = outcome.rows
    assert outcome.complete
    assert {r["robot"] for r in rows} == {e.name for e in entries()}
    for r in rows:
        assert r["status"] in ("ok", "unsupported"), (r["robot"], r.get("error"))
        if r["status"] == "unsupported":
            assert r["error_stage"] == "load" and r["error"]
            continue
        for col in ("effort_peak", "effort_rms", "passive_force_rss_peak_N",
                    "power_peak_W", "loop_residual_max", "total_us_per_sample"):
            assert math.isfinite(r[col]), (r["robot"], col, r[col])
        assert r["loop_residual_max"] < 1e-9
        # the torques, fed to pin.forwardDynamics, give back the motion and loop forces
        assert r["round_trip_acceleration"] < 1e-6 and r["round_trip_loop_forces"] < 1e-6, r
    # min-force never has more passive-joint force than the non-redundant set
    for robot in {r["robot"] for r in rows if r.get("distribution") == "min-force"}:
        mf = next(r for r in rows if r["robot"] == robot and r["distribution"] == "min-force")
        nr = next(r for r in rows if r["robot"] == robot and r["distribution"] == "non-redundant")
        assert mf["trajectory"] == nr["trajectory"]
        # what min-force minimises, sample by sample: its peak cannot exceed the other's
        assert mf["passive_force_rss_peak_N"] <= nr["passive_force_rss_peak_N"] * (1 + 1e-9)
        assert mf["passive_force_peak_N"] <= nr["passive_force_peak_N"] * (1 + 1e-9)
        # the actuators' net power is the motion's, whatever the distribution (K v = 0)
        assert mf["power_peak_W"] == pytest.approx(nr["power_peak_W"], rel=1e-9)
    # the outputs, with units in the column names, and a self-contained report
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert "effort_peak" in header and "total_us_per_sample" in header
    doc = json.loads((out / "results.json").read_text())
    assert doc["complete"] and len(doc["runs"]) == len(rows)
    env = json.loads((out / "environment.json").read_text())
    assert env["packages"]["pin"] and env["cpu"] and "commit" in env["git"]
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 2 and "src='http" not in page
    assert "Runs not done" in (out / "report.md").read_text() or all(
        r["status"] == "ok" for r in rows)


def test_a_row_equals_inverse_dynamics_and_verify_by_hand(tmp_path):
    traj = "circle:size=0.2,samples=60"
    m = manifest(tmp_path, {"robots": ["3rrr"], "trajectories": [traj],
                            "distributions": ["min-force"], "actuation": "default",
                            "engines": ["pinocchio"]})
    out = tmp_path / "out"
    run_suite(load_manifest(m), out)
    row = json.loads((out / "results.json").read_text())["runs"][0]
    assert row["status"] == "ok", row.get("error")
    r = cli("inverse-dynamics", "3rrr", "--trajectory", traj, "--distribution", "min-force",
            "-o", tmp_path / "id", "--no-plots")
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "id" / "summary.json").read_text())
    for j, v in summary["effort_peak"].items():
        assert row["per_joint"]["effort_peak"][j] == pytest.approx(v, rel=1e-12, abs=0)
    for j, v in summary["passive_force_peak_N"].items():
        assert row["per_joint"]["passive_force_peak_N"][j] == pytest.approx(v, rel=1e-12, abs=0)
    tau = np.loadtxt(tmp_path / "id" / "torques.csv", delimiter=",", skiprows=1)[:, 1:]
    joints = ["A1", "A2", "A3"]
    rms = np.sqrt(np.mean(tau**2, axis=0))
    for j, v in zip(joints, rms):
        assert row["per_joint"]["effort_rms"][j] == pytest.approx(v, rel=1e-12)
    with open(tmp_path / "id" / "joints.csv") as fh:
        head = fh.readline().strip().split(",")
    motion = np.loadtxt(tmp_path / "id" / "joints.csv", delimiter=",", skiprows=1)
    rates = motion[:, [head.index(f"{j}_v") for j in joints]]
    assert row["power_peak_W"] == pytest.approx(np.abs((tau * rates).sum(axis=1)).max(), rel=1e-12)
    r = cli("verify", "3rrr", "--trajectory", traj, "--distribution", "min-force",
            "--engines", "pinocchio", "-o", tmp_path / "ver", "--no-plots")
    assert r.returncode in (0, 3), r.stderr
    ver = json.loads((tmp_path / "ver" / "verify.json").read_text())
    e = ver["modes"]["min-force"]["engines"]["pinocchio"]
    assert row["replay_pinocchio_error_max"] == pytest.approx(max(e["max_error"].values()), rel=1e-12)
    assert row["replay_pinocchio_loop_max"] == pytest.approx(e["max_loop_residual"], rel=1e-12)


def test_broken_robot_folder_is_a_row(tmp_path):
    broken = tmp_path / "broken_5bar"
    shutil.copytree(ROBOTS / "5bar", broken)
    spec = yaml.safe_load((broken / "robot.yaml").read_text())
    spec["passive_joints"] = ["B1", "no_such_joint"]
    (broken / "robot.yaml").write_text(yaml.safe_dump(spec))
    m = manifest(tmp_path, {"robots": ["5bar", {"folder": "broken_5bar"}],
                            "trajectories": ["circle:samples=20"], "distributions": ["non-redundant"]})
    r = cli("bench", m, "-o", tmp_path / "out", "--no-report")
    assert r.returncode == 3, r.stderr  # the suite ran; one row failed
    rows = json.loads((tmp_path / "out" / "results.json").read_text())["runs"]
    by = {x["robot"]: x for x in rows}
    assert by["5bar"]["status"] == "ok"
    assert by["broken_5bar"]["status"] == "error" and by["broken_5bar"]["error_stage"] == "load"
    assert "no_such_joint" in by["broken_5bar"]["error"]


def test_bad_manifest_is_refused_with_every_problem(tmp_path):
    m = manifest(tmp_path, {"robots": ["3rrr", "no_such_robot"], "samples": "many",
                            "trajectories": ["circle:size=0.2", "spirl", {"builder": "line", "lenght": 1}],
                            "distributions": ["min-force", "max-force"], "colour": "red"})
    r = cli("bench", m, "-o", tmp_path / "out")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    for word in ("no_such_robot", "'samples'", "spirl", "'lenght'", "max-force", "colour"):
        assert word in r.stderr, (word, r.stderr)
    assert "6 problems" in r.stderr
    assert not (tmp_path / "out").exists()
    with pytest.raises(ManifestError, match="'robots' is required"):
        parse_manifest({"trajectories": ["auto"]})


def test_resume_runs_only_what_is_missing(tmp_path):
    m = manifest(tmp_path, {"robots": ["5bar"], "trajectories": ["circle:samples=15", "line:samples=15"],
                            "distributions": ["non-redundant"]})
    out = tmp_path / "out"
    first = run_suite(load_manifest(m), out, report=False)
    assert first.executed == 2 and first.complete
    # drop one finished run from the journal, as if the suite had been stopped there
    lines = (out / journal.JOURNAL).read_text().splitlines()
    (out / journal.JOURNAL).write_text(lines[0] + "\n")
    again = run_suite(load_manifest(m), out, report=False)
    assert again.executed == 1 and again.complete
    assert again.rows[0]["started"] == first.rows[0]["started"]  # not run again
    assert run_suite(load_manifest(m), out, report=False).executed == 0


def test_sigterm_mid_suite_then_resume(tmp_path):
    doc = {"robots": ["3rrr"], "trajectories": [f"circle:samples={n}" for n in (300, 301, 302, 303)],
           "distributions": "all", "repeats": 2}
    m = manifest(tmp_path, doc)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "parallel_dyn", "bench", str(m), "-o", str(out),
                             "--no-report"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    path = out / journal.JOURNAL
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if path.is_file() and path.read_text().count("\n") >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    lines = path.read_text().splitlines()
    done = [json.loads(x) for x in lines]  # every row whole
    assert 2 <= len(done) < 16, len(done)
    doc_out = json.loads((out / "results.json").read_text())
    assert doc_out["complete"] is False and len(doc_out["runs"]) == len(done)
    r = cli("bench", m, "-o", out, "--no-report")
    assert r.returncode == 0, r.stderr
    assert f"({16 - len(done)} run now)" in r.stderr
    final = {x["run_id"]: x for x in json.loads((out / "results.json").read_text())["runs"]}
    assert len(final) == 16
    for row in done:
        assert final[row["run_id"]]["started"] == row["started"]


def test_runs_split_over_two_dask_workers_agree(tmp_path):
    m = manifest(tmp_path, {"robots": ["3rrr"], "trajectories": ["spiral:samples=300"],
                            "distributions": ["min-force"], "actuation": "default",
                            "workers": [1, 2]})
    outcome = run_suite(load_manifest(m), tmp_path / "out", report=False)
    one, two = sorted(outcome.rows, key=lambda r: r["workers"])
    assert one["status"] == two["status"] == "ok", (one.get("error"), two.get("error"))
    assert two["workers"] == 2 and len(two["worker_pid"].split(",")) == 2
    for col in QUALITY:
        if one.get(col) is not None:
            # the same samples, solved in two stacked QPs instead of one (tolerance 1e-13)
            assert two[col] == pytest.approx(one[col], rel=1e-9, abs=1e-15), col


def test_pipeline_equals_the_naive_per_sample_qp(tmp_path):
    """A second derivation: [tau; lam] with [S^T K^T] x = b per sample, no elimination."""
    m = manifest(tmp_path, {"robots": ["3rrr"], "trajectories": ["spiral:samples=40"],
                            "distributions": "all", "baseline": True,
                            "limits": ["none", {"peak_fraction": 0.9}]})
    outcome = run_suite(load_manifest(m), tmp_path / "out", report=False)
    ok = [r for r in outcome.rows if r["status"] == "ok"]
    assert len(ok) == 7 and {r["status"] for r in outcome.rows} == {"ok", "skipped"}
    for r in ok:
        assert r["baseline_agreement"] < 1e-9, (r["distribution"], r["limits"], r["baseline_agreement"])
        assert r["speedup"] > 0
    limited = [r for r in ok if r["limits"] != "none"]
    for r in limited:  # the bounds hold, and bind: the free peak was above them
        assert r["effort_peak"] <= r["effort_limit"] * (1 + 1e-9)
        free = next(x for x in ok if x["limits"] == "none" and x["distribution"] == r["distribution"])
        assert free["effort_peak"] > r["effort_limit"]


def test_the_worked_example_of_the_docs_is_valid():
    """docs/bench.md's manifest parses and plans the 18 runs it announces."""
    from parallel_dyn.studies.bench.plan import plan
    text = (Path(__file__).resolve().parents[1] / "docs" / "bench.md").read_text()
    block = text.split("```yaml\n", 1)[1].split("```", 1)[0]
    suite = parse_manifest(yaml.safe_load(block), source="docs/bench.md")
    runs, rows = plan(suite)
    assert len(runs) == 18 and not rows
    assert {r.robot.label for r in runs} == {"3rrr", "4rrr_platform", "long_3rrr"}
