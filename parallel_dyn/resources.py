"""Resource limits, checked before the work they protect.

A computation that would exhaust the machine is refused up front with a
:class:`~parallel_dyn.errors.ResourceLimitError` that names the limit and how to
raise it, instead of growing until the kernel kills it (a generated 3-RRR with 500
pivots: Pinocchio's ``createData`` alone would need about 40 GB), sitting for
minutes in a native call (a 50 MB URDF) or ending in a MemoryError traceback
(``--trajectory /dev/zero``, ``simulate --dt 1e-9``).

The limits (:data:`DEFAULT_LIMITS`; docs/robustness.md) are process-wide. The
command line raises them with ``--limit NAME=VALUE`` (repeatable), the Python API
with :func:`set_limits` or the :func:`limits` context manager::

    from parallel_dyn import resources
    with resources.limits(steps=5e7):
        simulate(...)
"""
from __future__ import annotations

import csv
import os
from contextlib import contextmanager
from pathlib import Path

from .errors import InvalidArgumentError, ResourceLimitError

#: name -> (default, meaning). Sizes in MB (1e6 bytes), memory in GB (1e9 bytes).
DEFAULT_LIMITS = {
    "file_mb": (8.0, "largest robot description file read (URDF, robot.yaml, MJCF, SDF) [MB]"),
    "table_mb": (256.0, "largest CSV file read (trajectory, torques, joints) [MB]"),
    "joints": (1000, "most joints of a model"),
    "frames": (5000, "most frames (links + joints) of a model"),
    "memory_gb": (0.0, "most memory one computation may plan to use [GB]; 0: half of the "
                       "memory available when it starts"),
    "samples": (1_000_000, "most trajectory samples held in memory"),
    "steps": (10_000_000, "most simulation steps"),
    "yaml_nodes": (100_000, "most YAML nodes (after alias expansion) in a robot.yaml"),
}
_limits: dict[str, float] = {k: v[0] for k, v in DEFAULT_LIMITS.items()}

#: Bytes per nv^3 of one Pinocchio Data (measured with pin 4.1: 32-65 B for chains and
#: trees of 60-400 dofs; createData allocates per-joint matrices of size nv x nv).
PIN_DATA_BYTES_PER_NV3 = 70.0
#: Fixed bytes per joint of a Model and a Data (placements, inertias, frames, names).
PIN_BYTES_PER_JOINT = 20_000.0
#: Pinocchio Data objects a robot keeps alive at once (the robot's, the loader's checks).
PIN_DATAS = 3


def get_limit(name: str) -> float:
    """The current value of a limit (see :data:`DEFAULT_LIMITS`)."""
    if name not in _limits:
        raise InvalidArgumentError(f"unknown resource limit '{name}'; valid: "
                                   f"{', '.join(DEFAULT_LIMITS)}")
    return _limits[name]


def set_limits(**values: float) -> dict[str, float]:
    """Set limits by name; returns the previous values (for restoring them).

    Raises:
        InvalidArgumentError: an unknown name, or a value that is not a positive number
        (``memory_gb`` may be 0: half of the available memory).
    """
    previous = {}
    for name, value in values.items():
        get_limit(name)
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"limit {name} must be a number, got {value!r}") from None
        if not (v == v and v != float("inf")) or v < 0 or (v == 0 and name != "memory_gb"):
            raise InvalidArgumentError(f"limit {name} must be a positive finite number, got {value!r}")
        previous[name] = _limits[name]
        _limits[name] = v
    return previous


@contextmanager
def limits(**values: float):
    """Raise (or lower) limits inside a ``with`` block."""
    previous = set_limits(**values)
    try:
        yield
    finally:
        _limits.update(previous)


