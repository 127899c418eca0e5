"""A study's outputs: the designs table, the Pareto plots, robot folders, the report.

Written into the study folder when every design is in (:func:`write_outputs`):

- ``designs.csv``: one row per design (:meth:`DesignTable.to_csv_text`);
- ``summary.json``: counts by status and reason, the Pareto front, the chosen designs
  with their parameters, objectives and margins, the timings;
- ``pareto.png``: the first two objectives (feasible, infeasible, front, start, chosen);
  ``parallel.png`` (parallel coordinates) with three objectives or more;
- ``robots/start``, ``robots/<label>``: the starting and chosen designs as robot folders
  written by the family's generator (``parallel-dyn inverse-dynamics`` runs on them);
- ``report.md`` and ``report.html`` (self-contained: figures inlined), with the figures
  in ``report/``: the start against the chosen designs, reloaded from their robot
  folders: peak torques and passive-joint forces in every distribution mode, torque and
  force curves (:mod:`parallel_dyn.report.plots`), type II measures along the motion
  (:mod:`parallel_dyn.kinematics.singularity`) and workspace maps
  (:mod:`parallel_dyn.kinematics.workspace`).
"""
from __future__ import annotations

import base64
import html
import re
from pathlib import Path

import numpy as np

from ...fileio import atomic_write_text
from ...report.plots import pyplot, save
from ...report.tables import write_json
from ...units import common_unit, effort_quantity
from .compare import compare_designs, gather_compared
from .study import Study
from .table import DesignTable


def summary(study: Study, table: DesignTable, *, timing: dict | None = None) -> dict:
    """The summary.json content."""
    reasons: dict = {}
    for st, why in zip(table.status, table.reason):
        if st == "failed":
            reasons["failed"] = reasons.get("failed", 0) + 1
        elif st != "feasible":
            for key in dict.fromkeys(part.split(":")[0].strip() for part in why.split("; ")):
                reasons[key] = reasons.get(key, 0) + 1
    ev = table.eval_s[np.isfinite(table.eval_s)]
    return {
        "study": study.name, "family": study.family, "fingerprint": study.fingerprint(),
        "search": study.search.method, "designs": int(len(table)),
        "feasible": int(table.feasible.sum()),
        "infeasible": int((table.status == "infeasible").sum()),
        "failed": int((table.status == "failed").sum()),
        "not_feasible_by_reason": reasons,
        "objectives": {o.label: {"name": o.name, "unit": o.unit, "mode": o.mode,
                                 "sense": "minimise" if o.sense > 0 else "maximise"}
                       for o in study.objectives},
        "feasible_within_bounds": int(table.searched_feasible.sum()),
        "verdict": table.verdict(),
        "pareto_ids": [int(i) for i in table.ids[table.pareto]],
        "start": table.row(0) if 0 in table.ids else None,
        "chosen": {label: table.row(did) for label, did in table.chosen.items()},
        "evaluation_s": {"mean": float(ev.mean()) if ev.size else None,
                         "total": float(ev.sum())},
        "timing": timing or {},
    }


# -- plots -------------------------------------------------------------------------------
def _label(table: DesignTable, name: str) -> str:
    u = table.units.get(name, "")
    return f"{name} [{u}]" if u and u != "-" else name


def _limits(v: np.ndarray, pad: float = 0.08) -> tuple[float, float]:
    lo, hi = float(np.min(v)), float(np.max(v))
    span = hi - lo if hi > lo else max(abs(hi), 1e-12)
    return lo - pad * span, hi + pad * span


