"""The kernels' settings: which implementation, how many threads, and their errors."""
from __future__ import annotations

import os

from ..errors import ParallelDynError

#: Environment variable forcing the implementation ("python" or "compiled").
KERNELS_ENV = "PARALLEL_DYN_KERNELS"
#: Environment variable setting the default number of threads of the compiled kernels.
THREADS_ENV = "PARALLEL_DYN_THREADS"
CHOICES = ("python", "compiled")


class KernelsUnavailableError(ParallelDynError):
    """The compiled kernels were asked for and cannot be loaded (the reason is given)."""


class KernelsWarning(UserWarning):
    """The package was built without the compiled kernels and runs on the Python ones."""


def default_threads() -> int:
    """Threads per batch of the compiled kernels: ``$PARALLEL_DYN_THREADS``, else the
    cores this process may run on."""
    env = os.environ.get(THREADS_ENV, "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise KernelsUnavailableError(
                f"${THREADS_ENV}={env!r} is not a number of threads (a positive integer)") from None
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)
