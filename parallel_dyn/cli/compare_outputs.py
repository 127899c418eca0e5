"""``parallel-dyn compare-outputs OLD NEW [--rtol R]``: two output folders, value by value.

Exit status 0 when every CSV and JSON value agrees within the tolerance; 3 when
something differs or is missing, or when nothing was comparable (two empty folders,
folders sharing no result file); 2 on bad input (not a folder, a malformed file).
What was not compared (figures, reports, journals, the machine's description,
wall-clock columns and keys) is named in the report, never counted as a difference.
"""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("compare-outputs", help="compare two output folders value by value",
                       description="Compare every CSV and JSON file below two output folders "
                                   "(a CSV column relative to its own scale, a JSON number "
                                   "relative to itself; figures, timings and the environment "
                                   "named as not compared). Exit status 0 equal, 3 different "
                                   "or nothing comparable, 2 on bad input.")
    p.add_argument("old", help="the reference folder")
    p.add_argument("new", help="the folder to check")
    p.add_argument("--rtol", type=float, default=1e-12,
                   help="relative tolerance (default 1e-12)")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    return p


def run(args) -> int:
    from ..errors import ParallelDynError
    from ..report.compare import compare_folders
    if not args.rtol >= 0:
        raise ParallelDynError(f"--rtol must be a number >= 0, got {args.rtol}")
    res = compare_folders(args.old, args.new, rtol=args.rtol)
    if args.json:
        from ._common import emit_json
        emit_json(res.as_dict())
    else:
        print("\n".join(res.lines()))
    return 0 if res.equal else 3