def plot_pareto(table: DesignTable, path: Path, *, svg: bool = False) -> None:
    """Objective space, the first two objectives (or the only one against the id): every
    design (left, framed on the feasible ones and the start), and the front (right)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.6), layout="constrained")
    feas, infeas = table.feasible, ~table.feasible & np.all(np.isfinite(table.F), axis=1)
    two = table.F.shape[1] >= 2
    x = table.F[:, 0] if two else table.ids.astype(float)
    y = table.F[:, 1] if two else table.F[:, 0]
    front = np.nonzero(table.pareto)[0]
    start = table.index(0) if 0 in table.ids else None
    for k, ax in enumerate(axes):
        ax.scatter(x[infeas], y[infeas], s=10, marker="x", color="tab:red", alpha=0.4,
                   label="infeasible (constraint violated)")
        ax.scatter(x[feas], y[feas], s=12, color="0.6", label="feasible")
        if front.size:
            order = front[np.argsort(x[front])]
            ax.plot(x[order], y[order], "o-", color="tab:blue", ms=4, label="Pareto front")
        if start is not None:
            ax.plot(x[start], y[start], "k*", ms=14, label="start")
        for j, (label, did) in enumerate(table.chosen.items()):
            i = table.index(did)
            ax.plot(x[i], y[i], "s", mfc="none", mec="tab:green", ms=10)
            if k == 1:
                ax.annotate(label, (x[i], y[i]), textcoords="offset points",
                            xytext=(8, 8 - 14 * j), fontsize=8)
        ax.set_xlabel(_label(table, table.objective_names[0]) if two else "design id")
        ax.set_ylabel(_label(table, table.objective_names[1 if two else 0]))
    frame = np.nonzero(feas)[0].tolist() + ([start] if start is not None else [])
    frame = [i for i in frame if np.isfinite(x[i]) and np.isfinite(y[i])]  # failed: NaN
    if frame:
        axes[0].set_xlim(*_limits(x[frame]))
        axes[0].set_ylim(*_limits(y[frame]))
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{len(table)} designs, {int(feas.sum())} feasible", fontsize=9)
    if front.size:
        axes[1].set_xlim(*_limits(x[front], 0.25))
        axes[1].set_ylim(*_limits(y[front], 0.25))
        axes[1].set_title(f"the Pareto front ({front.size} designs) and the chosen designs",
                          fontsize=9)
    else:
        axes[1].set_title("no feasible design: no Pareto front", fontsize=9)
    save(fig, path, svg)


def plot_parallel(table: DesignTable, path: Path, *, svg: bool = False) -> None:
    """Parallel coordinates of parameters and objectives (each scaled to [0, 1])."""
    plt = pyplot()
    names = list(table.parameter_names) + list(table.objective_names)
    M = np.column_stack([table.X, table.F])
    ok = table.feasible & np.all(np.isfinite(M), axis=1)
    fig, ax = plt.subplots(figsize=(1.4 * len(names) + 2, 4.4), layout="constrained")
    if ok.any():
        lo, hi = M[ok].min(axis=0), M[ok].max(axis=0)
        Z = (M - lo) / np.where(hi > lo, hi - lo, 1.0)
        xs = np.arange(len(names))
        for i in np.nonzero(ok & ~table.pareto)[0]:
            ax.plot(xs, Z[i], color="0.75", lw=0.6)
        for i in np.nonzero(table.pareto)[0]:
            ax.plot(xs, Z[i], color="tab:blue", lw=1.2)
        for label, did in table.chosen.items():
            ax.plot(xs, Z[table.index(did)], lw=2.2, label=label)
        if 0 in table.ids:
            ax.plot(xs, Z[table.index(0)], "k--", lw=2, label="start")
        ax.legend(fontsize=8)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels([_label(table, n) for n in names], rotation=20, fontsize=8)
    ax.set_ylabel("scaled to [0, 1] over the feasible designs")
    save(fig, path, svg)


def plot_type_II(curves: dict, path: Path, *, bound: float | None = None,
                 bound_set: str | None = None) -> None:
    """Type II measure along the motion, one panel per actuation set, a line per design.

    Args:
        curves: {design label: (t (n,), {set: measure (n,)})};
        bound, bound_set: the study's type II bound and the set it applies to.
    """
    plt = pyplot()
    sets = list(next(iter(curves.values()))[1])
    fig, axes = plt.subplots(1, len(sets), figsize=(5 * len(sets), 3.6), squeeze=False,
                             layout="constrained", sharey=True)
    for ax, s in zip(axes[0], sets):
        for label, (t, meas) in curves.items():
            ax.plot(t, meas[s], label=label, ls="--" if label == "start" else "-")
        if bound is not None and s == bound_set:
            ax.axhline(bound, color="tab:red", lw=1, label="study's bound")
        ax.set_title(f"actuation set {s}", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8)
    axes[0][0].set_ylabel("type II measure σmin/σmax of [K; S]")
    save(fig, path)


# -- the compared designs -----------------------------------------------------------------
def write_robot_folders(study: Study, table: DesignTable, *, folder: Path) -> dict:
    """robots/start and robots/<label> by the family's writer; returns {label: folder}."""
    fam, base = study.family_entry(), study.base_parameters()
    out = {}
    picks = ({"start": 0} if 0 in table.ids else {}) | dict(table.chosen)
    for label, did in picks.items():
        i = table.index(did)
        values = dict(zip(table.parameter_names, map(float, table.X[i])))
        target = folder / label
        fam.writer(target, fam.apply(base, values))
        out[label] = target
    return out


# -- the report ---------------------------------------------------------------------------
def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.5g}"
    return str(v)


