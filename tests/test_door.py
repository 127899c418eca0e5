"""At the user's door (issue 17): what a fresh clone promises holds without anything
outside it; the README's snippet prints what docs/paper-study.md quotes; a closed pipe
ends a command quietly; a wrong environment variable is one error naming it; a missing
optional engine is said once; the build's extra is the build's requirements."""
from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
import tomllib
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_same_generated

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "parallel_dyn"


def _cli(*args, env=None, **kw):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=1800,
                          env={**os.environ, **(env or {})}, **kw)


# -- 1. nothing outside the clone ----------------------------------------------------------------

def test_no_user_text_points_outside_the_clone():
    """README, docs, examples, tests and the package's text name no file beside the
    repository (../shared, the reference notes): a user's clone has none of them."""
    outside = re.compile(r"\.\./shared|/work/shared|paper-notes\.md|pinocchio-notes\.md|"
                         r"anchors\.md|DESIGN\.md")
    found = []
    files = [REPO / "README.md", *REPO.glob("docs/*.md"), *REPO.glob("examples/*.py"),
             *REPO.glob("tests/*.py"), *PACKAGE.rglob("*.py"), REPO / ".ci" / "run"]
    for path in files:
        if path == Path(__file__).resolve():
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            # the catalog's lookup beside the repository is code, not a pointer for a reader
            if outside.search(line) and "thirdparty" not in line:
                found.append(f"{path.relative_to(REPO)}:{n}: {line.strip()}")
    assert not found, "\n".join(found)


def test_the_paper_is_described_in_the_docs():
    """docs/paper-study.md carries the paper's parameters and the reference spiral, and they
    are the ones the code uses (robots/3rrr, pd.reference_spiral)."""
    import parallel_dyn as pd
    from parallel_dyn.model.generators.planar import PAPER_PIVOTS, PlanarRRRParameters
    text = (REPO / "docs" / "paper-study.md").read_text()
    p = PlanarRRRParameters()
    assert "A1 (0, 289), A2 (250, -144), A3 (-250, -144) mm" in text
    np.testing.assert_allclose(np.array(PAPER_PIVOTS) * 1e3, [[0, 289], [250, -144], [-250, -144]])
    assert "l1 = l2 = 244 mm" in text and p.l1 == p.l2 == pytest.approx(0.244)
    assert "40 mm^2" in text and p.section == pytest.approx(40e-6)
    assert "0.0027 g/mm^3" in text and p.density == pytest.approx(2700.0)
    assert "26.352 g" in text and p.link_mass(p.l1) == pytest.approx(26.352e-3)
    sp = pd.reference_spiral()
    np.testing.assert_allclose(sp.x[-1] * 1e3, [-14.42, 36.15], atol=1e-12)
    theta_f = np.arctan2(36.15, -14.42) + 2 * np.pi
    assert f"theta_f = atan2(36.15, -14.42) + 2 pi = {theta_f:.4f} rad" in text
    assert f"c = |P_f| / theta_f = {np.hypot(-14.42, 36.15) / theta_f:.4f} mm/rad" in text
    assert len(sp.t) == 1000 and sp.t[-1] == pytest.approx(0.5)
    assert "Slips in the paper's equations" in text


def test_readme_snippet_prints_the_peaks_of_the_paper_study():
    """README's Python snippet, run as written, prints peak |tau| per actuator, and they are
    the min-force row of docs/paper-study.md (10^8 micro-N*mm = 0.1 N*m)."""
    readme = (REPO / "README.md").read_text()
    snippet = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    out = io.StringIO()
    with redirect_stdout(out):
        exec(compile(snippet, "README.md", "exec"), {})
    printed = np.array(out.getvalue().strip().strip("[]").split(), float)
    row = re.search(r"\| 2 redundant, min passive-joint force \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|",
                    (REPO / "docs" / "paper-study.md").read_text())
    quoted = np.array(row.groups(), float) * 0.1  # [N*m]
    np.testing.assert_allclose(printed, quoted, atol=0.0051 * 0.1)  # the doc's 3 digits
    comment = re.search(r"peak \|tau\| of A1, A2, A3 \[N\*m\]: ([\d. ]+)", snippet).group(1)
    np.testing.assert_allclose(np.array(comment.split(), float), printed, atol=5e-4)


