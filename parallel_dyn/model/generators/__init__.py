"""Parametric robot families that write robot folders (URDF + robot.yaml).

``planar`` (the paper's n-RRR with a point end effector, the 5-bar), ``platform``
(planar n-RRR with a platform), ``spatial`` (the delta, and the URDF/YAML helpers the
others share), ``stewart`` (n-UPS Gough-Stewart), ``prr`` (planar 3-PRR),
``linear_delta``. Each module has a parameters dataclass and
``write_<family>(folder, params)``; the committed robots under ``robots/`` are their
output (a test checks it). ``registry`` is the one table of families (names,
aliases, writers) that ``generate``, bench suites and design studies read.

May import: the foundation and ``model.analytic``.
"""
