"""Design studies on Dask: two worker processes, a worker killed mid-study, and the
command interrupted (SIGTERM) then resumed."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from parallel_dyn.studies.design import run_study
from parallel_dyn.studies.design.evaluate import CRASH_ONCE_ENV

REPO = Path(__file__).resolve().parents[1]


def sweep(samples: int = 16, points: int = 30, batch: int = 2) -> dict:
    return {
        "schema": 1, "name": "sweep", "family": "3rrr",
        "parameters": {"vary": {"l1": {"relative": 0.3}, "l2": {"relative": 0.3}}},
        "motion": {"trajectory": {"type": "spiral", "samples": points}},
        "objectives": ["peak_torque", "peak_passive_force"],
        "constraints": {"type_II": {"min": 0.07}},
        "search": {"method": "random", "samples": samples, "seed": 7, "batch": batch}}


def records(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "designs.jsonl").read_text().splitlines()]


def test_study_on_a_local_cluster_of_two_workers(tmp_path):
    """Through --scheduler's road: a running LocalCluster of two worker processes."""
    from parallel_dyn.studies.executor import embedded_cluster
    here = run_study(sweep())
    out = tmp_path / "out"
    with embedded_cluster(2) as address:
        there = run_study(sweep(), output=out, scheduler=address, report=False)
    np.testing.assert_array_equal(there.X, here.X)
    np.testing.assert_array_equal(there.F, here.F)
    np.testing.assert_array_equal(there.margins, here.margins)
    pids = {r["worker"] for r in records(out)}
    assert len(pids) == 2 and os.getpid() not in pids   # both worker processes did work


def test_a_killed_worker_loses_no_design_and_counts_none_twice(tmp_path, monkeypatch):
    marker = tmp_path / "crashed"
    monkeypatch.setenv(CRASH_ONCE_ENV, f"{marker}@3")  # the worker taking the 3rd batch dies
    out = tmp_path / "out"
    table = run_study(sweep(), output=out, workers=2, report=False)
    assert marker.is_file()                             # a worker really died mid-study
    ids = [r["id"] for r in records(out)]
    assert sorted(ids) == list(range(17))               # the start and 16 designs, once each
    assert "failed" not in set(table.status)
    monkeypatch.delenv(CRASH_ONCE_ENV)
    np.testing.assert_array_equal(table.F, run_study(sweep()).F)


def test_interrupted_command_resumes_where_it_stopped(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(sweep(samples=60, points=100, batch=2)))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "parallel_dyn", "design", str(study), "-o", str(out),
           "--workers", "1", "--no-report"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    results = out / "designs.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if results.is_file() and len(results.read_text().splitlines()) >= 10:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=1800)
    assert proc.returncode == 128 + signal.SIGTERM      # stopped, not finished
    before = results.read_text()
    done = len(before.splitlines())
    assert 10 <= done < 61
    assert json.loads((out / "study.json").read_text())["status"] == "running"
    again = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1800)
    assert again.returncode == 0, again.stderr
    after = results.read_text()
    assert after.startswith(before)                     # what was done is kept as it was
    ids = [json.loads(x)["id"] for x in after.splitlines()]
    assert sorted(ids) == list(range(61))               # the rest, once each
    assert json.loads((out / "study.json").read_text())["status"] == "complete"
