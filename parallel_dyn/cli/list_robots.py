"""``parallel-dyn list``: the robot catalog (built-in, third-party and SDF robots)."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("list", help="list every robot with DOF, loops, actuation sets and source")
    p.add_argument("--json", action="store_true", help="print the catalog as JSON")
    return p


def run(args) -> int:
    import warnings

    from ..importers import catalog_summaries
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # simplifications are in each entry's metadata
        entries = catalog_summaries()
    if args.json:
        from ._common import emit_json
        emit_json(entries)
        return 0
    print(f"{'robot':<28} {'dof':>3} {'loops':>5} {'rows':>4} {'nv':>3}  actuation sets  [source]")
    for e in entries:
        if "error" in e:
            print(f"{e['name']:<28} fails to load: {e['error'].splitlines()[0]}")
            continue
        sets = "; ".join(f"{k}: {','.join(v)}" for k, v in e["actuation_sets"].items())
        print(f"{e['name']:<28} {e['dof']:>3} {e['loops']:>5} {e['constraint_rows']:>4} "
              f"{e['nv']:>3}  {sets}  [{e['source']}]")
    return 0
