"""Benchmark suites: a manifest of runs, executed, recorded as a tidy table, reported.

``parallel-dyn bench SUITE -o DIR`` (docs/bench.md). The modules, in the order the
data flows:

- :mod:`.manifest`: the YAML schema, validated as a whole before any work;
- :mod:`.robots`: how a manifest names a robot (catalog, folder, generator call);
- :mod:`.plan`: the manifest expanded into runs (one per robot x trajectory x
  samples x distribution x actuation set x limits x workers), each with a stable id;
- :mod:`.stages`: the one way a stage is timed, and the staged inverse dynamics;
- :mod:`.figures`: the quality figures of a result; :mod:`.baseline`: the naive
  per-sample QP the pipeline is measured against;
- :mod:`.task`: one run (executed on a worker) -> one row;
- :mod:`.journal`: rows appended as they complete (resumable);
- :mod:`.runner`: the suite through :mod:`parallel_dyn.studies.executor`;
- :mod:`.table`, :mod:`.environment`, :mod:`.report`: results.csv/json,
  environment.json, report.md/html; :mod:`.compare`: two result folders.
"""
