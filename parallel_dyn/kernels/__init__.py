"""The per-sample hot loops behind one interface: Python reference or compiled C++.

Two implementations with the same functions and results (tests/test_kernels.py holds
them equal to 1e-12 relative on every catalog robot):

- :mod:`parallel_dyn.kernels.python`: Pinocchio's Python module, one call and one
  read per sample and frame (the reference, always available);
- :mod:`parallel_dyn.kernels.compiled`: C++ on the same Pinocchio (the ``pin``
  wheel's library), a whole batch per call, GIL released, optional threads.

The compiled one is chosen at import when it was built (``pip install -e .`` with a
C++ compiler), else the Python one. ``PARALLEL_DYN_KERNELS=python`` or ``=compiled``
forces the choice (``compiled`` raises :class:`KernelsUnavailableError` when it
was not built). ``PARALLEL_DYN_THREADS`` sets the default number of threads.

Functions: the names of :data:`KERNELS` (see :mod:`parallel_dyn.kernels.python` for
their arguments and shapes), bound here to the implementation in use.
"""
from __future__ import annotations

import os
import warnings
from pathlib import Path
from types import ModuleType

from . import python

from .settings import (CHOICES, KERNELS_ENV, THREADS_ENV, KernelsUnavailableError,
                       KernelsWarning, default_threads, retain_freed_memory,
                       single_thread)

#: The kernels: every implementation defines these functions, and this package binds
#: each name to the implementation in use (:func:`use`).
KERNELS = ("frame_placements", "frame_bias", "rnea", "projection", "joint_wrench_maps",
           "track_positions", "lu_solve", "loop_terms", "task_terms", "newton_points",
           "distribution_reduce", "distribution_free", "gram", "lu_factor", "lu_solve_factored",
           "path_screen", "inverse_condition", "csv_rows")


def _build_status() -> str | None:
    """What the build recorded (CMakeLists.txt): 'built ...' or 'not built: <what is missing>'."""
    f = Path(__file__).with_name("_core_status.txt")
    try:
        return f.read_text().strip()
    except OSError:
        return None


def _load_compiled() -> tuple[ModuleType | None, str]:
    """(the compiled implementation or None, why not)."""
    status = _build_status()
    try:
        import pinocchio as pin  # before the extension: one libpinocchio in the process
        from . import _core  # deferred: absent without the C++ build
    except ImportError as exc:
        if status and status.startswith("not built: "):
            return None, ("parallel_dyn was installed without its compiled kernels: "
                          + status[len("not built: "):])
        return None, (f"the extension parallel_dyn.kernels._core cannot be imported ({exc}); "
                      "build it with: python3 -m pip install -e .")
    if _core.pinocchio_version != pin.__version__:
        return None, (f"the extension was built against Pinocchio {_core.pinocchio_version}, "
                      f"the pin module is {pin.__version__}: reinstall parallel_dyn")
    from . import compiled  # deferred: it needs _core, absent without the C++ build
    return compiled, ""


class _Refused:
    """Stands in for an implementation that cannot be had: every kernel raises the
    error (so that importing the package, and ``--help``, still work, and the CLI
    reports the bad setting in one line when a computation starts)."""

    NAME = "unavailable"

    def __init__(self, error: KernelsUnavailableError):
        self.error = error

    def _raise(self, *args, **kwargs):
        raise self.error

    def __getattr__(self, name: str):
        if name in KERNELS:
            return self._raise
        raise AttributeError(name)


def _select() -> tuple[object, str]:
    want = os.environ.get(KERNELS_ENV, "").strip().lower()
    if want and want not in CHOICES:
        err = KernelsUnavailableError(
            f"${KERNELS_ENV}={want!r} is not a kernel implementation; valid: {', '.join(CHOICES)}")
        return _Refused(err), str(err)
    if want == "python":
        return python, f"${KERNELS_ENV}=python"
    impl, why = _load_compiled()
    if impl is not None:
        return impl, ""
    if want == "compiled":
        err = KernelsUnavailableError(f"${KERNELS_ENV}=compiled but the compiled kernels are "
                                      f"unavailable: {why}")
        return _Refused(err), str(err)
    if (_build_status() or "").startswith("not built"):
        # the one warning of an installation without a C++ toolchain
        warnings.warn(f"{why}; it runs on its Python kernels", KernelsWarning,
                      stacklevel=3)
    return python, why


def compiled_or_none() -> ModuleType | None:
    """The compiled implementation when it can be loaded, else None (whatever is chosen)."""
    return _load_compiled()[0]


def use(name: str) -> str:
    """Switch the implementation in use ("python" or "compiled"); returns the previous one.

    Callers reach the kernels as ``kernels.frame_placements(...)`` (attribute looked
    up at each call), so the switch applies everywhere at once.

    Raises:
        KernelsUnavailableError: unknown name, or "compiled" when it is not built.
    """
    global impl, BACKEND
    if name not in CHOICES:
        raise KernelsUnavailableError(f"unknown kernel implementation {name!r}; valid: "
                                      f"{', '.join(CHOICES)}")
    new = python
    if name == "compiled":
        new, why = _load_compiled()
        if new is None:
            raise KernelsUnavailableError(f"the compiled kernels are unavailable: {why}")
    old = BACKEND
    impl, BACKEND = new, new.NAME
    _bind(new)
    return old


def _bind(implementation) -> None:
    """Bind every name of :data:`KERNELS` in this package to ``implementation``'s."""
    globals().update({k: getattr(implementation, k) for k in KERNELS})


#: The implementation in use and, for the Python one, why.
impl, reason = _select()
BACKEND: str = impl.NAME
_bind(impl)

__all__ = ["BACKEND", "CHOICES", "KERNELS", "KernelsUnavailableError", "KernelsWarning",
           "compiled_or_none", "default_threads", "impl", "python", "reason",
           "retain_freed_memory", "single_thread", "use", *KERNELS]
