"""``python -m parallel_dyn``: the same as the ``parallel-dyn`` command."""
import sys

from .cli import main

sys.exit(main())
