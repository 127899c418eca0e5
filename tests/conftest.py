"""Shared fixtures: the built-in robots and short trajectories."""
from __future__ import annotations

import numpy as np
import pytest

from parallel_dyn.importers import load_robot
from parallel_dyn.trajectories.base import TaskTrajectory, reference_spiral


@pytest.fixture(scope="session")
def rrr():
    return load_robot("3rrr")


@pytest.fixture(scope="session")
def fivebar():
    return load_robot("5bar")


@pytest.fixture(scope="session")
def spiral():
    return reference_spiral(121)


def circle(center, radius: float, n: int = 101, duration: float = 0.5, t=None) -> TaskTrajectory:
    """A smooth closed circle with quintic timing (zero rate at both ends) [m, s].

    Sampled at n instants on [0, duration], or at the given times ``t``.
    """
    t = np.linspace(0.0, duration, n) if t is None else np.asarray(t, float)
    u = t / duration
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
    dds = (60 * u - 180 * u**2 + 120 * u**3) / duration**2
    th = 2 * np.pi * s
    c, sn = np.cos(th), np.sin(th)
    x = np.column_stack([center[0] + radius * (c - 1), center[1] + radius * sn])
    d1 = radius * 2 * np.pi * np.column_stack([-sn, c])
    d2 = radius * (2 * np.pi) ** 2 * np.column_stack([-c, -sn])
    return TaskTrajectory(t, x, d1 * ds[:, None], d2 * (ds**2)[:, None] + d1 * dds[:, None])


@pytest.fixture(scope="session")
def fivebar_circle(fivebar):
    return circle(fivebar.working_mode().task, 0.03)


# -- third-party models: visible skips here, errors in CI ---------------------------------
#: With this variable set (not "" or "0"), as .ci/run does, a missing third-party model
#: folder stops the run before any test, and a skip for a third-party model is a failure.
REQUIRE_THIRDPARTY_ENV = "PARALLEL_DYN_REQUIRE_THIRDPARTY"
#: Words that identify the skip reason of a third-party test (besides the marker).
THIRDPARTY_WORDS = ("example-parallel-robots", "example-robot-data")


def thirdparty_required() -> bool:
    import os
    return os.environ.get(REQUIRE_THIRDPARTY_ENV, "") not in ("", "0")


def thirdparty_param(value, present: bool, reason: str):
    """A parametrisation value that skips visibly (with ``reason``) when its third-party
    model is absent, instead of leaving the list shorter."""
    if present:
        return pytest.param(value, marks=pytest.mark.thirdparty)
    return pytest.param(value, marks=[pytest.mark.thirdparty, pytest.mark.skip(reason=reason)])


def thirdparty_reason(name: str) -> str:
    """Why the third-party catalog robot ``name`` (cassie, gepetto/...) is absent."""
    from parallel_dyn.importers.catalog import thirdparty_hint
    if name.startswith("gepetto/"):
        return f"{name}: {thirdparty_hint()}"
    return f"{name}: example-robot-data is not installed (pip install example-robot-data)"


def _catalog_names() -> set[str]:
    from parallel_dyn.importers.catalog import entries
    return {e.name for e in entries()}


def thirdparty_robot(name: str):
    """A parametrisation value naming a third-party catalog robot: it skips, saying why,
    when that robot is absent (and fails instead under $PARALLEL_DYN_REQUIRE_THIRDPARTY)."""
    return thirdparty_param(name, name in _catalog_names(), thirdparty_reason(name))


def require_thirdparty(name: str) -> None:
    """Inside a test: skip it, saying why, when the third-party robot ``name`` is absent."""
    if name not in _catalog_names():
        pytest.skip(thirdparty_reason(name))


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "thirdparty: needs a third-party model (example-parallel-robots, "
                   f"example-robot-data); with ${REQUIRE_THIRDPARTY_ENV}=1 its skip is a failure")


def pytest_sessionstart(session):
    if not thirdparty_required():
        return
    from parallel_dyn.importers.sdf import cassie_sdf_path
    from parallel_dyn.importers.catalog import thirdparty_dir, thirdparty_hint
    missing = []
    if thirdparty_dir() is None:
        missing.append(thirdparty_hint())
    if cassie_sdf_path() is None:
        missing.append("example-robot-data's cassie_v2.sdf not found "
                       "(pip install example-robot-data)")
    if missing:
        raise pytest.UsageError(f"${REQUIRE_THIRDPARTY_ENV} is set but third-party models are "
                                "missing: " + "; ".join(missing))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if report.skipped and thirdparty_required() and not hasattr(report, "wasxfail"):
        lr = report.longrepr
        reason = lr[2] if isinstance(lr, tuple) and len(lr) == 3 else str(lr)
        if item.get_closest_marker("thirdparty") is not None or \
                any(w in reason for w in THIRDPARTY_WORDS):
            report.outcome = "failed"
            report.longrepr = (f"${REQUIRE_THIRDPARTY_ENV} is set but this third-party test "
                               f"was skipped: {reason}")
    return report