def parse_limit_option(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` of ``--limit`` -> (name, value); InvalidArgumentError otherwise."""
    name, sep, value = text.partition("=")
    name = name.strip().replace("-", "_")
    if not sep or name not in DEFAULT_LIMITS:
        raise InvalidArgumentError(
            f"--limit {text!r}: expected NAME=VALUE with NAME one of {', '.join(DEFAULT_LIMITS)}")
    try:
        return name, float(value if "_" not in value else "x")  # no digit separators
    except ValueError:
        raise InvalidArgumentError(f"--limit {text!r}: {value!r} is not a number") from None


# -- memory ------------------------------------------------------------------------------------

def available_memory() -> float:
    """Bytes the process may still allocate: MemAvailable, capped by a cgroup limit."""
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            avail = 8e9
    try:
        raw = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if raw != "max":
            used = float(Path("/sys/fs/cgroup/memory.current").read_text())
            avail = min(avail, float(raw) - used)
    except (OSError, ValueError):
        pass
    return max(avail, 0.0)


def memory_budget() -> float:
    """Bytes one computation may plan to use (``memory_gb``, or half the available)."""
    gb = get_limit("memory_gb")
    return gb * 1e9 if gb > 0 else 0.5 * available_memory()


def check_memory(needed_bytes: float, what: str) -> None:
    """ResourceLimitError when ``needed_bytes`` exceeds :func:`memory_budget`."""
    budget = memory_budget()
    if needed_bytes > budget:
        raise ResourceLimitError(
            f"{what} would need about {needed_bytes / 1e9:.3g} GB of memory, more than the "
            f"{budget / 1e9:.3g} GB this computation may use", limit="memory_gb",
            needed=needed_bytes / 1e9, allowed=budget / 1e9)


def pinocchio_memory(nv: int, njoints: int) -> float:
    """Estimated bytes of a Pinocchio Model with its Data objects (see the constants)."""
    return PIN_DATAS * PIN_DATA_BYTES_PER_NV3 * float(nv) ** 3 + PIN_BYTES_PER_JOINT * njoints


def check_model_size(*, joints: int, frames: int | None = None, nv: int | None = None,
                     what: str = "the model") -> None:
    """Refuse a model too large for the limits, before Pinocchio allocates it.

    Args:
        joints: number of joints; frames: of frames (links + joints), if known;
        nv: velocity dimension (default: one per joint).
    Raises:
        ResourceLimitError: more joints or frames than allowed, or an estimated
        Pinocchio model + data memory above the budget.
    """
    for name, n in (("joints", joints), ("frames", frames)):
        if n is not None and n > get_limit(name):
            raise ResourceLimitError(f"{what} has {n} {name}, more than allowed", limit=name,
                                     needed=n, allowed=get_limit(name))
    nv = joints if nv is None else nv
    check_memory(pinocchio_memory(nv, joints),
                 f"{what} ({joints} joints, {nv} velocity dofs: Pinocchio's data grows as nv^3)")


def check_samples(n: int, *, bytes_per_sample: float = 0.0, what: str = "the trajectory") -> None:
    """Refuse more samples than ``samples`` allows, or than the memory budget holds."""
    if n > get_limit("samples"):
        raise ResourceLimitError(f"{what} has {n} samples, more than allowed", limit="samples",
                                 needed=n, allowed=get_limit("samples"))
    if bytes_per_sample:
        check_memory(n * bytes_per_sample, f"{what} ({n} samples)")


def robot_bytes_per_sample(robot) -> float:
    """Estimated bytes the pipeline holds per trajectory sample of a robot.

    Dominated by the frames' Jacobians (F x 6 x nv), the stacked [K; J_task]
    ((m + n_task) x nv), the velocity basis (nv x dof) and the joint wrenches
    (joints x 6 x n_act) with their temporaries; measured on the 3-RRR as about
    6 kB per sample, which this formula gives within a factor of 2.
    """
    model = robot.model
    nv = model.nv
    F = len(robot.frame_sampler.frame_ids)
    rows = robot.loops.rows + robot.task.size
    na = max((len(s) for s in robot.actuation_sets.values()), default=1)
    floats = 3 * F * 6 * nv + 3 * rows * nv + 4 * nv * robot.dof + \
        2 * model.njoints * 6 * na + 12 * (model.nq + nv) + 16 * F
    return 8.0 * floats


#: Bytes a simulation records per step (q, v, task, torques, residual: a generous 64 floats).
BYTES_PER_STEP = 8 * 64


def check_steps(n: float, *, what: str = "the simulation",
                bytes_per_step: float = BYTES_PER_STEP) -> None:
    """Refuse more simulation steps than ``steps`` allows, or than the memory holds."""
    if n > get_limit("steps"):
        raise ResourceLimitError(f"{what} would take {n:.6g} steps, more than allowed "
                                 "(a larger --dt takes fewer)", limit="steps", needed=n,
                                 allowed=get_limit("steps"))
    check_memory(n * bytes_per_step, f"{what}, recording {n:.6g} steps")


# -- files -----------------------------------------------------------------------------------

def _file_limit(kind: str) -> tuple[str, float]:
    name = "table_mb" if kind == "table" else "file_mb"
    return name, get_limit(name) * 1e6


def check_file_size(path: str | Path, what: str, *, kind: str = "description") -> None:
    """Refuse a regular file larger than its limit (``file_mb`` or ``table_mb``)."""
    name, limit = _file_limit(kind)
    try:
        size = os.stat(path).st_size
    except OSError:
        return  # the reader reports it
    if size > limit:
        raise ResourceLimitError(f"{what} {path} is {size / 1e6:.3g} MB, larger than allowed",
                                 limit=name, needed=size / 1e6, allowed=limit / 1e6)


def read_limited_bytes(path: str | Path, what: str, *, kind: str = "description",
                       max_bytes: int | None = None) -> bytes:
    """The bytes of a file, refusing more than its limit even from a device or a pipe.

    Raises:
        OSError: the file cannot be read; ResourceLimitError: it is too large
        (``/dev/zero`` is stopped after the limit, not read forever).
    """
    name, limit = _file_limit(kind)
    if max_bytes is not None:
        limit = max_bytes
    check_file_size(path, what, kind=kind)
    with open(path, "rb") as fh:
        data = fh.read(int(limit) + 1)
    if len(data) > limit:
        raise ResourceLimitError(f"{what} {path} holds more than {limit / 1e6:.3g} MB",
                                 limit=name, needed=len(data) / 1e6, allowed=limit / 1e6)
    return data


#: Longest line a CSV reader accepts [characters].
MAX_LINE = 1 << 20


class LimitedText:
    """A text file object that raises ResourceLimitError past its size limit.

    For line-by-line readers (CSV) of files that may be devices or pipes.
    """

    def __init__(self, path: str | Path, what: str, *, kind: str = "table"):
        self.name, self.limit = _file_limit(kind)
        check_file_size(path, what, kind=kind)
        self.path, self.what = path, what
        self._fh = open(path, newline="", encoding="utf-8-sig")
        self._read = 0

    def __iter__(self):
        return self

    def __next__(self) -> str:
        line = self._fh.readline(min(int(self.limit) - self._read + 2, MAX_LINE + 1))
        if not line:
            raise StopIteration
        self._read += len(line)
        if len(line) > MAX_LINE:
            raise csv.Error(f"a line longer than {MAX_LINE / 1e6:.3g} MB")
        if self._read > self.limit:
            raise ResourceLimitError(f"{self.what} {self.path} holds more than "
                                     f"{self.limit / 1e6:.3g} MB", limit=self.name,
                                     needed=self._read / 1e6, allowed=self.limit / 1e6)
        return line

    def close(self) -> None:
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
