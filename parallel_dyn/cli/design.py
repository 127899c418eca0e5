"""``parallel-dyn design STUDY.yaml -o DIR``: a design study over a parametric robot family.

STUDY is a study YAML file (docs/design-studies.md) or the name of a built-in example
(``3rrr_paper``). The study is validated first (every problem listed, exit status 2,
nothing written). Results go to DIR as they come; running the same command again
resumes an interrupted study (``--restart`` discards what is there). Exit status: 0
done; 2 bad input; 3 the study ran but no design meets every constraint.
"""
from __future__ import annotations

from ._common import add_json_argument, add_quiet_argument, info, progress, quiet


def add_parser(sub):
    p = sub.add_parser(
        "design", help="design study: explore a robot family, Pareto front, best designs",
        description="Evaluate the designs of a parametric robot family that a study YAML "
                    "describes (grid, random sweep or NSGA-II), on this machine or a Dask "
                    "cluster; write the designs table, the Pareto front, the best designs as "
                    "robot folders and a report.")
    p.add_argument("study", help="study YAML file, or a built-in example name "
                                 "(see docs/design-studies.md)")
    p.add_argument("-o", "--output", required=True,
                   help="study folder (resumed when it holds this study's results)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the embedded Dask cluster (default: every core; "
                        "1 runs in this process)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:8786) "
                                       "instead of the embedded cluster")
    p.add_argument("--restart", action="store_true",
                   help="discard the results already in the study folder")
    p.add_argument("--no-report", action="store_true",
                   help="write the table, plots and robot folders but not the report")
    add_json_argument(p, "the output folder, the counts and the chosen designs as JSON")
    add_quiet_argument(p)
    p.epilog = ("Exit status: 0 done; 2 bad input (nothing evaluated); 3 no design meets "
                "every constraint (files written).")
    return p


def run(args) -> int:
    from ..studies.design.manifest import load_study
    from ..studies.design.runner import planned_designs, run_study
    from ..studies.executor import _check_workers
    study = load_study(args.study)  # every problem, before any work
    if args.scheduler is None:
        _check_workers(args.workers)
    with progress(f"design study {study.name}", planned_designs(study) or 0,
                  quiet=quiet(args)) as advance:
        table = run_study(study, output=args.output, workers=args.workers,
                          scheduler=args.scheduler, restart=args.restart,
                          report=not args.no_report, progress=advance,
                          stage=None if quiet(args) else
                          lambda text: info(f"design study {study.name}: {text}"))
    feasible = int(table.searched_feasible.sum())
    report = "" if args.no_report else ", report.md, report.html"
    info(f"{len(table)} designs, {feasible} feasible within the bounds, "
         f"{int(table.pareto.sum())} on the Pareto front; wrote designs.csv, summary.json, "
         f"pareto.png, robots/{report} to {args.output}")
    info(f"  verdict: {table.verdict_line()}")
    for label, did in table.chosen.items():
        row = table.row(did)
        objs = ", ".join(f"{n} = {row[n]:.6g}" for n in table.objective_names)
        info(f"  {label}: design {did}: {objs}")
    if not feasible:
        info("parallel-dyn design: warning: no feasible design within the bounds")
    if args.json:
        from ._common import emit_json
        emit_json({"output": str(args.output), "designs": len(table), "feasible": feasible,
                   "verdict": table.verdict(),
                   "pareto_ids": [int(i) for i in table.ids[table.pareto]],
                   "chosen": {k: table.row(v) for k, v in table.chosen.items()}})
    return 0 if feasible else 3
