"""Shared fixtures: the built-in robots and short trajectories."""
from __future__ import annotations

import numpy as np
import pytest

from parallel_dyn.description import load_robot
from parallel_dyn.trajectory import TaskTrajectory, reference_spiral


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