def _blocks(study: Study, table: DesignTable, summ: dict, comp: dict | None) -> list:
    """The report as blocks: ('h', level, text), ('p', text), ('table', header, rows),
    ('img', path, caption)."""
    b: list = [("h", 1, f"Design study '{study.name}'")]
    if study.description:
        b.append(("p", study.description))
    vary = ", ".join(f"{x.name} in [{x.low:.5g}, {x.high:.5g}] {table.units.get(x.name, '')}"
                     for x in study.vary)
    motion = []
    if study.trajectory is not None:
        t = study.trajectory
        motion.append(f"the reference spiral ({t.samples} samples, {t.duration} s)"
                      if t.kind == "spiral" else f"the trajectory builder `{t.spec}`"
                      if t.kind == "builder" else f"the trajectory {t.path} ({t.samples} samples)")
    if study.region is not None:
        r = study.region
        motion.append(f"the region {r.axes[0]} in {list(r.ranges[0])}, {r.axes[1]} in "
                      f"{list(r.ranges[1])} ({r.resolution}x{r.resolution} points)")
    objs = ", ".join(f"{o.label} [{o.unit}] ({'min' if o.sense > 0 else 'max'})"
                     for o in study.objectives)
    cons = ["every sample reachable in the working mode"] + [
        f"type II measure >= {c.bound:g} ({c.over})" if c.name == "type_II"
        else f"|tau| <= {c.bound:g} N*m ({c.mode})" for c in study.constraints]
    b.append(("p", f"Family **{study.family}**, varying {vary}; motion: {'; '.join(motion)}; "
                   f"distribution **{study.distribution}**; objectives: {objs}; "
                   f"constraints: {'; '.join(cons)}. Search: {study.search.method} "
                   f"(seed {study.search.seed})."))
    reasons = "; ".join(f"{k}: {v}" for k, v in summ["not_feasible_by_reason"].items()) or "none"
    b.append(("p", f"{summ['designs']} designs evaluated: {summ['feasible']} feasible, "
                   f"{summ['infeasible']} infeasible, {summ['failed']} failed (by reason: "
                   f"{reasons}); {len(summ['pareto_ids'])} on the Pareto front."))
    b.append(("h", 2, "Start and chosen designs"))
    picks = ({"start": 0} if 0 in table.ids else {}) | dict(table.chosen)
    header = ["design", "id"] + [f"{n} [{table.units.get(n, '')}]" for n in table.parameter_names] \
        + [f"{o.label} [{o.unit}]" for o in study.objectives] \
        + [f"margin {m}" for m in table.margin_names] + ["status"]
    rows = []
    for label, did in picks.items():
        r = table.row(did)
        rows.append([label, did] + [_fmt(r[n]) for n in table.parameter_names]
                    + [_fmt(r[o.label]) for o in study.objectives]
                    + [_fmt(r[f"margin_{m}"]) for m in table.margin_names]
                    + [r["status"] + (f" ({r['reason']})" if r["reason"] else "")])
    b.append(("table", header, rows))
    if 0 in table.ids and table.chosen:
        s = table.row(0)
        ratios = []
        for label, did in table.chosen.items():
            r = table.row(did)
            parts = [f"{o.label} x{r[o.label] / s[o.label]:.3f}" for o in study.objectives
                     if s[o.label] not in (None, 0) and np.isfinite(s[o.label])
                     and np.isfinite(r[o.label])]
            ratios.append(f"**{label}**: {', '.join(parts) or '(start not computable)'}")
        b.append(("p", "Against the start: " + "; ".join(ratios) + "."))
    elif not table.chosen:
        b.append(("p", f"Nothing is chosen: {table.verdict_line()}."))
    b.append(("img", "pareto.png", "Objective space: every design, the Pareto front of the "
                                   "feasible ones, the start and the chosen designs."))
    if len(table.objective_names) >= 3:
        b.append(("img", "parallel.png", "Parallel coordinates (feasible designs)."))
    if comp:
        b.append(("h", 2, "Every distribution mode (designs reloaded from robots/)"))
        units = [u for e in comp["designs"].values() for p in e.get("peaks", {}).values()
                 for u in p.get("effort_unit", "N*m").split(" or ")] or ["N*m"]
        quantity, unit = effort_quantity(units), common_unit(units)
        header = ["design"] + [f"{m}: peak {quantity} [{unit}]" for m in comp["modes"]] + \
            [f"{m}: peak passive force [N]" for m in comp["modes"]]
        rows = []
        for label, e in comp["designs"].items():
            pk = e.get("peaks", {})
            rows.append([label] + [_fmt(pk.get(m, {}).get("effort")) for m in comp["modes"]]
                        + [_fmt(pk.get(m, {}).get("passive_force_N")) for m in comp["modes"]])
        b.append(("table", header, rows))
        sets = list(dict.fromkeys(s for e in comp["designs"].values()
                                  for s in e.get("min_type_II", {})))
        header = ["design", "moving mass [kg]", "workspace area"] + \
            [f"min type II ({s})" for s in sets]
        rows = [[label, _fmt(e.get("moving_mass_kg")), _fmt(e.get("workspace_area"))]
                + [_fmt(e.get("min_type_II", {}).get(s)) for s in sets]
                for label, e in comp["designs"].items()]
        b.append(("table", header, rows))
        b.append(("p", "Workspace area: the reachable part of the map's slice in the working "
                       "mode, in the units of its two task coordinates (m^2 for x, y)."))
        for label, e in comp["designs"].items():
            if "error" in e:
                b.append(("p", f"{label}: {e['error']}"))
        figs = comp["figures"]
        if "type_II" in figs:
            b.append(("img", "report/type_II.png", "Type II measure along the motion."))
        for label in comp["designs"]:
            kinds = [u for p in comp["designs"][label].get("peaks", {}).values()
                     for u in p.get("effort_unit", "N*m").split(" or ")] or ["N*m"]
            for key, cap in ((f"torques_{label}", f"actuator {effort_quantity(kinds)}s by mode"),
                             (f"passive_forces_{label}", "passive-joint forces by mode"),
                             (f"workspace_{label}", "workspace and type II map")):
                if key in figs:
                    b.append(("img", f"report/{figs[key]}", f"{label}: {cap}."))
    b.append(("p", "Files: designs.csv (every design), summary.json, robots/<design>/ "
                   "(robot folders: `parallel-dyn inverse-dynamics robots/<design> ...`)."))
    return b


