"""The designs table: every evaluated design as NumPy arrays, its Pareto front, the picks.

:class:`DesignTable` is what :func:`~parallel_dyn.studies.design.run_study` returns:
columns as arrays (``table["l1"]``, ``table.F``, ``table.margins``), the Pareto mask,
and :meth:`DesignTable.to_dataframe` when pandas is installed (it is never required).
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field

import numpy as np

from .evaluate import margin_names
from .study import Study


@dataclass
class DesignTable:
    """Evaluated designs, one row each, sorted by id.

    Attributes:
        ids: design ids, shape (n,) (0 is the starting design);
        origin: 'start', 'grid', 'random' or 'nsga2:g<k>', shape (n,);
        parameter_names, X: varied parameters [SI], shape (n, n_par);
        objective_names, F: objectives [SI] (NaN where not computed), shape (n, n_obj);
        senses: +1 minimised, -1 maximised, shape (n_obj,); units: {column: unit};
        margin_names, margins: constraint margins (>= 0 when met), shape (n, n_con);
        status: 'feasible', 'infeasible' or 'failed', shape (n,); reason: text, shape (n,);
        eval_s: evaluation time per design [s], shape (n,);
        pareto: True on the Pareto front of the feasible designs within the bounds, shape (n,);
        in_bounds: True where every varied parameter lies within the study's bounds,
        shape (n,) (a starting design outside them is a reference, never a pick);
        chosen: {label: design id} of the designs the report compares with the start.
    """

    ids: np.ndarray
    origin: np.ndarray
    parameter_names: tuple[str, ...]
    X: np.ndarray
    objective_names: tuple[str, ...]
    F: np.ndarray
    senses: np.ndarray
    margin_names: tuple[str, ...]
    margins: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    eval_s: np.ndarray
    pareto: np.ndarray
    units: dict = field(default_factory=dict)
    chosen: dict = field(default_factory=dict)
    in_bounds: np.ndarray | None = None

    @classmethod
    def from_records(cls, study: Study, records: list[dict]) -> "DesignTable":
        """Build the table of a study from its records (any order; sorted by id)."""
        recs = sorted(records, key=lambda r: r["id"])
        pn = study.variables
        on = tuple(o.label for o in study.objectives)
        mn = tuple(margin_names(study))

        def mat(key, names):
            return np.array([[np.nan if r[key].get(c) is None else r[key][c] for c in names]
                             for r in recs], float).reshape(len(recs), len(names))

        fam = study.family_entry()
        units = {b.name: fam.variables[b.name].unit for b in study.vary}
        units.update({o.label: o.unit for o in study.objectives})
        t = cls(ids=np.array([r["id"] for r in recs], int),
                origin=np.array([r["origin"] for r in recs], dtype=object),
                parameter_names=pn, X=mat("parameters", pn), objective_names=on,
                F=mat("objectives", on), senses=np.array([o.sense for o in study.objectives]),
                margin_names=mn, margins=mat("margins", mn),
                status=np.array([r["status"] for r in recs], dtype=object),
                reason=np.array([r["reason"] for r in recs], dtype=object),
                eval_s=np.array([r.get("eval_s", np.nan) for r in recs], float),
                pareto=np.zeros(len(recs), bool), units=units)
        lo = np.array([b.low for b in study.vary], float)
        hi = np.array([b.high for b in study.vary], float)
        slack = 1e-12 * np.maximum(np.abs(lo), np.abs(hi))
        t.in_bounds = np.all((t.X >= lo - slack) & (t.X <= hi + slack), axis=1)
        t.pareto = pareto_mask(t.F * t.senses, t.feasible & t.in_bounds)
        return t

    @property
    def searched_feasible(self) -> np.ndarray:
        """Feasible designs within the bounds (the study's verdict), shape (n,)."""
        inside = self.in_bounds if self.in_bounds is not None else np.ones(len(self), bool)
        return self.feasible & inside

    def verdict(self) -> dict:
        """What the study found: how many designs within the bounds meet every constraint;
        when none does, "no feasible design" with the closest one (the largest smallest
        constraint margin) and the constraints it violates (margin < 0) or why it was
        not assembled. JSON-ready."""
        inside = self.in_bounds if self.in_bounds is not None else np.ones(len(self), bool)
        n_in, n_ok = int(inside.sum()), int(self.searched_feasible.sum())
        out = {"designs_within_bounds": n_in, "feasible_within_bounds": n_ok,
               "start_within_bounds": bool(inside[self.index(0)]) if 0 in self.ids else None}
        if n_ok:
            out["verdict"] = f"{n_ok} of the {n_in} designs within the bounds are feasible"
            return out
        out["verdict"] = f"no feasible design among the {n_in} within the bounds"
        cand = np.nonzero(inside & (self.status != "failed"))[0]
        worst = np.array([np.nanmin(self.margins[i]) if np.any(np.isfinite(self.margins[i]))
                          else -np.inf for i in cand])
        if not cand.size:
            out["closest"] = None
            return out
        k = int(cand[int(np.argmax(worst))])
        violated = {m: float(self.margins[k, j]) for j, m in enumerate(self.margin_names)
                    if np.isfinite(self.margins[k, j]) and self.margins[k, j] < 0}
        out["closest"] = {"id": int(self.ids[k]),
                          "parameters": {n: float(self.X[k, j])
                                         for j, n in enumerate(self.parameter_names)},
                          "violated": violated, "reason": str(self.reason[k])}
        return out

    def verdict_line(self) -> str:
        """:meth:`verdict` as one line of text."""
        v = self.verdict()
        text = v["verdict"]
        c = v.get("closest")
        if c:
            params = ", ".join(f"{n} = {x:.6g}" for n, x in c["parameters"].items())
            why = ", ".join(f"{m} (margin {x:.3g})" for m, x in c["violated"].items()) or \
                c["reason"] or "?"
            text += f"; the closest is design {c['id']} ({params}), which violates: {why}"
        if v.get("start_within_bounds") is False:
            text += "; the starting design lies outside the bounds (a reference, never chosen)"
        return text

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def feasible(self) -> np.ndarray:
        """True where a design meets every constraint, shape (n,)."""
        return self.status == "feasible"

    @property
    def columns(self) -> list[str]:
        """Column names, in the order of :meth:`to_csv`."""
        return (["id", "origin"] + list(self.parameter_names) + list(self.objective_names)
                + [f"margin_{m}" for m in self.margin_names]
                + ["status", "reason", "pareto", "eval_s"])

    def __getitem__(self, name: str) -> np.ndarray:
        """One column by name (see :attr:`columns`), shape (n,)."""
        if name in self.parameter_names:
            return self.X[:, self.parameter_names.index(name)]
        if name in self.objective_names:
            return self.F[:, self.objective_names.index(name)]
        if name.startswith("margin_") and name[7:] in self.margin_names:
            return self.margins[:, self.margin_names.index(name[7:])]
        simple = {"id": self.ids, "origin": self.origin, "status": self.status,
                  "reason": self.reason, "pareto": self.pareto, "eval_s": self.eval_s}
        if name in simple:
            return simple[name]
        raise KeyError(f"no column '{name}'; columns: {', '.join(self.columns)}")

    def index(self, design_id: int) -> int:
        """Row of a design id."""
        rows = np.nonzero(self.ids == design_id)[0]
        if not rows.size:
            raise KeyError(f"no design with id {design_id}")
        return int(rows[0])

    def row(self, design_id: int) -> dict:
        """One design as {column: value}."""
        i = self.index(design_id)
        return {c: (self[c][i].item() if hasattr(self[c][i], "item") else self[c][i])
                for c in self.columns}

    def to_dataframe(self):
        """The table as a pandas DataFrame (pandas is optional: ImportError names it)."""
        try:
            import pandas as pd  # deferred: pandas is optional
        except ImportError as exc:
            raise ImportError("DesignTable.to_dataframe needs pandas (pip install pandas); "
                              "the table's arrays need nothing") from exc
        return pd.DataFrame({c: self[c] for c in self.columns})

    def to_csv_text(self) -> str:
        """The table as CSV text (full float precision; empty where not computed)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        cols = [self[c] for c in self.columns]
        for i in range(len(self)):
            w.writerow([_cell(col[i]) for col in cols])
        return buf.getvalue()


def _cell(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (float, np.floating)):
        return "" if not np.isfinite(v) else repr(float(v))
    return str(v)


def pareto_mask(F: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Non-dominated rows of F (all minimised) among the candidate rows, shape (n,).

    A row is dominated when another candidate is no worse in every objective and better
    in one. Rows with a NaN objective are never on the front.
    """
    F = np.asarray(F, float)
    ok = np.asarray(candidates, bool) & np.all(np.isfinite(F), axis=1)
    idx = np.nonzero(ok)[0]
    out = np.zeros(len(F), bool)
    if not idx.size:
        return out
    G = F[idx]
    le = np.all(G[:, None, :] <= G[None, :, :], axis=2)   # le[a, b]: a no worse than b
    lt = np.any(G[:, None, :] < G[None, :, :], axis=2)
    dominated = np.any(le & lt, axis=0)
    out[idx[~dominated]] = True
    return out


def choose(table: DesignTable, count: int) -> dict:
    """Pick up to ``count`` designs of the Pareto front to report, {label: id}.

    First the *compromise*: the front's design with the smallest largest normalised
    objective (each objective scaled to [0, 1] over the front: the Chebyshev distance to
    the ideal point); then the best design for each objective in turn. A design picked
    twice keeps its first label.
    """
    front = np.nonzero(table.pareto)[0]
    if not front.size or count <= 0:
        return {}
    F = table.F[front] * table.senses
    lo, hi = F.min(axis=0), F.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    z = (F - lo) / span
    order = [("compromise", int(np.argmin(z.max(axis=1))))]
    for j, name in enumerate(table.objective_names):
        order.append((f"best_{name}", int(np.argmin(F[:, j]))))
    out: dict = {}
    for label, k in order:
        did = int(table.ids[front[k]])
        if did not in out.values():
            out[label] = did
        if len(out) >= count:
            break
    return out
