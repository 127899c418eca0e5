"""Results as files: CSV tables and JSON summaries, figures, folder comparisons.

Owns: the output contract of the CLI (``tables``), publication figures with
matplotlib (``plots``, imported only when a figure is drawn), and the value-by-value
comparison of two output folders (``compare``).

May import: the foundation, ``model``, ``trajectories``, ``kinematics``, ``dynamics``.
"""
