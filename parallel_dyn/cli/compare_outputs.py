"""``parallel-dyn compare-outputs OLD NEW [--rtol R]``: two output folders, value by value.

Exit status 0 when every CSV and JSON value agrees within the tolerance (wall-clock
timings are skipped), 3 when something differs or is missing (listed on stdout).
"""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("compare-outputs", help="compare two output folders value by value",
                       description="Compare every CSV and JSON file below two output folders "
                                   "(a CSV column relative to its own scale, a JSON number "
                                   "relative to itself; timings skipped). Exit status 0 "
                                   "equal, 3 different, 2 on bad input.")
    p.add_argument("old", help="the reference folder")
    p.add_argument("new", help="the folder to check")
    p.add_argument("--rtol", type=float, default=1e-12,
                   help="relative tolerance (default 1e-12)")
    return p


def run(args) -> int:
    from pathlib import Path

    from ..errors import ParallelDynError
    from ..report.compare import compare_folders
    for name in (args.old, args.new):
        if not Path(name).is_dir():
            raise ParallelDynError(f"'{name}' is not a folder: give two output folders")
    if not args.rtol >= 0:
        raise ParallelDynError(f"--rtol must be a number >= 0, got {args.rtol}")
    res = compare_folders(args.old, args.new, rtol=args.rtol)
    print("\n".join(res.lines()))
    return 0 if res.equal else 3
