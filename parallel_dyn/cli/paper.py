"""``parallel-dyn paper -o DIR``: the paper's 3-RRR study, end to end."""
from __future__ import annotations

from ._common import add_json_argument, add_output_argument, add_quiet_argument


def add_parser(sub):
    p = sub.add_parser("paper", help="reproduce the paper's 3-RRR study (sections 3-6)",
                       description="Track the reference spiral on the 3-RRR, distribute the torques in "
                                   "every mode, replay them in our simulator and MuJoCo, and write CSV, "
                                   "summary.json and the figures to DIR. Exit status 3 when the "
                                   "replay misses its targets.")
    add_output_argument(p)
    p.add_argument("--samples", type=int, default=1000, help="trajectory samples (default 1000)")
    p.add_argument("--no-svg", action="store_true", help="PNG figures only")
    p.add_argument("--no-verification", action="store_true",
                   help="skip section 6 (the replay in our simulator and MuJoCo)")
    add_json_argument(p, "the ratios between modes and the peak torques as JSON")
    add_quiet_argument(p)
    return p


def run(args) -> int:
    from ..errors import ParallelDynError
    from ..fileio import check_output_directory, output_directory
    from ..studies.paper import PAPER_STAGES, run_paper_study
    from ._common import emit_json, info, progress, quiet
    if args.samples < 2:
        raise ParallelDynError(f"--samples must be at least 2, got {args.samples}")
    check_output_directory(args.output)
    with progress("paper study", len(PAPER_STAGES), stages=PAPER_STAGES,
                  quiet=quiet(args)) as advance, \
            output_directory(args.output) as stage:
        summary = run_paper_study(stage, samples=args.samples, svg=not args.no_svg,
                                  verification=not args.no_verification, progress=advance)
    r = summary["ratios"]
    info(f"wrote the study to {args.output}")
    if args.json:
        emit_json({"output": str(args.output), "ratios": r,
                   "max_effort_peak": {m: s["max_effort_peak"] for m, s in summary["modes"].items()},
                   "max_effort_peak_unit": {m: s["max_effort_peak_unit"]
                                            for m, s in summary["modes"].items()}})
    ver = summary.get("verification")
    if ver is not None and not ver["all_targets_met"]:
        worst = {m: v["pinocchio"]["max_error_mm"] for m, v in ver.items()
                 if isinstance(v, dict) and "pinocchio" in v}
        info(f"verification: the replayed motion misses its targets {ver['targets']} "
             f"(max end-effector error per mode [mm]: {worst}); with {args.samples} samples the "
             "torque table may be too coarse to represent the motion")
        return 3
    return 0
