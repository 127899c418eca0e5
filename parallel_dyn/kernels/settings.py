"""The kernels' settings: which implementation, how many threads, and their errors."""
from __future__ import annotations

import os
import threading
from contextlib import contextmanager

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


_local = threading.local()


@contextmanager
def single_thread():
    """Within it, the calling thread's kernels run on one thread (``default_threads()``
    is 1 in this thread only): for work already split over a thread pool."""
    before = getattr(_local, "threads", None)
    _local.threads = 1
    try:
        yield
    finally:
        _local.threads = before


def default_threads() -> int:
    """Threads per batch of the compiled kernels: 1 inside :func:`single_thread`, else
    ``$PARALLEL_DYN_THREADS``, else the cores this process may run on."""
    if getattr(_local, "threads", None):
        return _local.threads
    env = os.environ.get(THREADS_ENV, "").strip()
    if env:
        try:
            threads = int(env)
        except ValueError:
            threads = 0
        if threads < 1:
            raise KernelsUnavailableError(
                f"${THREADS_ENV}={env!r} is not a number of threads; valid: a positive integer "
                "(or unset: the cores this process may run on)")
        return threads
    return _cores()


_CORES: dict[int, int] = {}


def _cores() -> int:
    """The cores this process may run on (asked once per process: a system call at
    every kernel call cost about 0.3 us per sample on 1000-sample batches)."""
    pid = os.getpid()
    if pid not in _CORES:
        try:
            _CORES[pid] = max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # not on Linux
            _CORES[pid] = max(1, os.cpu_count() or 1)
    return _CORES[pid]


#: Bytes glibc's malloc keeps at the top of its heap by :func:`retain_freed_memory`.
TOP_PAD_BYTES = 64 << 20
#: Blocks up to this size come from the heap after :func:`retain_freed_memory` (glibc's
#: own upper limit of its adaptive mmap threshold on 64-bit systems).
MMAP_THRESHOLD_BYTES = 32 << 20


def retain_freed_memory(pad_bytes: int = TOP_PAD_BYTES) -> bool:
    """Ask glibc's malloc to keep ``pad_bytes`` of freed memory instead of handing it
    back to the system at once (``mallopt(M_TOP_PAD)``); True when it was applied.

    A batch allocates its arrays anew at each call (several MB for 1000 samples);
    with glibc's default, freed blocks at the top of the heap go back to the system
    and the next call page-faults them in again, about 1 us per sample on the 3-RRR
    pipeline (one fresh 4 kB page per sample). Process-wide, so the library never
    calls it itself: applications do (the ``inverse-dynamics`` command does, and the
    design study's worker processes, ``studies.design.evaluate.evaluate_batch``).
    Memory held stays bounded by ``pad_bytes`` beyond what is in use. No effect (False)
    off glibc.

    Also ``mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)``: arrays up to 32 MB come
    from the heap rather than from a fresh mmap each. glibc raises that threshold by
    itself as blocks are freed, but not once a trim threshold was set: Dask's worker
    processes start with ``MALLOC_TRIM_THRESHOLD_=65536``, which froze it at 128 kB
    and made every kernel output above it page-fault at each call (a design evaluation
    cost 51 ms of CPU on a worker against 33 ms with this, tests/bench by hand).
    """
    import ctypes  # deferred: ctypes.util loads subprocess; only Dask workers call this
    import ctypes.util
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    M_TOP_PAD, M_MMAP_THRESHOLD = -2, -3
    ok = bool(mallopt(ctypes.c_int(M_TOP_PAD), ctypes.c_int(int(pad_bytes))))
    return bool(mallopt(ctypes.c_int(M_MMAP_THRESHOLD), ctypes.c_int(MMAP_THRESHOLD_BYTES))) and ok
