"""``parallel-dyn info ROBOT [--json]``: what a trajectory for ROBOT can be made of."""
from __future__ import annotations

from ._common import robot_command_parser


def add_parser(sub):
    p = robot_command_parser(
        sub, "info", help="a robot's task coordinates, working modes, actuation sets "
                          "and reach",
        description="Print ROBOT's task coordinates (with units), every working "
                    "mode assembled (task values, configuration, type I "
                    "measure), the actuation sets with the distribution "
                    "objectives each allows, and a reach estimate around the "
                    "working mode, so a trajectory can be written by hand.")
    p.add_argument("--working-mode", help="mode of the reach estimate (default: the robot's first)")
    p.add_argument("--no-reach", action="store_true", help="skip the reach estimate (faster)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    return p


def _num(v: float) -> str:
    return f"{v:.6g}"


def text(info: dict) -> str:
    """The human-readable form of :func:`parallel_dyn.dynamics.describe.robot_info`."""
    from ..units import effort_quantity
    units = {c["name"]: c["unit"] for c in info["task"]["coordinates"]}
    out = [f"robot {info['robot']}" + (f"  [{info['source']}]" if info["source"] else ""),
           f"  DOF {info['dof']}; tree: {info['joints']} joints, nq {info['nq']}, nv {info['nv']}; "
           f"loops: {len(info['loops'])} ({info['constraint_rows']} rows)"]
    for lp in info["loops"]:
        out.append(f"    {lp['name']}: {lp['type']} ({lp['rows']} rows) {lp['frames'][0]} - "
                   f"{lp['frames'][1]}")
    out.append(f"task: frame {info['task']['frame']}, coordinates "
               + ", ".join(f"{c} [{u}]" for c, u in units.items()))
    out.append("actuation sets:")
    for a in info["actuation_sets"]:
        red = f", redundancy {a['redundancy']}" if a["redundancy"] > 0 else ""
        obj = ", ".join(a["objectives"]) or "none (fewer actuators than DOF)"
        quantity = effort_quantity(a["effort_unit"].split(" or "))
        out.append(f"  {a['name']}: {', '.join(a['joints'])} ({a['actuators']} actuators{red}, "
                   f"{quantity}s [{a['effort_unit']}]); "
                   f"distributions: {obj}")
    out.append("passive joints: " + (", ".join(info["passive_joints"]) or "none"))
    lim, eu = info["limits"], info["effort_units"]
    out.append("limits: " + (", ".join(f"{j} [{lo:g}, {hi:g}] {eu[j]}" for j, (lo, hi) in lim.items())
                             or "none"))
    out.append("working modes (assembled):")
    for k, m in enumerate(info["working_modes"]):
        head = f"  {m['name']}" + (" (the default)" if k == 0 and m["name"] != "default" else "")
        if "error" in m:
            out.append(f"{head}: does not assemble: {m['error']}")
            continue
        task = ", ".join(f"{c} = {_num(v)} {units[c]}" for c, v in m["task"].items())
        t1 = m["type_I"]
        sign = f"det [K; J] {'>' if t1['det_sign'] > 0 else '<'} 0, " if "det_sign" in t1 else ""
        out.append(f"{head}: {task}")
        out.append(f"      {sign}conditioning {t1['conditioning']:.3g} (0 at a type I singularity)")
        cfg = ", ".join(f"{j} = {_num(v) if not isinstance(v, list) else [float(_num(x)) for x in v]}"
                        for j, v in m["configuration"].items())
        out.append(f"      joints: {cfg}")
        out += [f"      warning: {w}" for w in m.get("warnings", [])]
    if "reach" in info:
        r = info["reach"]
        out.append(f"reach from '{info['reach_working_mode']}' ({r['method']}; bounding size "
                   f"{r['bounding_size_m']:.4g} m):")
        for c, v in r["coordinates"].items():
            capped = " (capped)" if min(v["minus"], v["plus"]) >= v["cap"] else ""
            out.append(f"  {c}: {_num(v['home'] - v['minus'])} .. {_num(v['home'] + v['plus'])} "
                       f"{units[c]} (home {_num(v['home'])}, -{_num(v['minus'])} / "
                       f"+{_num(v['plus'])}){capped}")
        jr = info["joint_reach"]
        out.append("  actuated joints: " + ", ".join(
            f"{j} -{_num(v['minus'])} / +{_num(v['plus'])}" for j, v in jr["coordinates"].items()))
        out.append(f"suggested: --trajectory {info['suggested_trajectory']}  (sizes are fractions "
                   "of the reach; see docs/trajectories.md)")
    elif "reach_error" in info:
        out.append(f"reach: not estimated: {info['reach_error']}")
    return "\n".join(out)


def run(args) -> int:
    import warnings

    from ..importers import load_robot
    from ..dynamics.describe import robot_info
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # simplifications are reported by 'check'
        robot = load_robot(args.robot)
    info = robot_info(robot, working_mode=args.working_mode, reach=not args.no_reach)
    if args.json:
        from ._common import emit_json
        emit_json(info)
    else:
        print(text(info))
    return 0
