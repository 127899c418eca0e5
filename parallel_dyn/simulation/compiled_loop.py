"""The compiled integration loop of :class:`~parallel_dyn.simulation.engine.ClosedLoopSimulator`.

The whole loop of ``ClosedLoopSimulator.run`` for ``method='rk4'``,
``dynamics='kkt'`` runs in C++ (``parallel_dyn.kernels._core.Simulator``, built from
``src/simulator.cpp``) with the GIL released: the same classical RK4 on the joints'
Lie groups (RKMK through ``dIntegrate`` for non-commutative joints), the same
evaluation (forward kinematics, joint Jacobians, the closures' K and gamma,
Pinocchio's KKT ``forwardDynamics``), the same drift check, projection, non-finite
and speed checks, and the torque table's own spline coefficients. Python keeps the
validation, the start state's projection and the recording
(:class:`~parallel_dyn.simulation.results.Recorder` on the states the C++ loop
returns at the output times), so the result is the Python loop's to rounding
(``tests/test_simulation_compiled.py``).

What stays on the Python loop (:func:`why_not` says which applies): the Python
kernels in use (``PARALLEL_DYN_KERNELS=python``, or no compiler at install),
``method='ab4'``, ``dynamics='rigid'``, a closure type without a C++ counterpart
(types added later), torques given as a function.
"""
from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from ..model.closures import (FrameClosure, PlanarPointClosure, PointClosure, PrismaticClosure,
                              RevoluteClosure, SubspaceClosure, UniversalClosure)
from .torques import TorqueTable

#: C++ closure kinds (src/simulator.hpp): 0 constant selector with a linear residual,
#: 1 frame, 2 point + axes, 3 / 4 subspace of a point / frame, 5 prismatic.
_SELECTOR, _FRAME, _AXES, _SUB_POINT, _SUB_FRAME, _PRISMATIC = range(6)


def closure_spec(closure) -> tuple[int, int, list[float]] | None:
    """(kind, rows, data) of the C++ closure with this closure's mathematics, or None
    when the C++ has none (the exact registered classes only: a subclass may change
    the mathematics)."""
    cls = type(closure)
    if cls in (PointClosure, PlanarPointClosure):
        return _SELECTOR, closure.rows, np.asarray(closure.selector, float).ravel().tolist()
    if cls is FrameClosure:
        return _FRAME, 6, []
    if cls in (RevoluteClosure, UniversalClosure):
        u = np.asarray(closure._u, float).reshape(3)
        W = np.asarray(closure._W, float).reshape(3, -1)
        return _AXES, 3 + W.shape[1], u.tolist() + W.ravel().tolist()
    if cls is PrismaticClosure:
        return _PRISMATIC, 5, np.asarray(closure._E, float).reshape(3, 2).ravel().tolist()
    if cls is SubspaceClosure:
        E = np.asarray(closure.basis, float)
        kind = _SUB_POINT if closure.parent_kind == "point" else _SUB_FRAME
        return kind, E.shape[1], E.ravel().tolist()
    return None


def _core():
    """The extension module when the compiled kernels are in use, else None."""
    from .. import kernels
    if kernels.BACKEND != "compiled":
        return None
    from ..kernels import _core
    return _core if hasattr(_core, "Simulator") else None


def why_not(sim, torques=None) -> str:
    """Why ``sim`` (a ClosedLoopSimulator) cannot run on the compiled loop ('' if it can)."""
    if sim.method != "rk4":
        return f"method '{sim.method}' runs on the Python loop (the compiled one is RK4)"
    if sim.dynamics != "kkt":
        return f"dynamics '{sim.dynamics}' runs on the Python loop"
    if torques is not None and type(torques) is not TorqueTable:
        return "torques given as a function run on the Python loop (it calls them)"
    bad = [f"'{c.name}' ({c.kind})" for c in sim.loops.closures if closure_spec(c) is None]
    if bad:
        return "closure(s) " + ", ".join(bad) + " have no compiled counterpart"
    if _core() is None:
        from .. import kernels
        return f"the compiled kernels are not in use ({kernels.reason or kernels.BACKEND})"
    return ""


class CompiledLoop:
    """The C++ loop for one simulator's robot, actuated joints and settings.

    Args:
        sim: the ClosedLoopSimulator (its model, loops, actuated indices, tolerances).
    Raises:
        SimulationError: :func:`why_not` finds a reason.
    """

    def __init__(self, sim):
        reason = why_not(sim)
        if reason:
            raise SimulationError(f"the compiled loop cannot run this simulation: {reason}")
        specs = [closure_spec(c) for c in sim.loops.closures]
        closures = sim.loops.closures
        self.model = sim.model
        #: (position_tol, max_drift, max_speed, max_newton) the loop was built with
        self.settings = (sim.position_tol, sim.max_drift, sim.max_speed, sim.max_newton)
        self.core = _core().Simulator(
            sim.model.saveToString(), [s[0] for s in specs],
            [int(c.frame_a_id) for c in closures], [int(c.frame_b_id) for c in closures],
            [s[1] for s in specs], [s[2] for s in specs], [int(i) for i in sim.iv],
            float(sim.position_tol), float(sim.max_drift), float(sim.max_speed),
            int(sim.max_newton))

    def run(self, torques: TorqueTable, q: np.ndarray, v: np.ndarray, times: np.ndarray,
            dt: float) -> tuple[np.ndarray, np.ndarray, dict]:
        """Integrate from the projected state (q, v) at times[0], recording at ``times``.

        Returns:
            (Q (n, nq), V (n, nv), status): status ``code`` 0 when the run completed,
            else the failure (``engine.NON_FINITE``, ``DRIFT``, ``NO_CONVERGENCE``,
            ``RUNAWAY``) at time ``t`` [s] with its ``value``; ``steps`` and
            ``evaluations`` done. Rows of Q, V after a failure are not valid.
        """
        model = self.model
        self.core.set_gravity(np.ascontiguousarray(model.gravity.vector, dtype=float))
        times = np.ascontiguousarray(times, dtype=float)
        Q = np.empty((len(times), model.nq))
        V = np.empty((len(times), model.nv))
        knots = np.ascontiguousarray(torques.t, dtype=float)
        coef = np.ascontiguousarray(torques._coef, dtype=float)
        status = self.core.run(np.ascontiguousarray(q, float), np.ascontiguousarray(v, float),
                               times, float(dt), knots, coef, Q, V)
        return Q, V, status
