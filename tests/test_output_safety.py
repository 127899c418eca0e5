"""A user's files are never destroyed by an output folder (issue 9, part 3).

An earlier output is replaced only while it holds nothing but the files its manifest
lists, unchanged; an input read from inside the output folder is never deleted;
staging folders that a SIGKILL left behind are cleaned up by the next run.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from parallel_dyn.errors import OutputError
from parallel_dyn.fileio import MARKER, check_output_directory, output_directory


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=1800)


def write_output(path: Path, files: dict[str, str]) -> None:
    with output_directory(path) as stage:
        for name, text in files.items():
            (stage / name).parent.mkdir(parents=True, exist_ok=True)
            (stage / name).write_text(text)


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_the_manifest_lists_every_file_with_its_hash(tmp_path):
    import hashlib
    out = tmp_path / "out"
    write_output(out, {"a.csv": "1,2\n", "sub/b.json": "{}"})
    manifest = json.loads((out / MARKER).read_text())
    assert manifest["folders"] == ["sub"]
    assert manifest["files"]["a.csv"] == {"size": 4, "sha256": hashlib.sha256(b"1,2\n").hexdigest()}
    assert set(manifest["files"]) == {"a.csv", "sub/b.json"}


def test_a_previous_output_is_replaced_as_a_whole(tmp_path):
    out = tmp_path / "out"
    write_output(out, {"a.csv": "old", "only_old.csv": "x"})
    write_output(out, {"a.csv": "new"})
    assert (out / "a.csv").read_text() == "new" and not (out / "only_old.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no hidden leftovers


@pytest.mark.parametrize("change, message", [
    (lambda out: (out / "notes.txt").write_text("mine"), "holds 'notes.txt', which parallel_dyn did not write"),
    (lambda out: (out / "sub" / "mine.csv").write_text("mine"), "holds 'sub/mine.csv'"),
    (lambda out: (out / "mydir").mkdir(), "holds the folder 'mydir'"),
    (lambda out: (out / "a.csv").write_text("edited by hand"), "'a.csv' was changed"),
    (lambda out: (out / MARKER).write_text("written by parallel_dyn\n"), "not a manifest"),
])
def test_a_folder_with_anything_else_is_refused_and_left_intact(tmp_path, change, message):
    out = tmp_path / "out"
    write_output(out, {"a.csv": "old", "sub/b.csv": "b"})
    change(out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(OutputError, match=message):
        write_output(out, {"a.csv": "new"})
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_rerun_into_a_folder_holding_a_user_file_via_the_cli(tmp_path):
    out = tmp_path / "gen"
    assert cli("generate", "3rrr", "-o", out).returncode == 0
    (out / "my_notes.txt").write_text("keep me")
    r = cli("generate", "5bar", "-o", out)
    assert r.returncode == 2 and "my_notes.txt" in r.stderr and "Traceback" not in r.stderr
    assert (out / "my_notes.txt").read_text() == "keep me"
    assert "A3" in (out / "robot.yaml").read_text()  # still the 3-RRR, not the 5-bar


def test_an_input_inside_the_output_folder_is_never_deleted(tmp_path):
    """The torques a previous run wrote, replayed with -o into the same folder: the
    folder holds only its own files, but one of them is this run's input."""
    out = tmp_path / "id"
    r = cli("inverse-dynamics", "3rrr", "--trajectory", "spiral", "--distribution",
            "non-redundant", "--no-plots", "-o", out)
    assert r.returncode == 0, r.stderr
    torques = (out / "torques.csv").read_text()
    r = cli("simulate", "3rrr", "--torques", out / "torques.csv", "-o", out)
    assert r.returncode == 2 and "contains the input" in r.stderr and "Traceback" not in r.stderr
    assert (out / "torques.csv").read_text() == torques
    with pytest.raises(OutputError, match="contains the input"):
        check_output_directory(tmp_path, inputs=[out / "torques.csv"])


def test_staging_folders_of_a_killed_run_are_cleaned_up(tmp_path):
    out = tmp_path / "out"
    pid = dead_pid()
    stale = tmp_path / f".out.partial.{pid}.abc123"
    stale.mkdir()
    (stale / "half.csv").write_text("1,2")
    alive = tmp_path / f".out.partial.{os.getppid()}.xyz"  # a live process's: kept
    alive.mkdir()
    write_output(out, {"a.csv": "x"})
    assert not stale.exists() and alive.exists()
    # a swap interrupted after the old output moved away: it is put back, then replaced
    write_output(out, {"a.csv": "first"})
    old = tmp_path / f".out.old.{dead_pid()}.q1"
    old.mkdir()
    os.replace(out, old / "previous")
    write_output(out, {"a.csv": "second"})
    assert (out / "a.csv").read_text() == "second" and not old.exists()


def test_names_too_long_and_unwritable_places_are_refused_before_the_work(tmp_path):
    with pytest.raises(OutputError, match="bytes"):
        check_output_directory(tmp_path / ("x" * 300))
    with pytest.raises(OutputError, match="at most"):
        check_output_directory(tmp_path / ("y" * 240))
    with pytest.raises(OutputError, match="not writable"):
        check_output_directory("/proc/parallel_dyn_out")
    r = cli("inverse-dynamics", "3rrr", "--trajectory", "spiral", "--distribution", "min-norm",
            "-o", tmp_path / ("z" * 300))
    assert r.returncode == 2 and "bytes" in r.stderr and "Traceback" not in r.stderr


def test_a_journal_the_tool_appends_to_stays_its_own(tmp_path):
    """A file declared mutable (the bench journal, appended run by run after the folder
    is published) may change; the other files may not."""
    out = tmp_path / "suite"
    with output_directory(out, mutable=("runs.jsonl",)) as stage:
        (stage / "runs.jsonl").write_text('{"run": 1}\n')
        (stage / "results.csv").write_text("a\n")
    with (out / "runs.jsonl").open("a") as fh:
        fh.write('{"run": 2}\n')
    check_output_directory(out)  # still a folder of ours
    (out / "results.csv").write_text("edited\n")
    with pytest.raises(OutputError, match="'results.csv' was changed"):
        check_output_directory(out)
