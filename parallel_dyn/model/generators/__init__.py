"""Parametric robot families that write robot folders (URDF + robot.yaml).

``planar`` (the paper's n-RRR with a point end effector, the 5-bar), ``platform``
(planar n-RRR with a platform), ``spatial`` (the delta). Each module has a
parameters dataclass and ``write_<family>(folder, params)``; the committed robots
under ``robots/`` are their output (a test checks it).

May import: the foundation and ``model.analytic``.
"""
