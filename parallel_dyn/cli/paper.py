"""``parallel-dyn paper -o DIR``: the paper's 3-RRR study, end to end."""
from __future__ import annotations

import json


def add_parser(sub):
    p = sub.add_parser("paper", help="reproduce the paper's 3-RRR study (sections 3-6)",
                       description="Track the reference spiral on the 3-RRR, distribute the torques in "
                                   "every mode, and write CSV, summary.json and figures to DIR.")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--samples", type=int, default=1000, help="trajectory samples (default 1000)")
    p.add_argument("--robot", default="3rrr", help="robot (default: the paper's 3rrr)")
    p.add_argument("--no-svg", action="store_true", help="PNG figures only")
    return p


def run(args) -> int:
    from ..errors import ParallelDynError
    from ..fileio import output_directory
    from ..study import run_paper_study
    from ._common import info
    if args.samples < 2:
        raise ParallelDynError(f"--samples must be at least 2, got {args.samples}")
    with output_directory(args.output) as stage:
        summary = run_paper_study(stage, robot_name=args.robot, samples=args.samples,
                                  svg=not args.no_svg)
    r = summary["ratios"]
    info(f"wrote the study to {args.output}")
    print(json.dumps({"ratios": r, "peaks_N_m": {m: s["max_torque_peak_N_m"]
                                                  for m, s in summary["modes"].items()}}, indent=2))
    return 0
