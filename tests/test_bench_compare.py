"""``parallel-dyn bench compare``: runs matched, timing ratios, changed figures (issue 11, part 4)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
import yaml

from parallel_dyn.studies.bench.compare import compare_results
from parallel_dyn.studies.bench.manifest import load_manifest
from parallel_dyn.studies.bench.runner import run_suite


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("compare")
    m = tmp / "suite.yaml"
    m.write_text(yaml.safe_dump({"robots": ["3rrr", "5bar"], "trajectories": ["circle:samples=20"],
                                 "distributions": ["non-redundant", "min-norm"]}))
    out = tmp / "old"
    run_suite(load_manifest(m), out, report=False)
    return out


def _edit(src, dst, fn):
    shutil.copytree(src, dst)
    doc = json.loads((dst / "results.json").read_text())
    fn(doc["runs"])
    (dst / "results.json").write_text(json.dumps(doc))
    return doc["runs"]


def test_a_folder_against_itself_is_unchanged(results):
    res = compare_results(results, results)
    assert res.unchanged and res.regressions == 0 and len(res.matched) == 3
    r = cli("bench", "compare", results, results)
    assert r.returncode == 0 and "no regression, no change" in r.stdout


def test_one_timing_doubled_is_exactly_that_run(results, tmp_path):
    def double(runs):
        runs[1]["distribution_us_per_sample"] *= 2
    runs = _edit(results, tmp_path / "new", double)
    res = compare_results(results, tmp_path / "new")
    assert [(s[0], s[2]) for s in res.slower] == [(runs[1]["run_id"], "distribution_us_per_sample")]
    assert res.slower[0][5] == pytest.approx(2.0)
    assert not res.changed and not res.faster and res.regressions == 1
    r = cli("bench", "compare", results, tmp_path / "new", "--json")
    assert r.returncode == 3
    out = json.loads(r.stdout)
    assert [s["run_id"] for s in out["slower"]] == [runs[1]["run_id"]]
    # a looser threshold, or timings off, lets it pass
    assert cli("bench", "compare", results, tmp_path / "new", "--time-threshold", "2.5").returncode == 0
    assert cli("bench", "compare", results, tmp_path / "new", "--no-timing").returncode == 0


def test_changed_figures_and_status(results, tmp_path):
    def change(runs):
        runs[0]["effort_peak"] *= 1 + 1e-6
        runs[2]["status"] = "error"
        runs[2]["error"] = "made up"
    runs = _edit(results, tmp_path / "new", change)
    res = compare_results(results, tmp_path / "new")
    assert [(c[0], c[2]) for c in res.changed] == [(runs[0]["run_id"], "effort_peak")]
    assert [(s[0], s[2], s[3]) for s in res.status] == [(runs[2]["run_id"], "ok", "error")]
    assert res.regressions == 2
    assert compare_results(results, tmp_path / "new", rtol=1e-5).regressions == 1
    r = cli("bench", "compare", results, tmp_path / "missing")
    assert r.returncode == 2 and "not a 'parallel-dyn bench' output folder" in r.stderr