def _md(blocks) -> str:
    out = []
    for blk in blocks:
        if blk[0] == "h":
            out.append("#" * blk[1] + " " + blk[2])
        elif blk[0] == "p":
            out.append(blk[1])
        elif blk[0] == "table":
            _, header, rows = blk
            lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
            out.append("\n".join(lines))
        elif blk[0] == "img":
            out.append(f"![{blk[2]}]({blk[1]})\n\n*{blk[2]}*")
    return "\n\n".join(out) + "\n"


def _html(blocks, folder: Path, title: str) -> str:
    def inline(text):
        t = html.escape(text)
        t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
        return re.sub(r"`(.+?)`", r"<code>\1</code>", t)

    body = []
    for blk in blocks:
        if blk[0] == "h":
            body.append(f"<h{blk[1]}>{inline(blk[2])}</h{blk[1]}>")
        elif blk[0] == "p":
            body.append(f"<p>{inline(blk[1])}</p>")
        elif blk[0] == "table":
            _, header, rows = blk
            h = "".join(f"<th>{inline(str(c))}</th>" for c in header)
            r = "".join("<tr>" + "".join(f"<td>{inline(str(c))}</td>" for c in row) + "</tr>"
                        for row in rows)
            body.append(f"<table><tr>{h}</tr>{r}</table>")
        elif blk[0] == "img":
            p = folder / blk[1]
            if p.is_file():
                data = base64.b64encode(p.read_bytes()).decode()
                body.append(f'<figure><img src="data:image/png;base64,{data}" alt="">'
                            f"<figcaption>{inline(blk[2])}</figcaption></figure>")
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #ccc;"
             "padding:3px 6px}img{max-width:100%}figcaption{font-size:0.9em;color:#444}")
    return (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{style}</style></head><body>\n" + "\n".join(body)
            + "\n</body></html>\n")


def write_outputs(study: Study, table: DesignTable, *, folder: Path, report: bool = True,
                  timing: dict | None = None, client=None) -> None:
    """Write every output of a finished study into its folder (see the module docstring).

    Args:
        client: a Dask client of a cluster on this machine (the study's embedded one):
            the compared designs of the report are computed and drawn there, in
            parallel, while this process draws the Pareto plots; None: all here.
    """
    folder = Path(folder)
    atomic_write_text(folder / "designs.csv", table.to_csv_text())
    summ = summary(study, table, timing=timing)
    robots = write_robot_folders(study, table, folder=folder / "robots")
    ids = ({"start": 0} if 0 in table.ids else {}) | dict(table.chosen)
    running = None
    if report:
        (folder / "report").mkdir(exist_ok=True)
        running = compare_designs(study, robots, ids, folder / "report", client=client)
    if client is None and running is not None:  # in this process: one after the other
        running = list(running)
    plot_pareto(table, folder / "pareto.png")
    if len(table.objective_names) >= 3:
        plot_parallel(table, folder / "parallel.png")
    comp = None
    if report:
        comp = gather_compared(study, robots, running)
        if comp["type_II"]:
            bound = next((c.bound for c in study.constraints if c.name == "type_II"), None)
            plot_type_II(comp["type_II"], folder / "report" / "type_II.png", bound=bound,
                         bound_set=comp["bound_set"])
            comp["figures"]["type_II"] = "type_II.png"
        summ["compared"] = {k: v for k, v in comp["designs"].items()}
        blocks = _blocks(study, table, summ, comp)
        atomic_write_text(folder / "report.md", _md(blocks))
        atomic_write_text(folder / "report.html", _html(blocks, folder, f"Design study {study.name}"))
    write_json(folder / "summary.json", summ)
