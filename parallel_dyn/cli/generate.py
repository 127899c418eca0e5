"""``parallel-dyn generate KIND -o DIR [options]``: parametric robot variants.

Kinds: the families of :mod:`parallel_dyn.model.generators.registry` (``3rrr``,
``5bar`` (planar, point end effector), ``3rrr_platform`` (planar n-RRR with a platform),
``delta`` (rotary delta), ``stewart`` (n-UPS Gough-Stewart platform, ``--legs 6`` or
more, even), ``3prr`` (planar 3-PRR), ``linear_delta``, and any family registered there).
Any numeric parameter of the kind's parameter class is set with ``--set NAME=VALUE``
(SI units, repeatable; an unknown name lists the valid ones). The planar kinds keep
their shortcuts ``--l1 --l2 --section --density --mass --pivots``. The written robot
is loaded (it must assemble) before the folder is published.
"""
from __future__ import annotations

import json

#: The planar shortcuts (3rrr and 5bar only).
PLANAR_OPTIONS = ("l1", "l2", "section", "density", "mass", "pivots")


def add_parser(sub):
    p = sub.add_parser("generate", help="write a parametric robot folder (planar 3-RRR, 5-bar, "
                                        "Gough-Stewart, 3-PRR, deltas)",
                       description="Write a robot folder (robot.urdf + robot.yaml) of a "
                                   "parametric mechanism. Numeric parameters: --set NAME=VALUE "
                                   "(SI units).")
    from ..model.generators.registry import GENERATORS
    p.add_argument("kind", choices=tuple(GENERATORS))
    p.add_argument("-o", "--output", required=True, help="robot folder to write")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="params",
                   help="a numeric parameter of the kind (SI units), e.g. --set rod_length=0.32; "
                        "repeatable")
    p.add_argument("--legs", type=int, help="stewart: number of legs, even, at least 6 "
                                            "(default 6; more than 6 is actuation redundancy)")
    p.add_argument("--l1", type=float, help="3rrr/5bar: proximal link length [m]")
    p.add_argument("--l2", type=float, help="3rrr/5bar: distal link length [m]")
    p.add_argument("--section", type=float, help="3rrr/5bar: bar cross-section [m^2]")
    p.add_argument("--density", type=float, help="3rrr/5bar: bar density [kg/m^3]")
    p.add_argument("--mass", type=float, help="3rrr/5bar: end-effector point mass [kg]")
    p.add_argument("--pivots", help="3rrr/5bar: base pivots as JSON, e.g. "
                                    "'[[0,0.289],[0.25,-0.144],[-0.25,-0.144]]' [m]")
    from ._common import add_json_argument
    add_json_argument(p, "the output folder as JSON")
    return p


def numeric_fields(cls) -> dict[str, type]:
    """{name: int or float} of a parameter dataclass's scalar numeric fields."""
    import dataclasses
    out = {}
    for f in dataclasses.fields(cls):
        default = f.default
        if isinstance(default, bool):
            continue
        if isinstance(default, (int, float)) or (default is None and "float" in str(f.type)):
            out[f.name] = int if isinstance(default, int) else float
    return out


def parse_settings(items, cls, kind: str) -> dict:
    """--set NAME=VALUE items -> {name: value}; ParallelDynError naming the valid names."""
    import math

    from ..errors import ParallelDynError, choices_text
    fields = numeric_fields(cls)
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or name not in fields:
            raise ParallelDynError(f"--set {item!r}: {kind} has no numeric parameter "
                                   f"{name!r}; valid: {choices_text(sorted(fields))}")
        try:  # no digit separators: '0_0.5' is a typo, not 0.5
            value = fields[name](text) if "_" not in text else fields[name]("x")
        except ValueError:
            raise ParallelDynError(f"--set {name}: {text!r} is not a "
                                   f"{'whole number' if fields[name] is int else 'number'}") from None
        if not math.isfinite(value):
            raise ParallelDynError(f"--set {name}: the value must be finite, got {text!r}")
        if name in out:
            raise ParallelDynError(f"--set {name} is given twice")
        out[name] = value
    return out


def _planar_changes(args, p) -> dict:
    """The planar shortcuts (--l1 ... --pivots) as parameter changes."""
    import math

    from ..errors import ParallelDynError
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
    return changes


def run(args) -> int:
    from dataclasses import replace

    from ..errors import ParallelDynError, RobotDescriptionError
    from ..fileio import check_output_directory, output_directory
    from ..importers import load_robot
    from ..model.generators.registry import get_generator
    check_output_directory(args.output)
    family = get_generator(args.kind)
    cls, writer = family.parameters, family.writer
    p = cls()
    used = [o for o in PLANAR_OPTIONS if getattr(args, o) is not None]
    if used and args.kind not in ("3rrr", "5bar"):
        raise ParallelDynError(f"--{used[0]} applies to 3rrr and 5bar only; for {args.kind} use "
                               "--set NAME=VALUE")
    if args.legs is not None and args.kind != "stewart":
        raise ParallelDynError("--legs applies to stewart only")
    changes = _planar_changes(args, p) if args.kind in ("3rrr", "5bar") else {}
    if args.legs is not None:
        if args.legs < 6 or args.legs % 2:
            raise ParallelDynError(f"--legs must be an even number of at least 6, got {args.legs}")
        changes["pairs"] = args.legs // 2
    settings = parse_settings(args.params, cls, args.kind)
    if "pairs" in settings and "pairs" in changes:
        raise ParallelDynError("give the number of legs once: --legs or --set pairs=N")
    changes.update(settings)
    if args.kind == "stewart" and changes.get("pairs", 3) < 3:
        raise ParallelDynError(f"a Gough-Stewart platform needs at least 6 legs (3 pairs), got "
                               f"pairs={changes['pairs']}")
    try:
        p = replace(p, **changes)
    except (TypeError, ValueError) as exc:
        raise ParallelDynError(f"invalid parameters for {args.kind}: {exc}") from None
    with output_directory(args.output) as stage:
        try:
            folder = writer(stage, p)
        except (ValueError, ZeroDivisionError) as exc:
            raise ParallelDynError(f"these parameters do not assemble: {exc}") from None
        try:
            load_robot(folder)  # the generated robot must load and assemble
        except RobotDescriptionError as exc:  # named by its target, not the staging folder
            raise RobotDescriptionError(f"generated for {args.output}", exc.problems) from None
    from ._common import emit_json, info
    info(f"wrote {args.kind} to {args.output}")
    if args.json:
        emit_json({"output": str(args.output), "kind": args.kind})
    return 0