# -- the spiral on every library robot (tests/test_forward.py, tests/test_mujoco.py) -------
from parallel_dyn.dynamics.distribution import OBJECTIVES  # noqa: E402

#: Every robot of the library, and the modes replayed on it (all four on the paper's two).
ROBOT_MODES = {"3rrr": OBJECTIVES, "5bar": OBJECTIVES, "3rrr_platform": ("non-redundant",),
               "4rrr_platform": ("non-redundant", "min-force"), "delta": ("non-redundant",)}


def spiral_for(robot, n=1000):
    """The reference spiral (0.5 s) in the first two task coordinates, started at the
    working mode's task point; the other coordinates (z, rz) stay there."""
    sp = reference_spiral(n)
    nt = robot.task.size
    task = robot.working_mode().task
    start = np.zeros(nt) if task is None else np.asarray(task, float)
    x, xd, xdd = np.tile(start, (n, 1)), np.zeros((n, nt)), np.zeros((n, nt))
    x[:, :2] += sp.x
    xd[:, :2], xdd[:, :2] = sp.x_dot, sp.x_ddot
    return TaskTrajectory(sp.t, x, xd, xdd, tuple(robot.task.coordinates))


@pytest.fixture(scope="session")
def spiral_results():
    """Inverse dynamics of the spiral for every robot and mode of ROBOT_MODES (once per
    session): {(name, objective): (robot, result)}. Read-only: tests that change a robot
    load their own."""
    from parallel_dyn.dynamics.pipeline import inverse_dynamics
    out = {}
    for name, modes in ROBOT_MODES.items():
        robot = load_robot(name)
        motion = None
        for objective in modes:
            res = inverse_dynamics(robot, motion or spiral_for(robot), objective)
            motion = res.motion
            out[name, objective] = (robot, res)
    return out


# -- generated files compared as values (tests/test_robot_library.py, test_new_robots.py) -----
def _same_values(a, b, where: str, tol: float) -> None:
    """Assert nested YAML values equal, numbers within ``tol`` (relative and absolute)."""
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) or \
            not isinstance(b, (int, float)):
        if isinstance(a, dict) and isinstance(b, dict):
            assert list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
            for k in a:
                _same_values(a[k], b[k], f"{where}.{k}", tol)
        elif isinstance(a, list) and isinstance(b, list):
            assert len(a) == len(b), f"{where}: {len(a)} items != {len(b)}"
            for i, (x, y) in enumerate(zip(a, b)):
                _same_values(x, y, f"{where}[{i}]", tol)
        else:
            assert a == b, f"{where}: {a!r} != {b!r}"
        return
    assert abs(a - b) <= tol * max(1.0, abs(a), abs(b)), f"{where}: {a!r} != {b!r}"


def _numbers(text: str):
    """The whitespace-separated numbers of an XML attribute, or None if it is not numeric."""
    try:
        return [float(w) for w in text.split()]
    except ValueError:
        return None


def assert_same_generated(committed: str, generated: str, what: str, tol: float = 1e-12) -> None:
    """A committed generated file against the generator's text, compared as values: the
    same comment header and structure, numbers within ``tol`` (so that 0.0 and -0.0, or a
    last-digit difference of another platform's libm, are the same file). YAML by name
    ending in .yaml, else XML (URDF)."""
    if what.endswith(".yaml"):
        import yaml
        head = [ln for ln in committed.splitlines() if ln.startswith("#")]
        assert head == [ln for ln in generated.splitlines() if ln.startswith("#")], what
        _same_values(yaml.safe_load(committed), yaml.safe_load(generated), what, tol)
        return
    from lxml import etree
    ea, eb = etree.fromstring(committed.encode()), etree.fromstring(generated.encode())
    na, nb = list(ea.iter()), list(eb.iter())
    assert len(na) == len(nb), f"{what}: {len(na)} XML nodes != {len(nb)}"
    for x, y in zip(na, nb):
        where = f"{what}: line {x.sourceline} <{x.tag}>"
        assert x.tag == y.tag and list(x.attrib) == list(y.attrib), where
        assert (x.text or "").strip() == (y.text or "").strip(), where
        for key, va in x.attrib.items():
            vb = y.attrib[key]
            a, b = _numbers(va), _numbers(vb)
            if a is None or b is None or len(a) != len(b):
                assert va == vb, f"{where} {key}: {va!r} != {vb!r}"
            else:
                _same_values(a, b, f"{where} {key}", tol)