def test_ci_script_says_in_one_line_that_the_models_are_missing(tmp_path):
    """.ci/run looks for example-parallel-robots before the build: missing outside CI is one
    line and the run goes on (here stopped at the build by a pip that records its call);
    missing under CI is one error line, exit 2, before anything is built."""
    fake_bin = tmp_path / "bin"
    fake_bin.mkdir()
    log = tmp_path / "calls"
    for tool in ("python3", "nproc"):  # record what would run, never build
        (fake_bin / tool).write_text(f"#!/bin/sh\necho {tool} \"$@\" >> {log}\nexit 1\n")
        (fake_bin / tool).chmod(0o755)
    env = {"PATH": f"{fake_bin}:/usr/bin:/bin", "HOME": str(tmp_path),
           "PARALLEL_DYN_THIRDPARTY": str(tmp_path / "no_such_folder")}
    run = subprocess.run(["bash", str(REPO / ".ci" / "run")], env=env, capture_output=True,
                         text=True, timeout=600)
    lines = [ln for ln in run.stderr.splitlines() if "example-parallel-robots" in ln]
    assert len(lines) == 1 and "its tests will skip" in lines[0], run.stderr
    assert "python3 -m pip install" in log.read_text()  # it went on to the build
    log.unlink()
    ci = subprocess.run(["bash", str(REPO / ".ci" / "run")], env={**env, "CI": "true"},
                        capture_output=True, text=True, timeout=1800)
    assert ci.returncode == 2 and ci.stderr.count("\n") == 1, ci.stderr
    assert "required under CI" in ci.stderr and "PARALLEL_DYN_THIRDPARTY" in ci.stderr
    assert not log.exists()  # nothing was installed or built


# -- 2. generated files as values ------------------------------------------------------------------

def test_generated_files_compare_as_values_and_still_see_a_difference():
    """The comparison of committed generated files ignores 0.0 against -0.0 and a last-digit
    difference, and nothing else."""
    from parallel_dyn.model.generators.spatial import DeltaParameters, delta_urdf, delta_yaml, dump_yaml
    text = dump_yaml(delta_yaml(DeltaParameters()), "parallel_dyn.model.generators.spatial")
    assert "-0.0" not in text and re.search(r": 0\.0\n", text)
    assert_same_generated(text, re.sub(r": 0\.0\n", ": -0.0\n", text), "robot.yaml")
    assert_same_generated(text, text.replace("-9.81", "-9.810000000000001"), "robot.yaml")
    for changed in (text.replace("-9.81", "-9.8"), text.replace("0.5183264872", "0.5183264873")):
        with pytest.raises(AssertionError):
            assert_same_generated(text, changed, "robot.yaml")
    urdf = delta_urdf(DeltaParameters())
    assert_same_generated(urdf, urdf, "robot.urdf")
    with pytest.raises(AssertionError):
        assert_same_generated(urdf, urdf.replace('mass value="', 'mass value="1', 1), "robot.urdf")


# -- 4. a closed pipe, wrong environment variables, a missing optional engine ------------------------

def _to_closed_pipe(*args, **kw):
    """Run a command whose stdout is a pipe nobody reads (as `| head` leaves it)."""
    r, w = os.pipe()
    os.close(r)
    try:
        return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)], stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=1800, **kw)
    finally:
        os.close(w)


@pytest.mark.parametrize("args", [("list",), ("info", "3rrr", "--json"), ("list", "--json")])
def test_a_closed_pipe_ends_quietly_with_0(args):
    run = _to_closed_pipe(*args)
    assert run.returncode == 0 and run.stderr == "", run.stderr


def test_a_closed_pipe_after_the_files_are_written(tmp_path):
    """inverse-dynamics --json | head: the files are complete, the pipe is not an error."""
    run = _to_closed_pipe("inverse-dynamics", "5bar", "--trajectory", "circle:samples=20",
                          "--distribution", "non-redundant", "--no-plots", "-o", tmp_path / "o",
                          "--json")
    assert run.returncode == 0 and "error" not in run.stderr, run.stderr
    assert json.loads((tmp_path / "o" / "summary.json").read_text())


def test_every_variable_the_package_reads_is_listed():
    """cli.environment lists (and checks) every PARALLEL_DYN_* variable read in the package;
    the others are the test suite's."""
    from parallel_dyn.cli.environment import VARIABLES
    read = set()
    for path in PACKAGE.rglob("*.py"):
        read |= set(re.findall(r"PARALLEL_DYN_[A-Z_]+[A-Z]", path.read_text(encoding="utf-8")))
    for_tests = {"PARALLEL_DYN_DESIGN_TEST_CRASH_ONCE", "PARALLEL_DYN_REQUIRE_THIRDPARTY",
                 "PARALLEL_DYN_REQUIRE_COMPILED"}
    assert read - for_tests == set(VARIABLES)


