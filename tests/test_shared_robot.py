"""A loaded robot is immutable and shared by threads: each thread gets its own
Pinocchio workspace, and results from several threads at once equal one thread's."""
from __future__ import annotations

import dataclasses
import pickle
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import parallel_dyn as pd


def test_fields_and_mappings_are_read_only(rrr):
    with pytest.raises(dataclasses.FrozenInstanceError):
        rrr.name = "other"
    with pytest.raises(TypeError):
        rrr.working_modes["x"] = rrr.working_mode()
    with pytest.raises(TypeError):
        rrr.meta["source"] = "changed"
    renamed = dataclasses.replace(rrr, name="copy")
    assert renamed.name == "copy" and rrr.name == "3rrr"
    assert renamed.data is not rrr.data  # a copy has its own workspaces


def test_each_thread_has_its_own_workspace(rrr):
    import threading
    seen = []
    threads = [threading.Thread(target=lambda: seen.append(rrr.data)) for _ in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    mine = rrr.data
    assert mine is rrr.data  # stable within a thread
    assert len({id(d) for d in (*seen, mine)}) == 3  # one workspace per thread


def test_inverse_dynamics_from_several_threads_is_identical(rrr):
    """Four threads at once on one robot: every result equals the serial one, bit for
    bit (a shared pin.Data written by two threads would mix their samples)."""
    traj = pd.reference_spiral(150)
    serial = {m: pd.inverse_dynamics(rrr, traj, m).tau for m in pd.OBJECTIVES}
    jobs = [m for m in pd.OBJECTIVES for _ in range(2)]
    with ThreadPoolExecutor(4) as ex:
        results = list(ex.map(lambda m: (m, pd.inverse_dynamics(rrr, traj, m).tau), jobs))
    for mode, tau in results:
        assert np.array_equal(tau, serial[mode]), mode


def test_a_robot_pickles_and_computes_the_same(rrr):
    """Pickling keeps the fields (not the workspaces): a copy gives equal torques."""
    copy = pickle.loads(pickle.dumps(rrr))
    traj = pd.reference_spiral(50)
    a = pd.inverse_dynamics(rrr, traj, "min-force").tau
    b = pd.inverse_dynamics(copy, traj, "min-force").tau
    assert np.array_equal(a, b) and dict(copy.actuation_sets) == dict(rrr.actuation_sets)
