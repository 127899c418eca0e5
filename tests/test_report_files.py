"""Result files: a CSV written in chunks is the same file as one written at once."""
from __future__ import annotations

import io

import numpy as np
import pytest

from parallel_dyn import kernels
from parallel_dyn.report import tables


@pytest.mark.parametrize("impl", ["python", "compiled"])
def test_chunked_csv_equals_the_one_shot_text(tmp_path, monkeypatch, impl):
    """Chunks change no byte; the Python writer's text is numpy.savetxt's at %.17g (the
    compiled one's, the same values: tests/test_csv_writer.py)."""
    if impl == "compiled" and kernels.compiled_or_none() is None:
        pytest.skip("compiled kernels unavailable")
    monkeypatch.setattr(tables, "CSV_CHUNK_ROWS", 7)  # many chunks, a partial last one
    table = np.random.default_rng(1).normal(size=(50, 3)) * np.array([1e-300, 1.0, 1e300])
    old = kernels.use(impl)
    try:
        tables.write_csv(tmp_path / "t.csv", ["a", "b", "c"], table)
        one_shot = kernels.csv_rows(table)
    finally:
        kernels.use(old)
    assert (tmp_path / "t.csv").read_bytes() == b"a,b,c\n" + one_shot
    if impl == "python":
        buf = io.StringIO()
        np.savetxt(buf, table, delimiter=",", header="a,b,c", comments="", fmt="%.17g")
        assert (tmp_path / "t.csv").read_text() == buf.getvalue()
    back = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    assert np.array_equal(back, table)  # every double round-trips
    assert not list(tmp_path.glob(".t.csv.*"))  # no temporary file left


def test_compare_outputs_command(tmp_path, capsys):
    """Equal folders exit 0; one value changed by 1e-9 (relative) exits 3 naming it."""
    from parallel_dyn.cli import main
    old, new = tmp_path / "old", tmp_path / "new"
    for folder, scale in ((old, 1.0), (new, 1.0 + 1e-9)):
        folder.mkdir()
        tables.write_csv(folder / "t.csv", ["t", "tau"], np.array([[0.0, 1.0], [1.0, 2.0 * scale]]))
    assert main(["compare-outputs", str(old), str(old)]) == 0
    assert "0 beyond tolerance" in capsys.readouterr().out
    assert main(["compare-outputs", str(new), str(old)]) == 3
    out = capsys.readouterr().out
    assert "t.csv row 2 column tau" in out and "1 beyond tolerance" in out
    assert main(["compare-outputs", str(new), str(old), "--rtol", "1e-8"]) == 0
