"""Studies built from the library's steps: they answer a question about robots.

Owns: the paper's 3-RRR study (``paper``), the independent verification by replay
in two engines (``verify``), the physics smoke checks of any robot (``checks``) and
the executor shared by benchmark suites and design studies (``executor``: in this
process or on Dask).

May import: every layer below the viewer and the CLI.
"""
