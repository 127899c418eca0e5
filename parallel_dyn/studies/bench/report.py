"""report.md and a self-contained report.html (plots embedded as PNG), from the rows.

Both are generated from the same sections (headings, paragraphs, tables), so they
say the same; the HTML adds the figures: peak actuator effort (torque [N*m] of
revolute actuators, force [N] of prismatic ones) by distribution per robot,
the stage timings of every run, and the scaling curve (microseconds per sample
against samples, per worker count) when a suite varies the sample count.
"""
from __future__ import annotations

import base64
import html
import io
from collections import defaultdict

from ...fileio import atomic_write_text
from ...report.plots import effort_axis, pyplot

STAGE_LABELS = (("kinematics_us_per_sample", "kinematics"),
                ("inverse_dynamics_us_per_sample", "inverse dynamics"),
                ("distribution_us_per_sample", "distribution"),
                ("joint_forces_us_per_sample", "joint forces"))


def fmt(v, digits: int = 4) -> str:
    """A table cell: numbers to ``digits`` significant digits, None as '-'."""
    if v is None or v == "":
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _ok(rows):
    return [r for r in rows if r.get("status") == "ok"]


def _label(r) -> str:
    lim = f", {r['limits']}" if r.get("limits") not in (None, "robot") else ""
    return f"{r['distribution']} ({r['actuation']}{lim})"


def _short(r) -> str:
    """A trajectory's builder and samples, for plot labels."""
    return f"{str(r.get('trajectory', '')).split(':')[0]} ({r.get('samples')})"


def scaling_groups(rows) -> dict:
    """{(robot, builder, distribution, actuation, limits): {workers: [(samples, us)]}} of
    the groups run at two or more sample counts."""
    groups: dict = defaultdict(lambda: defaultdict(list))
    for r in _ok(rows):
        builder = str(r["trajectory"]).split(":")[0]
        key = (r["robot"], builder, r["distribution"], r["actuation"], r["limits"])
        groups[key][r["workers"]].append((r["samples"], r["total_us_per_sample"]))
    return {k: {w: sorted(v) for w, v in g.items()} for k, g in groups.items()
            if len({s for pts in g.values() for s, _ in pts}) >= 2}


