"""``parallel-dyn bench SUITE -o DIR`` and ``parallel-dyn bench compare OLD NEW``.

Exit status: 0 when every run succeeded (or was unsupported or skipped, with its
reason in the table); 3 when a run failed or the suite was interrupted (the tables
are written either way), or, for ``compare``, when there is a regression or no run
is in both folders (nothing compared); 2 on bad input (a manifest problem: every
problem listed, nothing run; a folder that is not a suite's output).
"""
from __future__ import annotations

from ._common import add_quiet_argument, info


def add_parser(sub):
    p = sub.add_parser(
        "bench", help="run a benchmark suite (robots x trajectories x distributions), or compare "
                      "two suite results",
        description="Run SUITE (a built-in suite: paper, catalog, scaling, distributions, "
                    "pipeline; or a YAML manifest, see docs/bench.md) into DIR: results.csv, "
                    "results.json, environment.json, report.md, report.html. Rerunning into the "
                    "same DIR runs only what is missing. 'bench compare OLD NEW' compares two "
                    "result folders run by run (exit 3 on a regression).")
    p.add_argument("suite", metavar="SUITE", help="built-in suite name or manifest file; or "
                                                  "'compare' followed by OLD NEW")
    p.add_argument("folders", nargs="*", metavar="DIR", help="(compare) OLD and NEW folders")
    p.add_argument("-o", "--output", help="output folder (required to run a suite; an earlier "
                                          "run of it there is resumed)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes (default 1: in this process; a Dask LocalCluster "
                        "otherwise)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler "
                                                          "(tcp://host:8786) instead")
    p.add_argument("--samples", help="override the manifest's samples: N or N,N,...")
    p.add_argument("--repeats", type=int, help="override the manifest's repeats")
    p.add_argument("--fresh", action="store_true", help="start over instead of resuming")
    p.add_argument("--retry-failed", action="store_true", help="run failed rows again on resume")
    p.add_argument("--no-report", action="store_true", help="tables only (no report.md/html)")
    add_quiet_argument(p)
    g = p.add_argument_group("compare")
    g.add_argument("--time-threshold", type=float, default=1.5,
                   help="new/old timing ratio counted as a slowdown (default 1.5)")
    g.add_argument("--quality-rtol", type=float, default=1e-9,
                   help="relative change of a quality figure counted as a change (default 1e-9)")
    g.add_argument("--min-us", type=float, default=0.5,
                   help="timings below this [us/sample] in both folders are ignored (default 0.5)")
    g.add_argument("--noise-z", type=float, default=3.0,
                   help="a timing counts as slower beyond the threshold times exp(z * spread), "
                        "the spread being that of every compared timing's log ratio "
                        "(default z = 3; 0: the threshold alone)")
    g.add_argument("--no-timing", action="store_true", help="compare quality figures only")
    g.add_argument("--json", action="store_true", help="print the comparison as JSON")
    return p


def _compare(args) -> int:

    from ..errors import ParallelDynError
    from ..studies.bench.compare import compare_results
    if len(args.folders) != 2:
        raise ParallelDynError("bench compare needs two folders: OLD NEW")
    res = compare_results(args.folders[0], args.folders[1], time_threshold=args.time_threshold,
                          rtol=args.quality_rtol, min_us=args.min_us, timings=not args.no_timing,
                          noise_z=args.noise_z)
    if args.json:
        from ._common import emit_json
        emit_json(res.as_dict())
    else:
        print("\n".join(res.lines()))
    return 3 if res.regressions or not res.comparable else 0


def run(args) -> int:
    from ..errors import ParallelDynError
    from ..fileio import check_output_directory
    from ..studies.bench.manifest import load_manifest
    from ..studies.bench.runner import run_suite
    from ._common import progress, quiet
    if args.suite == "compare":
        return _compare(args)
    if args.folders:
        raise ParallelDynError(f"unexpected argument(s) {args.folders}; give one SUITE and -o DIR")
    if not args.output:
        raise ParallelDynError("bench SUITE needs -o DIR (the output folder)")
    if args.workers < 1:
        raise ParallelDynError(f"--workers must be at least 1, got {args.workers}")
    suite = load_manifest(args.suite)  # every manifest problem, before any work
    if args.samples:
        try:
            suite.samples = [int(s) for s in args.samples.split(",")]
        except ValueError:
            raise ParallelDynError(f"--samples takes N or N,N,... (whole numbers), got "
                                   f"{args.samples!r}") from None
        if any(s < 2 for s in suite.samples):
            raise ParallelDynError(f"--samples must be at least 2, got {args.samples}")
    if args.repeats is not None:
        if args.repeats < 1:
            raise ParallelDynError(f"--repeats must be at least 1, got {args.repeats}")
        suite.repeats = args.repeats
    check_output_directory(args.output)
    from ..studies.bench.plan import plan
    runs, rows = plan(suite)
    with progress(f"suite {suite.name}", len(runs) + len(rows), quiet=quiet(args)) as advance:
        outcome = run_suite(suite, args.output, workers=args.workers, scheduler=args.scheduler,
                            fresh=args.fresh, retry_failed=args.retry_failed,
                            report=not args.no_report, progress=lambda: advance(None))
    c = outcome.counts
    info(f"suite {suite.name}: {len(outcome.rows)} runs ({outcome.executed} run now): {c['ok']} ok, "
         f"{c['error']} failed, {c['unsupported']} unsupported, {c['skipped']} skipped; wrote "
         f"results.csv, results.json, report.html to {args.output}")
    for r in outcome.rows:
        if r.get("status") == "error":
            info(f"  failed: {r.get('robot')} {r.get('trajectory', '')} {r.get('distribution', '')}"
                 f": {r.get('error_stage')}: {(r.get('error') or '').splitlines()[0][:200]}")
    return 3 if c["error"] or not outcome.complete else 0