BAD_SETTINGS = [
    ("PARALLEL_DYN_KERNELS", "pyhton", "python, compiled"),
    ("PARALLEL_DYN_THREADS", "0", "a positive integer"),
    ("PARALLEL_DYN_THREADS", "two", "a positive integer"),
    ("PARALLEL_DYN_CHUNK", "-3", "a positive number of samples"),
    ("PARALLEL_DYN_LOG", "verbose", "debug, info, warning, error"),
    ("PARALLEL_DYN_ROBOTS", "/no/such/robots", "folders of robot folders"),
    ("PARALLEL_DYN_THIRDPARTY", "/no/such/robots", "example-parallel-robots"),
]


@pytest.mark.parametrize("name, value, valid", BAD_SETTINGS, ids=[f"{n}={v}" for n, v, _ in BAD_SETTINGS])
def test_a_wrong_environment_variable_is_one_error_naming_it(tmp_path, name, value, valid):
    run = _cli("inverse-dynamics", "3rrr", "--trajectory", "spiral", "--distribution", "min-norm",
               "-o", tmp_path / "out", env={name: value})
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert f"${name}={value!r}" in run.stderr or f"${name} names {value!r}" in run.stderr
    assert "valid: " in run.stderr and valid in run.stderr and "assemble" not in run.stderr
    assert not (tmp_path / "out").exists()
    assert _cli("--help", env={name: value}).returncode == 0  # help still works


def test_the_library_names_a_wrong_robots_folder(monkeypatch, tmp_path):
    from parallel_dyn.errors import SettingError
    from parallel_dyn.importers import load_robot
    monkeypatch.setenv("PARALLEL_DYN_ROBOTS", str(tmp_path / "typo"))
    with pytest.raises(SettingError, match=r"\$PARALLEL_DYN_ROBOTS names .*typo.*not a folder"):
        load_robot("my_robot")
    monkeypatch.setenv("PARALLEL_DYN_ROBOTS", str(tmp_path))  # an existing folder: fine
    assert load_robot("5bar").dof == 2


def test_the_library_names_a_wrong_kernel_setting():
    """pd.load_robot under a typo of $PARALLEL_DYN_KERNELS: the kernels' error, not a robot
    that 'does not assemble'."""
    code = ("import parallel_dyn as pd\n"
            "from parallel_dyn.kernels import KernelsUnavailableError\n"
            "try:\n    pd.load_robot('3rrr')\n"
            "except KernelsUnavailableError as e:\n    print('ok', e)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=1800,
                         env={**os.environ, "PARALLEL_DYN_KERNELS": "pyhton"})
    assert run.stdout.startswith("ok ") and "'pyhton'" in run.stdout, run.stdout + run.stderr


def test_the_paper_study_names_a_missing_mujoco_once(tmp_path):
    """Without mujoco the replay runs in our engine alone, and says so once on stderr and in
    summary.json (verification.engines_missing)."""
    out = tmp_path / "paper"
    code = ("import sys; sys.modules['mujoco'] = None  # as if not installed\n"
            "from parallel_dyn.cli import main\n"
            f"sys.exit(main(['paper', '-o', {str(out)!r}, '--samples', '40', '--no-svg']))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=1800)
    assert run.returncode in (0, 3), run.stderr  # 3: 40 samples are too coarse for the targets
    assert run.stderr.count("mujoco is not installed") == 1, run.stderr
    ver = json.loads((out / "summary.json").read_text())["verification"]
    assert ver["engines"] == ["pinocchio"]
    assert "mujoco is not installed" in ver["engines_missing"]["mujoco"]


# -- 3. the build ------------------------------------------------------------------------------------

def test_the_build_extra_is_the_build_requirements():
    """`pip install -e ".[build]"` (part of .[test]) puts the build's own requirements in the
    environment, so that a rebuild with --no-build-isolation finds them where the last one did
    (README, "Rebuilding"): the two lists must not drift apart."""
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    requires = sorted(meta["build-system"]["requires"])
    extras = meta["project"]["optional-dependencies"]
    assert sorted(extras["build"]) == requires
    assert set(requires) <= set(extras["test"])
