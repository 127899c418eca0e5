"""The CSV writer's two formatters (kernels.csv_rows): the compiled one (shortest
round-trip text, src/csv_format.cpp) and the Python one (``%.17g``, numpy.savetxt)
write tables that parse back to the same doubles, bit for bit.

Independent checks: every value is parsed back by Python's own ``float`` (the CLI's
readers, fileio and report.compare) and by ``numpy.loadtxt``; "shortest" is checked
against Python's ``repr`` (David Gay's shortest round-trip digits, another
implementation than std::to_chars).
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from parallel_dyn import kernels
from parallel_dyn.report import tables

COMPILED = kernels.compiled_or_none()
needs_compiled = pytest.mark.skipif(COMPILED is None and not os.environ.get(
    "PARALLEL_DYN_REQUIRE_COMPILED"), reason="compiled kernels unavailable")

SPECIAL = np.array([0.0, -0.0, 1.0, -1.0, 0.1, 1 / 3, 123.0, 1e5, 1e16, 2.0 ** 53, 2.0 ** 53 + 2,
                    1e20, 1e-7, 1e300, -1e-300, 5e-324, -5e-324, 2.2250738585072014e-308,
                    2.225073858507201e-308, np.finfo(float).max, -np.finfo(float).max,
                    np.finfo(float).tiny, np.finfo(float).eps, np.pi, -np.e * 1e-200,
                    np.inf, -np.inf])


def hostile_table(seed: int, rows: int = 400, cols: int = 7) -> np.ndarray:
    """Random doubles of every kind: uniform random bit patterns (every exponent,
    subnormals, NaNs and infinities among them), integer-valued floats, subnormals,
    huge and tiny magnitudes, signed zeros and the special values above."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2 ** 64, size=(rows, cols), dtype=np.uint64, endpoint=False)
    t = bits.view(np.float64).copy()
    kind = rng.integers(0, 6, size=t.shape)
    t[kind == 1] = rng.integers(-10 ** 6, 10 ** 6, size=(kind == 1).sum()).astype(float)
    t[kind == 2] = rng.normal(size=(kind == 2).sum()) * 10.0 ** rng.integers(
        -320, 300, size=(kind == 2).sum())
    t[kind == 3] = rng.integers(1, 2 ** 52, size=(kind == 3).sum()) * 5e-324  # subnormal
    t[kind == 4] = rng.normal(size=(kind == 4).sum())  # the typical result
    t.flat[:SPECIAL.size] = SPECIAL
    t.flat[SPECIAL.size] = np.nan
    t.flat[SPECIAL.size + 1] = -np.nan
    return t


