"""Comparisons that say what they compared, and verdicts that state what was found
(issue 18, parts 4 and 7; issue 17, part 6: noise-aware timing decisions)."""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from parallel_dyn.errors import ComparisonError
from parallel_dyn.report.compare import compare_folders
from parallel_dyn.studies.bench.compare import compare_results
from parallel_dyn.studies.bench.manifest import load_manifest
from parallel_dyn.studies.bench.runner import run_suite
from parallel_dyn.studies.bench.table import TIMINGS


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def suite_out(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("guards_compare")
    m = tmp / "suite.yaml"
    m.write_text(yaml.safe_dump({"robots": ["3rrr", "5bar"], "trajectories": ["circle:samples=200"],
                                 "distributions": ["non-redundant", "min-norm"],
                                 "engines": ["pinocchio"]}))
    out = tmp / "old"
    run_suite(load_manifest(m), out, report=False)
    return out


def _edit(src: Path, dst: Path, fn) -> list:
    shutil.copytree(src, dst)
    doc = json.loads((dst / "results.json").read_text())
    fn(doc["runs"])
    (dst / "results.json").write_text(json.dumps(doc))
    return doc["runs"]


# -- compare-outputs -----------------------------------------------------------------------

def test_two_empty_folders_are_not_equal(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    res = compare_folders(tmp_path / "a", tmp_path / "b")
    assert not res.comparable and not res.equal
    r = cli("compare-outputs", tmp_path / "a", tmp_path / "b")
    assert r.returncode == 3 and "NOTHING COMPARED" in r.stdout


def test_folders_that_differ_only_in_their_figures_name_the_figures_as_not_compared(tmp_path):
    for name, pixel in (("a", b"\x89PNG one"), ("b", b"\x89PNG two")):
        d = tmp_path / name
        d.mkdir()
        (d / "plot.png").write_bytes(pixel)
        (d / "summary.json").write_text(json.dumps({"peak": 1.0, "wall_s": 3.0 if name == "a" else 9.0}))
    res = compare_folders(tmp_path / "a", tmp_path / "b")
    assert res.equal and res.values == 1
    assert res.skipped == ["plot.png (figure)"]
    assert res.skipped_fields == ["summary.json: wall_s"]
    r = cli("compare-outputs", tmp_path / "a", tmp_path / "b")
    assert r.returncode == 0 and "plot.png (figure)" in r.stdout and "wall_s" in r.stdout
    (tmp_path / "a" / "plot.png").unlink()  # only figures: nothing comparable is not "equal"
    (tmp_path / "a" / "summary.json").unlink()
    (tmp_path / "b" / "summary.json").unlink()
    assert cli("compare-outputs", tmp_path / "a", tmp_path / "b").returncode == 3


@pytest.mark.parametrize("write, match", [
    (lambda p: p.write_text("t,tau\n0,1\n1\n"), "1 fields, the header has 2"),
    (lambda p: p.write_bytes(b"t,tau\n0,\xff\xfe\n"), "not a UTF-8 CSV"),
    (lambda p: p.with_suffix(".json").write_text("{not json"), "not a JSON document"),
])
def test_malformed_files_give_a_clear_error(tmp_path, write, match):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        write(tmp_path / name / "t.csv")
    with pytest.raises(ComparisonError, match=match):
        compare_folders(tmp_path / "a", tmp_path / "b")
    r = cli("compare-outputs", tmp_path / "a", tmp_path / "b")
    assert r.returncode == 2 and match.split()[0] in r.stderr and "Traceback" not in r.stderr


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """The same small design study run twice: identical designs, other timings."""
    from parallel_dyn.studies.design.runner import run_study
    tmp = tmp_path_factory.mktemp("guards_studies")
    study = tmp / "s.yaml"
    study.write_text(STUDY)
    for name in ("one", "two"):
        run_study(str(study), output=tmp / name, workers=1, report=False)
    return tmp


STUDY = """schema: 1
name: small
family: 3rrr
parameters:
  vary:
    l1: [0.22, 0.26]
working_mode: paper
motion:
  trajectory: {type: spiral, samples: 50}
distribution: min-force
objectives: [peak_torque]
constraints: {reachable: true, type_II: {min: 0.01}}
search: {method: random, samples: 3, seed: 2}
report: {best: 1, workspace_resolution: 11}
"""


def test_two_identical_design_studies_compare_equal_with_their_timings_named(studies):
    res = compare_folders(studies / "one", studies / "two")
    assert res.equal, res.lines()
    assert "designs.csv: eval_s" in res.skipped_fields
    assert any(f.startswith("summary.json: timing") for f in res.skipped_fields)
    assert any(s.startswith("pareto.png") for s in res.skipped)


# -- bench compare -------------------------------------------------------------------------

def test_unrelated_runs_are_nothing_compared_not_no_regression(suite_out, tmp_path):
    def rename(runs):
        for r in runs:
            r["run_id"] = "x" + r["run_id"]
    _edit(suite_out, tmp_path / "other", rename)
    res = compare_results(suite_out, tmp_path / "other")
    assert not res.comparable and res.matched == []
    r = cli("bench", "compare", suite_out, tmp_path / "other")
    assert r.returncode == 3 and "NOTHING COMPARED" in r.stdout and "no regression" not in r.stdout


def test_a_results_file_that_is_not_json_is_a_clear_error(suite_out, tmp_path):
    shutil.copytree(suite_out, tmp_path / "bad")
    (tmp_path / "bad" / "results.json").write_text("{oops")
    r = cli("bench", "compare", suite_out, tmp_path / "bad")
    assert r.returncode == 2 and "not a JSON document" in r.stderr and "Traceback" not in r.stderr


def test_timing_noise_of_a_loaded_machine_is_not_a_regression(suite_out, tmp_path):
    """Every timing multiplied by a random factor (log-normal, sigma 0.8: a loaded
    machine), one of them 4x: no slowdown decided; the same 4x on a quiet copy is one."""
    rng = np.random.default_rng(7)
    cols = [c for c in TIMINGS if c not in ("speedup", "chunks_us_per_sample")]

    def noisy(runs):
        ok = [r for r in runs if r.get("status") == "ok"]
        base = ok[0]["distribution_us_per_sample"]
        for r in runs:
            for c in cols:
                if isinstance(r.get(c), float):
                    r[c] *= float(np.exp(rng.normal(0, 0.8)))
        ok[0]["distribution_us_per_sample"] = 4 * base
    _edit(suite_out, tmp_path / "noisy", noisy)
    res = compare_results(suite_out, tmp_path / "noisy")
    assert res.timings_compared >= 8 and res.timing_spread > 0.3
    assert res.timing_limit == pytest.approx(1.5 * math.exp(3 * res.timing_spread))
    assert res.slower == [] and res.regressions == 0, res.lines()
    assert cli("bench", "compare", suite_out, tmp_path / "noisy").returncode == 0

    def one(runs):
        ok = [r for r in runs if r.get("status") == "ok"]
        ok[0]["distribution_us_per_sample"] *= 4
    _edit(suite_out, tmp_path / "quiet", one)
    quiet = compare_results(suite_out, tmp_path / "quiet")
    assert quiet.timing_spread == 0 and [s[2] for s in quiet.slower] == ["distribution_us_per_sample"]


def test_quality_flags_name_replays_beyond_the_verify_target(suite_out, tmp_path):
    from parallel_dyn.studies.bench.task import quality_flags
    from parallel_dyn.studies.verify import VerificationTargets
    rows = json.loads((suite_out / "results.json").read_text())["runs"]
    ok = [r for r in rows if r.get("status") == "ok"]
    assert ok and all("quality_flags" in r for r in ok)
    for r in ok:  # the flags are the figures beyond the targets, nothing else
        assert r["quality_flags"] == quality_flags(r)
        beyond = r["replay_pinocchio_error_max"] > VerificationTargets().ee_error
        assert ("replay_pinocchio_error_max" in r["quality_flags"]) == beyond

    def worse(runs):
        okr = [r for r in runs if r.get("status") == "ok"]
        okr[0]["replay_pinocchio_error_max"] = 700 * VerificationTargets().ee_error
        okr[0]["quality_flags"] = quality_flags(okr[0])
    _edit(suite_out, tmp_path / "flagged", worse)
    res = compare_results(suite_out, tmp_path / "flagged")
    assert [f[3] for f in res.flagged] == [True] and res.regressions >= 2
    r = cli("bench", "compare", suite_out, tmp_path / "flagged")
    assert r.returncode == 3 and "FLAGGED" in r.stdout and "replay_pinocchio_error_max" in r.stdout


# -- design study verdicts -----------------------------------------------------------------

def test_no_feasible_design_is_said_with_the_closest_and_its_constraint(tmp_path):
    """The start (l1 = 0.244 m) lies outside the user's bounds and is feasible; no design
    within them meets type II >= 0.5: not '1 feasible', and the start is not chosen."""
    from parallel_dyn.studies.design.runner import run_study
    path = tmp_path / "s.yaml"
    path.write_text(STUDY.replace("l1: [0.22, 0.26]", "l1: [0.30, 0.32]")
                    .replace("type_II: {min: 0.01}", "type_II: {min: 0.5}"))
    table = run_study(str(path), workers=1)
    v = table.verdict()
    assert v["feasible_within_bounds"] == 0 and v["start_within_bounds"] is False
    assert v["verdict"].startswith("no feasible design")
    assert set(v["closest"]["violated"]) == {"type_II"}
    assert v["closest"]["violated"]["type_II"] < 0
    i = table.index(v["closest"]["id"])  # the closest: the largest smallest margin
    inside = np.nonzero(table.in_bounds)[0]
    assert table.margins[i].min() == max(table.margins[k].min() for k in inside)
    assert table.chosen == {} and not table.pareto.any()
    r = cli("design", path, "-o", tmp_path / "out", "--workers", "1", "--json")
    assert r.returncode == 3, r.stderr
    assert "no feasible design" in r.stderr and "type_II" in r.stderr
    summ = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summ["verdict"]["closest"]["id"] == v["closest"]["id"]


def test_a_study_whose_every_design_fails_writes_its_report(tmp_path):
    from parallel_dyn.studies.design.evaluate import new_record
    from parallel_dyn.studies.design.manifest import load_study
    from parallel_dyn.studies.design.report import write_outputs
    from parallel_dyn.studies.design.table import DesignTable, choose
    (tmp_path / "s.yaml").write_text(STUDY)
    study = load_study(tmp_path / "s.yaml")
    recs = []
    for i, l1 in enumerate((0.244, 0.23, 0.25)):
        r = new_record(study, {"l1": l1}, design_id=i, origin="start" if i == 0 else "random")
        r.update(status="failed", reason="RuntimeError: made up")
        recs.append(r)
    table = DesignTable.from_records(study, recs)
    table.chosen = choose(table, 1)
    out = tmp_path / "out"
    out.mkdir()
    write_outputs(study, table, folder=out, report=True)
    assert (out / "pareto.png").stat().st_size > 0
    summ = json.loads((out / "summary.json").read_text())
    assert summ["verdict"]["verdict"].startswith("no feasible design") and summ["failed"] == 3
