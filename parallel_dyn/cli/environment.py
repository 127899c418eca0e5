"""Every ``PARALLEL_DYN_*`` environment variable the package reads, checked before a
command runs: a wrong value is one error naming the variable and what is valid (exit
status 2), never a silent default nor a failure further down under another name.

=================================  ============================================================
variable                           meaning (valid values)
=================================  ============================================================
``PARALLEL_DYN_KERNELS``           the kernels' implementation: ``python`` or ``compiled``
                                   (unset: compiled when built, else Python)
``PARALLEL_DYN_THREADS``           threads per batch of the compiled kernels: a positive integer
``PARALLEL_DYN_CHUNK``             samples per chunk of a chunked run: a positive integer
``PARALLEL_DYN_LOG``               stage messages on stderr: ``debug``, ``info``, ``warning``,
                                   ``error``
``PARALLEL_DYN_ROBOTS``            folders of robot folders added to the catalog
                                   (``os.pathsep``-separated): each an existing folder
``PARALLEL_DYN_THIRDPARTY``        the ``robots`` folder of a checkout of
                                   example-parallel-robots: an existing folder
=================================  ============================================================

Read by the test suite and CI only: ``PARALLEL_DYN_REQUIRE_THIRDPARTY`` and
``PARALLEL_DYN_REQUIRE_COMPILED`` (tests/conftest.py, tests/test_kernels.py, .ci/run),
``PARALLEL_DYN_DESIGN_TEST_CRASH_ONCE`` (a crash injected into one design evaluation,
:mod:`parallel_dyn.studies.design.evaluate`, for the resume tests). The library's
readers check their own variable too (:func:`parallel_dyn.kernels.settings.default_threads`,
:func:`parallel_dyn.dynamics.chunked.chunk_size`,
:func:`parallel_dyn.importers.search_path.robot_search_path`, the kernels' selection).
"""
from __future__ import annotations

import os
from pathlib import Path

from ..dynamics.chunked import CHUNK_ENV, chunk_size
from ..errors import ParallelDynError, SettingError
from ..importers.catalog import THIRDPARTY_ENV
from ..importers.search_path import ROBOTS_ENV, robot_search_path
from ..kernels.settings import CHOICES, KERNELS_ENV, THREADS_ENV, default_threads

#: The variable of the stage messages and its levels (``parallel_dyn.cli``).
LOG_ENV = "PARALLEL_DYN_LOG"
LOG_LEVELS = ("debug", "info", "warning", "error")
#: Every variable a user may set, in the order of the table above.
VARIABLES = (KERNELS_ENV, THREADS_ENV, CHUNK_ENV, LOG_ENV, ROBOTS_ENV, THIRDPARTY_ENV)


def _kernels(value: str) -> None:
    if value.lower() not in CHOICES:
        raise SettingError(f"${KERNELS_ENV}={value!r} is not a kernel implementation; "
                           f"valid: {', '.join(CHOICES)} (or unset)")


def _log(value: str) -> None:
    if value.lower() not in LOG_LEVELS:
        raise SettingError(f"${LOG_ENV}={value!r} is not a level; valid: "
                           f"{', '.join(LOG_LEVELS)} (or unset: nothing logged)")


def _thirdparty(value: str) -> None:
    if not Path(value).expanduser().is_dir():
        raise SettingError(f"${THIRDPARTY_ENV}={value!r} is not a folder; valid: the 'robots' "
                           "folder of a checkout of example-parallel-robots (or unset)")


_CHECKS = {
    KERNELS_ENV: _kernels,
    THREADS_ENV: lambda value: default_threads(),
    CHUNK_ENV: lambda value: chunk_size(),
    LOG_ENV: _log,
    ROBOTS_ENV: lambda value: robot_search_path(),
    THIRDPARTY_ENV: _thirdparty,
}


def check_environment(environ=None) -> None:
    """Check every set ``PARALLEL_DYN_*`` variable of :data:`VARIABLES`.

    Args:
        environ: the environment (default: ``os.environ``); checks read ``os.environ``
            through the library's readers, so pass None except in tests of this function.
    Raises:
        SettingError: the first variable with a wrong value, named with its valid values.
    """
    env = os.environ if environ is None else environ
    for name in VARIABLES:
        value = env.get(name, "").strip()
        if not value:
            continue
        try:
            _CHECKS[name](value)
        except SettingError:
            raise
        except ParallelDynError as exc:  # the library reader's own message names the variable
            raise SettingError(str(exc)) from None
