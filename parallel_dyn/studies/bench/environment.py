"""environment.json: what the timings of a suite were measured on."""
from __future__ import annotations

import os
import platform
import subprocess
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from ...version import __version__


#: Distributions whose versions are recorded (absent ones are recorded as null).
PACKAGES = ("pin", "proxsuite", "numpy", "scipy", "mujoco", "dask", "distributed", "matplotlib",
            "pyyaml", "rich", "example-robot-data")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _memory_gb() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 2)
    except (OSError, ValueError):
        pass
    return None


def git_state(folder: Path) -> dict:
    """{'commit': sha or None, 'dirty': bool or None} of the repository holding ``folder``."""
    def git(*args):
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True,
                              timeout=10)
    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        status = git("status", "--porcelain", "--untracked-files=no")
        return {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def environment() -> dict:
    """Package versions, Python, CPU, cores, memory, load average, git commit, time
    (JSON-ready)."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return {
        "parallel_dyn": __version__,
        "git": git_state(Path(__file__).resolve().parent),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cores_available": cores,
        "cores_total": os.cpu_count(),
        "memory_gb": _memory_gb(),
        # what else ran: timings on a loaded machine measure the contention too
        "load_average_1_5_15_min": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "packages": versions,
        "time": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
