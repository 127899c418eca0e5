"""``parallel-dyn list``: the robot catalog."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("list", help="list the built-in robots with DOF, loops and actuation sets")
    p.add_argument("--json", action="store_true", help="print the catalog as JSON")
    return p


def run(args) -> int:
    import json

    from ..catalog import catalog
    entries = catalog()
    if args.json:
        print(json.dumps(entries, indent=2))
        return 0
    print(f"{'robot':<22} {'dof':>3} {'loops':>5} {'rows':>4}  actuation sets  [source]")
    for e in entries:
        if "error" in e:
            print(f"{e['name']:<22} failed to load: {e['error']}")
            continue
        sets = "; ".join(f"{k}: {','.join(v)}" for k, v in e["actuation_sets"].items())
        print(f"{e['name']:<22} {e['dof']:>3} {e['loops']:>5} {e['constraint_rows']:>4}  {sets}  [{e['source']}]")
    return 0
