"""Every script in examples/ runs (with an output folder under tmp) and writes what it says."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))

#: Files each example must leave in its output folder.
EXPECTED = {
    "paper_study.py": ["summary.json", "joints.csv", "modes/min-force/torques.csv", "fig7_torques.png"],
    "custom_3rrr.py": ["robot/robot.urdf", "robot/robot.yaml"],
    "five_bar_inverse_dynamics.py": ["torques.csv", "joint_forces.csv", "summary.json"],
    "viewer_html.py": ["3rrr_min-force.html", "3rrr_min-power.html"],
    "control_loop.py": ["torques.csv", "summary.json"],
}


def test_every_example_is_listed():
    assert sorted(p.name for p in SCRIPTS) == sorted(EXPECTED)


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(script), str(out)], capture_output=True, text=True,
                          timeout=1800, cwd=tmp_path)
    assert proc.returncode == 0, f"{script.name} failed:\n{proc.stderr[-3000:]}"
    assert proc.stdout.strip(), f"{script.name} printed nothing"
    for rel in EXPECTED[script.name]:
        assert (out / rel).is_file(), f"{script.name} did not write {rel}"
