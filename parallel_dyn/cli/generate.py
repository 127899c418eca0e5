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
    return p


def run(args) -> int:
    from dataclasses import replace

    from ..errors import ParallelDynError
    from ..generators import (FiveBarParameters, PlanarRRRParameters, write_five_bar,
                              write_planar_rrr)
    p = PlanarRRRParameters() if args.kind == "3rrr" else FiveBarParameters()
    changes = {k: getattr(args, k) for k in ("l1", "l2", "section", "density") if getattr(args, k) is not None}
    if args.mass is not None:
        changes["m3" if args.kind == "3rrr" else "m_ee"] = args.mass
    if args.pivots:
        try:
            piv = tuple(tuple(float(c) for c in pt) for pt in json.loads(args.pivots))
        except (ValueError, TypeError):
            raise ParallelDynError(f"--pivots must be a JSON list of [x, y] pairs, got {args.pivots!r}") from None
        changes["pivots"] = piv
        changes["working_mode"] = tuple(p.working_mode[i % len(p.working_mode)] for i in range(len(piv)))
    for k, v in changes.items():
        if k not in ("pivots", "working_mode") and not v > 0:
            raise ParallelDynError(f"--{k} must be positive, got {v}")
    p = replace(p, **changes)
    try:
        folder = write_planar_rrr(args.output, p) if args.kind == "3rrr" else write_five_bar(args.output, p)
    except ValueError as exc:
        raise ParallelDynError(f"these parameters do not assemble: {exc}") from None
    from ..description import load_robot
    load_robot(folder)
    print(folder)
    return 0
