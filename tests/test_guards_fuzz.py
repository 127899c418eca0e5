"""Property and fuzz tests of the new entry points (issue 18, part 10): suite manifests,
design studies, the YAML reader, the control-rate controller and the comparisons.

Hypothesis draws the inputs (derandomised: every run feeds the same ones; bounded
examples, so the suite stays fast). The properties: a document is either accepted or
refused with the library's error listing its problems, never another exception; the
controller returns finite torques within the limits that satisfy the equations of
motion, or raises the library's error, in bounded time; a comparison of a folder with
itself is equal, one changed value is found and named, malformed files are refused
with ComparisonError.
"""
from __future__ import annotations

import string
import tempfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import parallel_dyn as pd  # noqa: E402
from parallel_dyn.errors import ComparisonError, ParallelDynError  # noqa: E402
from parallel_dyn.importers.robot_yaml import YamlProblem, parse_yaml_text  # noqa: E402
from parallel_dyn.report.compare import compare_folders  # noqa: E402
from parallel_dyn.studies.bench.manifest import KEYS, ManifestError, parse_manifest  # noqa: E402
from parallel_dyn.studies.design.manifest import parse_study  # noqa: E402
from parallel_dyn.studies.design.study import StudyError  # noqa: E402

FAST = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                    st.floats(allow_nan=True, allow_infinity=True),
                    st.text(string.printable, max_size=12),
                    st.sampled_from(["3rrr", "5bar", "catalog", "all", "auto", "robot", "none",
                                     "min-force", "circle:size=0.2", "pinocchio", "1e300",
                                     "0_0.5", "spiral", "grid", "random", "nsga2", "3rrr_paper"]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(string.ascii_lowercase + "_", max_size=8),
                                                 inner, max_size=4)), max_leaves=12)


@FAST
@given(st.dictionaries(st.sampled_from(KEYS + ("extra", "robot")), values, max_size=8))
def test_any_manifest_document_is_a_suite_or_a_manifest_error(doc):
    try:
        suite = parse_manifest(doc, base=Path(tempfile.gettempdir()))
    except ManifestError as exc:
        assert exc.problems and all(isinstance(p, str) and p for p in exc.problems)
        return
    assert suite.robots and suite.trajectories and suite.samples and suite.distributions
    assert all(2 <= n <= 1_000_000 for n in suite.samples)


STUDY_KEYS = ("schema", "name", "family", "parameters", "working_mode", "motion",
              "distribution", "objectives", "constraints", "search", "report", "extra")


@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.dictionaries(st.sampled_from(STUDY_KEYS), values, max_size=8),
       st.sampled_from(["3rrr", "5bar", "nosuch"]),
       st.one_of(st.floats(-1e301, 1e301, allow_nan=False), st.text(max_size=6)))
def test_any_study_document_is_a_study_or_a_study_error(doc, family, bound):
    doc = {**doc, "family": family,
           "parameters": {"vary": {"l1": [0.2, bound]}}, "objectives": ["peak_torque"],
           "motion": {"trajectory": {"type": "spiral", "samples": 50}}}
    try:
        study = parse_study(doc)
    except StudyError as exc:
        assert exc.problems and all(isinstance(p, str) and p for p in exc.problems)
        return
    for b in study.vary:  # accepted bounds are finite, ordered and plausible
        assert np.isfinite([b.low, b.high]).all() and b.low < b.high and abs(b.high) <= 1e4


yaml_tokens = st.sampled_from(["a: 1\n", "a: 1\n", "- x\n", "b: &x [1, 2]\n", "c: *x\n",
                               "{", "}", "[", "]", ": ", "0_0.5", "1:30", "!!python/object:os.system",
                               "\t", "? ", "---\n", "k: [[[[[[[[", "\x00", "'", '"', "&a ", "*a"])


@FAST
@given(st.lists(yaml_tokens, max_size=30))
def test_the_strict_yaml_reader_reads_or_refuses_any_text(tokens):
    text = "".join(tokens)
    try:
        doc = parse_yaml_text(text, "fuzz.yaml")
    except YamlProblem as exc:
        assert str(exc).startswith("fuzz.yaml")
        return

    def numbers(x):  # nothing read with digit separators or base 60
        if isinstance(x, dict):
            return [v for k, w in x.items() for v in numbers(k) + numbers(w)]
        if isinstance(x, list):
            return [v for w in x for v in numbers(w)]
        return [x]
    assert "0_0.5" not in text or 0.5 not in numbers(doc)


