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
(types added later), torques given as a function, a robot with joint friction.
"""
from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from ..model.closures import (FrameClosure, PlanarPointClosure, PointClosure, PrismaticClosure,
                              RevoluteClosure, SubspaceClosure, UniversalClosure)
from .torques import TorqueTable
from ..kernels.compiled import closure_spec
from .. import kernels

#: The closure classes whose mathematics the C++ has (src/closures.cpp, shared with the
#: batched kernels); the exact classes only: a subclass may change the mathematics.
_COMPILED = (PointClosure, PlanarPointClosure, FrameClosure, RevoluteClosure, UniversalClosure,
             PrismaticClosure, SubspaceClosure)


def has_counterpart(closure) -> bool:
    """Whether the C++ has this closure's mathematics (its exact class is one of
    ``_COMPILED``; a subclass may change the mathematics)."""
    return type(closure) in _COMPILED


def _spec(loops):
    """kernels.compiled.closure_spec of the loops: (kinds, frames_a, frames_b, E, r, B),
    the one description of closures the C++ reads, or None."""
    return closure_spec(loops)


def _core():
    """The extension module when the compiled kernels are in use, else None."""
    if kernels.BACKEND != "compiled":
        return None
    from ..kernels import _core  # deferred: the extension exists only where it was built
    return _core if hasattr(_core, "Simulator") else None


def why_not(sim, torques=None) -> str:
    """Why ``sim`` (a ClosedLoopSimulator) cannot run on the compiled loop ('' if it can)."""
    if sim.method != "rk4":
        return f"method '{sim.method}' runs on the Python loop (the compiled one is RK4)"
    if sim.dynamics != "kkt":
        return f"dynamics '{sim.dynamics}' runs on the Python loop"
    if getattr(getattr(sim, "robot", None), "friction", None) is not None:
        return "joint friction (robot.yaml friction) runs on the Python loop"
    if torques is not None and type(torques) is not TorqueTable:
        return "torques given as a function run on the Python loop (it calls them)"
    bad = [f"'{c.name}' ({c.kind})" for c in sim.loops.closures if not has_counterpart(c)]
    if bad:
        return "closure(s) " + ", ".join(bad) + " have no compiled counterpart"
    if _core() is None:
        return f"the compiled kernels are not in use ({kernels.reason or kernels.BACKEND})"
    if _spec(sim.loops) is None:
        return "the closures have no description for the compiled kernels (closure_spec)"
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
        kinds, fa, fb, E, r, B = _spec(sim.loops)
        self.model = sim.model
        #: (position_tol, max_drift, max_speed, max_newton) the loop was built with
        self.settings = (sim.position_tol, sim.max_drift, sim.max_speed, sim.max_newton)
        self.core = _core().Simulator(
            sim.model.saveToString(), kinds, fa, fb, np.ascontiguousarray(E, float), r,
            np.ascontiguousarray(B, float), [int(i) for i in sim.iv],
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
        if not torques.jumps.size:
            knots = np.ascontiguousarray(torques.t, dtype=float)
            coef = np.ascontiguousarray(torques._coef, dtype=float)
            return Q, V, self.core.run(np.ascontiguousarray(q, float),
                                       np.ascontiguousarray(v, float), times, float(dt),
                                       knots, coef, Q, V)
        # a table with jumps: one run per piece between jumps (``times`` holds the jumps),
        # each on its piece's own polynomials, so that a step ending at a jump takes the
        # value just before it and the next step the value just after it
        Q[0], V[0] = q, v
        total = {"code": 0, "steps": 0, "evaluations": 0}
        start = 0
        for a, b in torques.pieces:
            t_hi = torques.t[b - 1]
            stop = int(np.searchsorted(times, t_hi, side="right")) - 1 \
                if b < len(torques.t) else len(times) - 1
            if stop <= start:
                continue
            knots = np.ascontiguousarray(torques.t[a:b], dtype=float)
            coef = np.ascontiguousarray(torques._coef[a:b - 1], dtype=float)
            if len(knots) < 2:
                continue
            seg = np.ascontiguousarray(times[start:stop + 1])
            Qs, Vs = np.empty((len(seg), model.nq)), np.empty((len(seg), model.nv))
            st = self.core.run(np.ascontiguousarray(Q[start], float),
                               np.ascontiguousarray(V[start], float), seg, float(dt), knots,
                               coef, Qs, Vs)
            total["steps"] += st["steps"]
            total["evaluations"] += st["evaluations"]
            if st["code"]:
                return Q, V, {**st, "steps": total["steps"], "evaluations": total["evaluations"]}
            Q[start:stop + 1], V[start:stop + 1] = Qs, Vs
            start = stop
            if start == len(times) - 1:
                break
        return Q, V, total
