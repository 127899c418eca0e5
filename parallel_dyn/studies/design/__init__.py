"""Design studies: dimensional synthesis of parallel robots over a parametric family.

::

    from parallel_dyn.studies.design import run_study
    table = run_study("3rrr_paper", output="out/3rrr", workers=2)
    table["peak_torque"], table.pareto, table.chosen, table.to_dataframe()

Modules: :mod:`.families` (the registry of parametric generators), :mod:`.manifest`
(the study YAML; :mod:`.study` the validated data, :mod:`.sections` its parts), :mod:`.objectives`, :mod:`.evaluate` (one design, on a worker),
:mod:`.search` (grid, random, NSGA-II), :mod:`.store` (incremental results, resume),
:mod:`.table` (designs table, Pareto front), :mod:`.runner` (:func:`run_study`),
:mod:`.report` (table, plots, robot folders, report). See docs/design-studies.md.
"""
from __future__ import annotations

from .families import FAMILIES, Family, Variable, from_generator, get_family, register_family
from .manifest import builtin_examples, load_study
from .study import Study, StudyError
from .runner import run_study
from .table import DesignTable

__all__ = ["FAMILIES", "Family", "Variable", "from_generator", "get_family", "register_family",
           "Study", "StudyError", "builtin_examples", "load_study", "run_study", "DesignTable"]