# -- the controller ------------------------------------------------------------------------

ROBOT = pd.load_robot("3rrr")
SPIRAL = pd.reference_spiral(25)


def _eom_residual(ctl) -> float:
    """|M a + h - S^T tau - K^T lambda| / scale at the controller's last solution (an
    independent Pinocchio RNEA with the loop forces), relative to the torques."""
    import pinocchio as pin
    robot = ctl.robot
    rnea = pin.rnea(robot.model, robot.model.createData(), ctl.q, ctl.v, ctl.a)
    S = robot.selection(ctl.actuated)
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, ctl.q[None])
    K = robot.loops.jacobian_batch(fb)[0]
    r = rnea - S.T @ ctl.tau - K.T @ ctl.loop_forces
    return float(np.abs(r).max() / max(1.0, np.abs(rnea).max()))


magnitudes = st.floats(-16, 12).map(lambda e: 10.0 ** e)


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(st.integers(0, 24), st.tuples(magnitudes, magnitudes), st.tuples(st.sampled_from([-1, 1]),
                                                                         st.sampled_from([-1, 1])))
def test_the_controller_returns_a_solution_or_the_librarys_error(k, mag, sign):
    ctl = pd.InverseDynamicsController(ROBOT, "min-force")
    ctl(SPIRAL.x[k], SPIRAL.x_dot[k], SPIRAL.x_ddot[k])
    xdd = np.array(mag) * np.array(sign)
    try:
        tau, w = ctl(SPIRAL.x[k], SPIRAL.x_dot[k], xdd)
    except ParallelDynError:
        return
    lim = 1000.0 * (1 + 1e-9)
    assert np.all(np.isfinite(tau)) and np.all(np.isfinite(w)) and np.abs(tau).max() <= lim
    kind = max(1.0, float(np.abs(xdd).max()))
    assert _eom_residual(ctl) <= 1e-9 * kind


# -- the comparisons -----------------------------------------------------------------------

tables = st.integers(1, 5).flatmap(lambda ncol: st.lists(
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=ncol, max_size=ncol),
    min_size=1, max_size=8))


def _write(folder: Path, rows, header=None):
    folder.mkdir(parents=True, exist_ok=True)
    header = header or [f"c{j}" for j in range(len(rows[0]))]
    lines = [",".join(header)] + [",".join(repr(v) for v in r) for r in rows]
    (folder / "t.csv").write_text("\n".join(lines) + "\n")


@FAST
@given(tables, st.data())
def test_a_folder_equals_itself_and_one_changed_value_is_named(rows, data):
    with tempfile.TemporaryDirectory() as tmp:
        a, b = Path(tmp) / "a", Path(tmp) / "b"
        _write(a, rows)
        res = compare_folders(a, a)
        assert res.equal and res.comparable and res.values == len(rows) * len(rows[0])
        i = data.draw(st.integers(0, len(rows) - 1))
        j = data.draw(st.integers(0, len(rows[0]) - 1))
        changed = [list(r) for r in rows]
        scale = max(1e-300, max(abs(r[j]) for r in rows))
        changed[i][j] = rows[i][j] + 1e-6 * scale + 1e-6
        _write(b, changed)
        out = compare_folders(a, b, rtol=1e-9)
        assert not out.equal
        assert any(f"row {i + 1} column c{j}" in d for d in out.differences)


@FAST
@given(st.binary(max_size=200), st.sampled_from(["t.csv", "s.json"]))
def test_malformed_files_are_refused_with_a_comparison_error(blob, name):
    with tempfile.TemporaryDirectory() as tmp:
        for f in ("a", "b"):
            (Path(tmp) / f).mkdir()
            (Path(tmp) / f / name).write_bytes(blob)
        try:
            res = compare_folders(Path(tmp) / "a", Path(tmp) / "b")
        except ComparisonError as exc:
            assert name in str(exc)
            return
        assert res.equal or not res.comparable  # the same bytes on both sides
