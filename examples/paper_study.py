"""The paper's 3-RRR study in a few lines: spiral, four distribution modes, figures.

    python examples/paper_study.py [OUTPUT_DIR]

Writes trajectory.csv, joints.csv, modes/<mode>/{torques,joint_forces}.csv, the
figures and summary.json into OUTPUT_DIR (default: results/examples/paper), then
prints how much the redundant modes lower the peak torque and passive forces.
A coarse run (200 samples, a 31 x 31 workspace grid) keeps it quick;
``parallel-dyn paper -o DIR`` is the full study.
"""
import sys
from pathlib import Path

from parallel_dyn.studies.paper import run_paper_study

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/paper")
out.mkdir(parents=True, exist_ok=True)
summary = run_paper_study(out, samples=200, svg=False, workspace_resolution=31)

for mode, s in summary["modes"].items():
    print(f"{mode:>14}: peak torque {s['max_effort_peak']:.4f} {s['max_effort_peak_unit']}, "
          f"peak passive force {s['max_passive_force_peak_N']:.4f} N")
for name, ratio in summary["ratios"].items():
    print(f"{name}: {ratio:.3f}")
print(f"files in {out}")
