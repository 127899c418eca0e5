"""Result files: a CSV written in chunks is the same file as one written at once."""
from __future__ import annotations

import io

import numpy as np

from parallel_dyn.report import tables


def test_chunked_csv_equals_the_one_shot_text(tmp_path, monkeypatch):
    monkeypatch.setattr(tables, "CSV_CHUNK_ROWS", 7)  # many chunks, a partial last one
    table = np.random.default_rng(1).normal(size=(50, 3)) * np.array([1e-300, 1.0, 1e300])
    tables.write_csv(tmp_path / "t.csv", ["a", "b", "c"], table)
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", header="a,b,c", comments="", fmt="%.17g")
    assert (tmp_path / "t.csv").read_text() == buf.getvalue()
    back = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    assert np.array_equal(back, table)  # %.17g round-trips every double
    assert not list(tmp_path.glob(".t.csv.*"))  # no temporary file left
