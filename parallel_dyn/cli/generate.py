"""``parallel-dyn generate {3rrr,5bar} -o DIR [--l1 ...]``: parametric robot variants."""
from __future__ import annotations

import json


def add_parser(sub):
    p = sub.add_parser("generate", help="write a parametric planar 3-RRR or 5-bar robot folder")
    p.add_argument("kind", choices=("3rrr", "5bar"))
    p.add_argument("-o", "--output", required=True, help="robot folder to write")
    p.add_argument("--l1", type=float, help="proximal link length [m]")
    p.add_argument("--l2", type=float, help="distal link length [m]")
    p.add_argument("--section", type=float, help="bar cross-section [m^2]")
    p.add_argument("--density", type=float, help="bar density [kg/m^3]")
    p.add_argument("--mass", type=float, help="end-effector point mass [kg]")
    p.add_argument("--pivots", help="base pivots as JSON, e.g. '[[0,0.289],[0.25,-0.144],[-0.25,-0.144]]' [m]")
    from ._common import add_json_argument
    add_json_argument(p, "the output folder as JSON")
    return p


def run(args) -> int:
    import math
    from dataclasses import replace

    from ..importers import load_robot
    from ..errors import ParallelDynError
    from ..fileio import check_output_directory, output_directory
    from ..model.generators.planar import (FiveBarParameters, PlanarRRRParameters, write_five_bar,
                              write_planar_rrr)
    check_output_directory(args.output)
    p = PlanarRRRParameters() if args.kind == "3rrr" else FiveBarParameters()
    changes = {}
    for opt in ("l1", "l2", "section", "density", "mass"):
        v = getattr(args, opt)
        if v is None:
            continue
        if not (math.isfinite(v) and v > 0):
            raise ParallelDynError(f"--{opt} must be a positive finite number, got {v}")
        changes[{"mass": "m3" if args.kind == "3rrr" else "m_ee"}.get(opt, opt)] = v
    if args.pivots:
        try:
            piv = tuple(tuple(float(c) for c in pt) for pt in json.loads(args.pivots))
        except (ValueError, TypeError):
            raise ParallelDynError(f"--pivots must be a JSON list of [x, y] pairs, got {args.pivots!r}") from None
        need = "at least 3" if args.kind == "3rrr" else "exactly 2"
        if any(len(pt) != 2 or not all(map(math.isfinite, pt)) for pt in piv) or \
                (len(piv) < 3 if args.kind == "3rrr" else len(piv) != 2):
            raise ParallelDynError(f"--pivots for {args.kind} needs {need} finite [x, y] pairs [m], "
                                   f"got {args.pivots}")
        changes["pivots"] = piv
        changes["working_mode"] = tuple(p.working_mode[i % len(p.working_mode)] for i in range(len(piv)))
    p = replace(p, **changes)
    with output_directory(args.output) as stage:
        try:
            folder = write_planar_rrr(stage, p) if args.kind == "3rrr" else write_five_bar(stage, p)
        except ValueError as exc:
            raise ParallelDynError(f"these parameters do not assemble: {exc}") from None
        load_robot(folder)  # the generated robot must load and assemble
    from ._common import emit_json, info
    info(f"wrote {args.kind} to {args.output}")
    if args.json:
        emit_json({"output": str(args.output), "kind": args.kind})
    return 0
