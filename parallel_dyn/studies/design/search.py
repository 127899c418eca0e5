"""How a study picks its designs: a grid, a random sweep, or NSGA-II (pymoo).

Every search is driven the same way by the runner, one *round* at a time::

    search = make_search(study)
    while (designs := search.ask()) is not None:   # [Design(id, origin, values), ...]
        records = evaluate(designs)                 # in the same order
        search.tell(records)

Grid and random sweeps have one round holding every design. NSGA-II has one round per
generation (its population evaluated as one batch of tasks); what it is told comes
from the records as stored (JSON round trip), so a resumed study replays the same
generations to the bit and evaluates only what is missing. Ids are 1, 2, ... in the
order designs are asked (0 is the starting design). Everything is seeded
(``search.seed``): the same study gives the same designs.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .evaluate import margin_names
from .study import Study

#: The objective value NSGA-II is told for a design whose objective was not computed.
UNCOMPUTED_OBJECTIVE = 1e30


@dataclass(frozen=True)
class Design:
    """A design to evaluate: id, origin ('start', 'grid', 'random', 'nsga2:g<k>'), values."""

    id: int
    origin: str
    values: dict


def _bounds(study: Study) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([b.low for b in study.vary]), np.array([b.high for b in study.vary]))


def _designs(study: Study, X: np.ndarray, first_id: int, origin: str) -> list[Design]:
    names = study.variables
    return [Design(first_id + k, origin, {n: float(v) for n, v in zip(names, row)})
            for k, row in enumerate(X)]


class _OneRound:
    """A search whose designs are all known in advance (one round)."""

    def __init__(self, designs: list[Design]):
        self._designs = designs
        self._done = False

    def ask(self) -> list[Design] | None:
        if self._done:
            return None
        self._done = True
        return self._designs

    def tell(self, records: list[dict]) -> None:
        """Nothing to learn."""

    @property
    def total(self) -> int:
        return len(self._designs)


def grid_search(study: Study) -> _OneRound:
    """Every combination of ``levels`` evenly spaced values per variable (bounds included;
    one level is the midpoint), the last variable varying fastest."""
    levels = dict(study.search.levels)
    axes = []
    for b in study.vary:
        k = levels.get(b.name, 5)
        axes.append(np.linspace(b.low, b.high, k) if k > 1 else np.array([(b.low + b.high) / 2]))
    X = np.array(list(itertools.product(*axes)), float).reshape(-1, len(axes))
    return _OneRound(_designs(study, X, 1, "grid"))


def random_search(study: Study) -> _OneRound:
    """``samples`` designs drawn uniformly within the bounds (numpy's default_rng(seed))."""
    lo, hi = _bounds(study)
    rng = np.random.default_rng(study.search.seed)
    X = lo + (hi - lo) * rng.random((study.search.samples, len(lo)))
    return _OneRound(_designs(study, X, 1, "random"))


def objective_matrix(study: Study, records: list[dict]) -> np.ndarray:
    """What a minimiser is told: objectives times their sense, shape (n, n_obj);
    :data:`UNCOMPUTED_OBJECTIVE` where a value is missing."""
    F = np.empty((len(records), len(study.objectives)))
    for i, rec in enumerate(records):
        for j, o in enumerate(study.objectives):
            v = rec["objectives"].get(o.label)
            F[i, j] = UNCOMPUTED_OBJECTIVE if v is None or not np.isfinite(v) else o.sense * v
    return F


def violation_matrix(study: Study, records: list[dict]) -> np.ndarray:
    """Constraint violations (<= 0 when met), shape (n, n_margins), scaled to compare:

    reachable: 0, or 1 + the distance to the workspace [m]; region: the fraction of
    points missed; type_II and torque_limit: -margin / bound. A margin not computed
    (the evaluation stopped before it) counts 1, an unassemblable or failed design 2.
    """
    names = margin_names(study)
    bounds = {c.label: c.bound for c in study.constraints}
    G = np.empty((len(records), len(names)))
    for i, rec in enumerate(records):
        dead = rec["status"] == "failed" or rec["reason"].startswith("unassemblable")
        for j, n in enumerate(names):
            m = rec["margins"].get(n)
            if dead:
                G[i, j] = 2.0
            elif m is None:
                G[i, j] = 1.0
            elif n == "reachable":
                G[i, j] = 0.0 if m >= 0 else 1.0 - m
            elif n == "region":
                G[i, j] = -m
            else:
                G[i, j] = -m / bounds[n]
        # an infeasible design whose margins all look met (a singular actuation set, the
        # robot's own limits) must still be infeasible to the optimiser
        if rec["status"] != "feasible" and names and np.all(G[i] <= 0):
            G[i, 0] = 1.0
    return G


class NSGA2Search:
    """pymoo's NSGA-II, one generation per round, seeded.

    Args:
        study: population and generations from ``study.search``.
    """

    def __init__(self, study: Study):
        from pymoo.algorithms.moo.nsga2 import NSGA2  # deferred: pymoo is optional
        from pymoo.core.problem import Problem
        self.study = study
        lo, hi = _bounds(study)
        self._n_con = len(margin_names(study))
        self.problem = Problem(n_var=len(lo), n_obj=len(study.objectives),
                               n_ieq_constr=self._n_con, xl=lo, xu=hi)
        self.algorithm = NSGA2(pop_size=study.search.population)
        self.algorithm.setup(self.problem, termination=("n_gen", study.search.generations),
                             seed=study.search.seed, verbose=False)
        self._next_id = 1
        self._generation = 0
        self._pop = None

    @property
    def total(self) -> int | None:
        """Designs asked in all (at most; pymoo drops duplicate offspring)."""
        return self.study.search.population * self.study.search.generations

    def ask(self) -> list[Design] | None:
        if not self.algorithm.has_next():
            return None
        self._pop = self.algorithm.ask()
        X = self._pop.get("X")
        out = _designs(self.study, X, self._next_id, f"nsga2:g{self._generation}")
        self._next_id += len(out)
        self._generation += 1
        return out

    def tell(self, records: list[dict]) -> None:
        from pymoo.core.evaluator import Evaluator  # deferred: pymoo is optional
        from pymoo.problems.static import StaticProblem
        F = objective_matrix(self.study, records)
        kw = {"F": F}
        if self._n_con:
            kw["G"] = violation_matrix(self.study, records)
        Evaluator().eval(StaticProblem(self.problem, **kw), self._pop)
        self.algorithm.tell(infills=self._pop)


def make_search(study: Study):
    """The search object of a study's ``search.method``."""
    if study.search.method == "grid":
        return grid_search(study)
    if study.search.method == "random":
        return random_search(study)
    return NSGA2Search(study)