def parse(text: bytes, cols: int) -> np.ndarray:
    """The values of CSV text, read by Python's float (as the project's readers)."""
    rows = [line.split(",") for line in text.decode("ascii").splitlines()]
    assert all(len(r) == cols for r in rows)
    return np.array([[float(v) for v in r] for r in rows]).reshape(len(rows), cols)


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal doubles bit for bit (signed zeros told apart), every NaN equal to a NaN."""
    nan = np.isnan(a)
    return a.shape == b.shape and np.array_equal(nan, np.isnan(b)) and np.array_equal(
        a[~nan].view(np.uint64), b[~nan].view(np.uint64))


def significant_digits(text: str) -> int:
    mantissa = text.lstrip("-").split("e")[0].replace(".", "")
    return len(mantissa.strip("0")) or 1


def test_python_formatter_is_savetxt_at_17_digits():
    import io
    t = hostile_table(0, 30, 4)
    buf = io.StringIO()
    np.savetxt(buf, t, delimiter=",", fmt="%.17g")
    assert kernels.python.csv_rows(t) == buf.getvalue().encode()
    assert same_bits(parse(kernels.python.csv_rows(t), 4), np.where(np.isnan(t), np.nan, t))


@needs_compiled
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_compiled_and_python_text_parse_to_the_same_bits(seed):
    t = hostile_table(seed)
    fast, ref = COMPILED.csv_rows(t), kernels.python.csv_rows(t)
    assert fast != ref  # other digits (the shortest ones) ...
    back = parse(fast, t.shape[1])
    assert same_bits(back, parse(ref, t.shape[1]))  # ... the same doubles
    assert same_bits(back, t)  # which are the table's, signed zeros and subnormals included
    assert same_bits(np.loadtxt(fast.decode().splitlines(), delimiter=","), t)


@needs_compiled
def test_compiled_text_is_the_shortest_round_trip():
    """std::to_chars' shortest text: the fewer characters of fixed and scientific
    notation, the scientific one with repr's (shortest round-trip) digits; the fixed
    one either those digits or, for a large integer value, its exact integer."""
    t = hostile_table(4, 200, 5)
    values = COMPILED.csv_rows(t).decode().replace("\n", ",").split(",")[:-1]
    for x, text in zip(t.ravel(), values):
        if not np.isfinite(x):
            continue
        digits = significant_digits(repr(float(x)))
        scientific = format(float(x), f".{digits - 1}e")
        assert float(scientific) == x and len(text) <= len(scientific), (x, text)
        assert len(text) <= len(repr(float(x))), (x, text)
        if "e" in text or "." in text or abs(x) < 2.0 ** 53:
            assert significant_digits(text) == digits, (x, text)
        else:  # a large integer value in fixed notation: its exact digits
            assert int(text) == int(x), (x, text)
    assert COMPILED.csv_rows(np.array([[0.1, -0.0, 1e20, 5e-324, 123.0, 1e5, 0.5, 2.0 ** 63]])) \
        == b"0.1,-0,1e+20,5e-324,123,1e+05,0.5,9223372036854775808\n"


@needs_compiled
def test_non_finite_values_are_written_as_the_python_path_writes_them():
    t = np.array([[np.inf, -np.inf, np.nan, -np.nan, np.float64(np.nan) * -1]])
    neg_payload = np.array([0xFFF8000000000123], dtype=np.uint64).view(np.float64)
    t = np.column_stack([t, neg_payload[None, :]])
    assert COMPILED.csv_rows(t) == kernels.python.csv_rows(t) == b"inf,-inf,nan,nan,nan,nan\n"


@needs_compiled
def test_shapes_and_layouts():
    t = hostile_table(5, 20, 3)
    assert same_bits(parse(COMPILED.csv_rows(t.T), 20), t.T)  # a non-contiguous view
    col = t[:, 1]  # one value per row, as numpy.savetxt writes a 1-D table
    assert same_bits(parse(COMPILED.csv_rows(col), 1), col[:, None])
    assert COMPILED.csv_rows(np.empty((0, 4))) == kernels.python.csv_rows(np.empty((0, 4))) == b""
    assert COMPILED.csv_rows(np.empty((3, 0))) == kernels.python.csv_rows(np.empty((3, 0)))
    with pytest.raises(ValueError):
        COMPILED.csv_rows(np.zeros((2, 2, 2)))
    assert same_bits(parse(COMPILED.csv_rows(np.arange(6).reshape(2, 3)), 3),
                     np.arange(6.0).reshape(2, 3))  # integers become doubles


@needs_compiled
@pytest.mark.parametrize("chunk", [7, tables.CSV_CHUNK_ROWS])
def test_write_csv_files_of_both_backends_hold_the_same_values(tmp_path, monkeypatch, chunk):
    monkeypatch.setattr(tables, "CSV_CHUNK_ROWS", chunk)
    t = hostile_table(6, 50, 4)
    files = {}
    for impl in ("python", "compiled"):
        old = kernels.use(impl)
        try:
            files[impl] = tmp_path / f"{impl}.csv"
            tables.write_csv(files[impl], ["a", "b", "c", "d"], t)
        finally:
            kernels.use(old)
    heads = [f.read_text().splitlines()[0] for f in files.values()]
    assert heads == ["a,b,c,d"] * 2
    py, cc = (f.read_bytes().split(b"\n", 1)[1] for f in files.values())
    assert cc == COMPILED.csv_rows(t)  # chunks change no byte
    assert same_bits(parse(cc, 4), parse(py, 4)) and same_bits(parse(cc, 4), t)
    assert not list(tmp_path.glob(".*.tmp"))


@needs_compiled
def test_inverse_dynamics_files_of_both_writers_are_the_same_values(tmp_path, rrr):
    """One result, written by each backend's writer: every CSV value the same bits."""
    from parallel_dyn.dynamics.pipeline import inverse_dynamics
    from parallel_dyn.trajectories.base import reference_spiral
    res = inverse_dynamics(rrr, reference_spiral(300), "min-force")
    for impl in ("python", "compiled"):
        old = kernels.use(impl)
        try:
            tables.write_inverse_dynamics(res, tmp_path / impl, plots=False, robot=rrr)
        finally:
            kernels.use(old)
    for name in ("torques.csv", "joint_forces.csv", "joints.csv"):
        a, b = ((tmp_path / impl / name).read_bytes().split(b"\n", 1) for impl in
                ("python", "compiled"))
        assert a[0] == b[0]
        cols = a[0].count(b",") + 1
        assert same_bits(parse(a[1], cols), parse(b[1], cols)), name
    assert (tmp_path / "python" / "summary.json").read_bytes() == \
        (tmp_path / "compiled" / "summary.json").read_bytes()


def test_cli_on_python_kernels_writes_the_values_of_the_compiled_ones(tmp_path):
    """The no-compiler path (PARALLEL_DYN_KERNELS=python) end to end: the CLI's files
    hold the values of the default backend's to compare-outputs' 1e-12."""
    base = [sys.executable, "-m", "parallel_dyn", "inverse-dynamics", "3rrr", "--trajectory",
            "spiral:samples=200", "--distribution", "min-force", "--no-plots", "--quiet", "-o"]
    env = {k: v for k, v in os.environ.items() if k != kernels.KERNELS_ENV}
    r1 = subprocess.run(base + [str(tmp_path / "default")], capture_output=True, text=True,
                        timeout=600, env=env)
    r2 = subprocess.run(base + [str(tmp_path / "python")], capture_output=True, text=True,
                        timeout=600, env={**env, kernels.KERNELS_ENV: "python"})
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    row = (tmp_path / "python" / "torques.csv").read_text().splitlines()[2].split(",")
    assert max(map(significant_digits, row)) == 17  # written at %.17g, by the Python path
    r = subprocess.run([sys.executable, "-m", "parallel_dyn", "compare-outputs",
                        str(tmp_path / "python"), str(tmp_path / "default"), "--rtol", "1e-12"],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert " 0 beyond tolerance" in r.stdout