def sections(suite, rows, env, *, complete: bool) -> list:
    """[(kind, content)]: ('h1'|'h2', text), ('p', text), ('table', (header, rows))."""
    c = defaultdict(int)
    for r in rows:
        c[r.get("status", "error")] += 1
    git = env.get("git", {})
    commit = (git.get("commit") or "unknown")[:12] + (" (uncommitted changes)" if git.get("dirty")
                                                     else "")
    pk = env.get("packages", {})
    out = [("h1", f"Benchmark suite '{suite.name}'")]
    if suite.description:
        out.append(("p", suite.description))
    out.append(("p", f"{env.get('cpu')} ({env.get('cores_available')} cores available), Python "
                     f"{env.get('python')}, pin {pk.get('pin')}, proxsuite {pk.get('proxsuite')}, "
                     f"mujoco {pk.get('mujoco')}; parallel_dyn {env.get('parallel_dyn')} at commit "
                     f"{commit}; {env.get('time')}" + (
                         f"; load average {env['load_average_1_5_15_min'][0]:.1f} at the end"
                         if env.get("load_average_1_5_15_min") else "") + "."))
    out.append(("p", f"{len(rows)} runs: {c['ok']} ok, {c['error']} failed, {c['unsupported']} "
                     f"unsupported, {c['skipped']} skipped." +
                ("" if complete else " INCOMPLETE: the suite was interrupted; rerun it into the "
                                     "same folder to finish it.")))
    ok = _ok(rows)
    if ok:
        replay = any(r.get("replay_pinocchio_error_max") is not None or
                     r.get("replay_mujoco_error_max") is not None for r in ok)
        head = ["robot", "trajectory", "samples", "distribution", "peak effort",
                "RMS effort", "effort unit", "peak passive force [N]", "peak power [W]",
                "loop residual [m]"]
        if replay:
            head += ["replay error, ours [m]", "replay error, MuJoCo [m]"]
        trip = any(r.get("round_trip_acceleration") is not None for r in ok)
        if trip:
            head += ["forward-dynamics round trip"]
        body = []
        for r in ok:
            line = [r["robot"], r["trajectory"], r["samples"], _label(r), r["effort_peak"],
                    r["effort_rms"], r.get("effort_unit"), r["passive_force_peak_N"],
                    r["power_peak_W"],
                    r["loop_residual_max"]]
            if replay:
                line += [r.get("replay_pinocchio_error_max"), r.get("replay_mujoco_error_max")]
            if trip:
                line.append(max(r.get("round_trip_acceleration") or 0.0,
                                r.get("round_trip_loop_forces") or 0.0))
            body.append(line)
        out += [("h2", "Quality figures"), ("table", (head, body))]
        base = any(r.get("baseline_us_per_sample") is not None for r in ok)
        head = ["robot", "distribution", "samples", "workers"] + [s for _, s in STAGE_LABELS] + \
            ["total"]
        if base:
            head += ["naive baseline", "speed-up"]
        body = []
        for r in ok:
            line = [r["robot"], _label(r), r["samples"], r["workers"]] + \
                [r.get(k) for k, _ in STAGE_LABELS] + [r["total_us_per_sample"]]
            if base:
                line += [r.get("baseline_us_per_sample"), r.get("speedup")]
            body.append(line)
        out += [("h2", "Timings [us per sample]"),
                ("p", "Best of the suite's repeats for each stage; the total is the pipeline "
                      "(kinematics + inverse dynamics + distribution + joint forces), wall clock "
                      "of the parallel section for runs over several workers."),
                ("table", (head, body))]
    for (robot, builder, dist, act, lim), by_w in scaling_groups(rows).items():
        ws = sorted(by_w)
        ns = sorted({s for pts in by_w.values() for s, _ in pts})
        body = [[n] + [dict(by_w[w]).get(n) for w in ws] for n in ns]
        out += [("h2", f"Scaling: {robot}, {builder}, {dist} ({act})"),
                ("table", (["samples"] + [f"{w} worker{'s' if w > 1 else ''} [us/sample]"
                                          for w in ws], body))]
    bad = [r for r in rows if r.get("status") != "ok"]
    if bad:
        body = [[r.get("robot"), r.get("trajectory", "-"), r.get("distribution", "-"),
                 r.get("actuation", "-"), r.get("status"), r.get("error_stage"),
                 (r.get("error") or "").splitlines()[0][:300] if r.get("error") else "-"]
                for r in bad]
        out += [("h2", "Runs not done"),
                ("table", (["robot", "trajectory", "distribution", "actuation", "status", "stage",
                            "reason"], body))]
    return out


def _md_cell(v) -> str:
    return fmt(v).replace("|", "\\|")


def markdown(secs) -> str:
    """Sections as Markdown."""
    out = []
    for kind, content in secs:
        if kind == "h1":
            out.append(f"# {content}\n")
        elif kind == "h2":
            out.append(f"## {content}\n")
        elif kind == "p":
            out.append(f"{content}\n")
        else:
            head, body = content
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "---|" * len(head))
            out += ["| " + " | ".join(_md_cell(v) for v in line) + " |" for line in body]
            out.append("")
    return "\n".join(out) + "\n"


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    import matplotlib.pyplot as plt  # deferred: matplotlib is slow to import, figures only
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def figures(rows) -> list[tuple[str, str]]:
    """[(caption, base64 PNG)] of the suite's plots."""
    ok = _ok(rows)
    if not ok:
        return []
    plt = pyplot()
    out = []
    robots = list(dict.fromkeys(r["robot"] for r in ok))
    ncol = min(3, len(robots))
    nrow = -(-len(robots) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.8 * ncol, 3.4 * nrow), squeeze=False)
    series = list(dict.fromkeys(_label(r) for r in ok))
    colors = {lab: plt.cm.tab10(i % 10) for i, lab in enumerate(series)}
    for ax, robot in zip(axes.flat, robots):
        rs = [r for r in ok if r["robot"] == robot]
        trajs = list(dict.fromkeys(_short(r) for r in rs))
        labs = [lab for lab in series if any(_label(r) == lab for r in rs)]
        width = 0.8 / max(len(labs), 1)
        for k, lab in enumerate(labs):
            xs, ys = [], []
            for i, tr in enumerate(trajs):
                hit = [r for r in rs if _label(r) == lab and _short(r) == tr]
                if hit:
                    xs.append(i + (k - (len(labs) - 1) / 2) * width)
                    ys.append(hit[0]["effort_peak"])
            ax.bar(xs, ys, width=width, color=colors[lab], label=lab)
        ax.set_xticks(range(len(trajs)), trajs, fontsize=7)
        units = [u for r in rs if r.get("effort_unit") for u in r["effort_unit"].split(" or ")]
        quantity, unit, _ = effort_axis(units or ["N*m"])
        ax.set_ylabel(f"peak |{quantity.split()[-1]}| [{unit}]")
        ax.set_title(robot, fontsize=9)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(robots):]:
        ax.set_visible(False)
    fig.tight_layout()
    out.append(("Peak actuator effort (torque of a revolute actuator, force of a prismatic "
                "one) by distribution, per robot", _png(fig)))
    shown = ok[:60]
    fig, ax = plt.subplots(figsize=(9, 0.28 * len(shown) + 1.2))
    left = [0.0] * len(shown)
    for key, name in STAGE_LABELS:
        vals = [r.get(key) or 0.0 for r in shown]
        ax.barh(range(len(shown)), vals, left=left, label=name)
        left = [a + b for a, b in zip(left, vals)]
    ax.set_yticks(range(len(shown)), [f"{r['robot']}, {_short(r)}, {_label(r)}" for r in shown],
                  fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("us per sample")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.append(("Stage timings per run (best of the repeats)", _png(fig)))
    groups = scaling_groups(rows)
    if groups:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for (robot, builder, dist, act, lim), by_w in groups.items():
            for w, pts in sorted(by_w.items()):
                ax.loglog([s for s, _ in pts], [u for _, u in pts], marker="o",
                          label=f"{robot} {dist}, {w} worker{'s' if w > 1 else ''}")
        ax.set_xlabel("trajectory samples")
        ax.set_ylabel("total us per sample")
        ax.legend(fontsize=8)
        fig.tight_layout()
        out.append(("Scaling: cost per sample against the number of samples", _png(fig)))
    return out


CSS = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}"
       "table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0 1.5em}"
       "td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}"
       "th{background:#f0f0f0}td:first-child,td:nth-child(2){text-align:left}"
       "img{max-width:100%}figcaption{font-size:0.9em;color:#555}")


def html_page(secs, figs) -> str:
    """Sections and figures as one self-contained HTML page (no external resources)."""
    title = next((c for k, c in secs if k == "h1"), "benchmark suite")
    out = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>",
           f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>"]
    figures_done = False
    for kind, content in secs:
        if kind in ("h1", "h2"):
            if kind == "h2" and not figures_done and figs:
                out.append("<h2>Figures</h2>")
                for caption, data in figs:
                    out.append(f"<figure><img alt='{html.escape(caption)}' "
                               f"src='data:image/png;base64,{data}'><figcaption>"
                               f"{html.escape(caption)}</figcaption></figure>")
                figures_done = True
            out.append(f"<{kind}>{html.escape(content)}</{kind}>")
        elif kind == "p":
            out.append(f"<p>{html.escape(content)}</p>")
        else:
            head, body = content
            out.append("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>")
            for line in body:
                out.append("<tr>" + "".join(f"<td>{html.escape(fmt(v))}</td>" for v in line) + "</tr>")
            out.append("</table>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_report(folder, suite, rows, env, *, complete: bool = True) -> None:
    """report.md and report.html into ``folder``."""
    secs = sections(suite, rows, env, complete=complete)
    atomic_write_text(folder / "report.md", markdown(secs))
    atomic_write_text(folder / "report.html", html_page(secs, figures(rows)))
