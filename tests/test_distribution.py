"""Each distribution is optimal for its objective; the paper's section-5 conclusions hold."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from parallel_dyn.kinematics import solvers as kin
from parallel_dyn.dynamics.distribution import OBJECTIVES, build_problem, solve
from parallel_dyn.errors import DistributionError, InfeasibleLimitsError
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.trajectories.base import reference_spiral


@pytest.fixture(scope="module")
def results(rrr):
    motion = kin.track(rrr, reference_spiral(201))
    return {obj: inverse_dynamics(rrr, motion, obj, wrench_joints=["A3"]) for obj in OBJECTIVES}


@pytest.mark.parametrize("objective", ["min-force", "min-power", "min-norm"])
def test_kkt_conditions(results, objective):
    """Feasible, and the objective's gradient is orthogonal to the feasible directions."""
    p, tau = results[objective].problem, results[objective].tau
    for k in range(1, len(p.t) - 1, 5):
        A, b, H, g = p.A[k], p.b[k], p.H[k], p.g[k]
        assert np.linalg.norm(A @ tau[k] - b) < 1e-10 * max(1.0, np.linalg.norm(b))
        Z = scipy.linalg.null_space(A)
        grad = H @ tau[k] + g
        assert np.linalg.norm(Z.T @ grad) < 1e-8 * max(np.linalg.norm(grad), np.linalg.norm(H) * 1e-6)
        # strict convexity on the feasible set: the optimum is unique
        assert np.linalg.eigvalsh(Z.T @ H @ Z).min() > 0


def test_min_force_has_the_smallest_passive_force_sum_at_every_sample(results):
    ref = results["min-force"].passive_force_sum()
    for obj, res in results.items():
        assert np.all(ref <= res.passive_force_sum() * (1 + 1e-9) + 1e-15), obj


def test_min_power_uses_the_least_power_at_every_sample(results):
    ref = results["min-power"].power_objective()
    for obj in ("min-force", "min-norm"):
        other = results[obj].power_objective()
        # regularisation eps = 1e-6 of the largest rate^2 bounds the excess
        assert np.all(ref <= other * (1 + 1e-5) + 1e-12 * other.max()), obj
    # the non-redundant torques have tau_A3 = 0: compare on the rates of A1, A2 only
    nr = results["non-redundant"]
    other = np.sum((nr.tau * nr.dynamics.actuated_rates) ** 2, axis=1)
    assert np.all(ref <= other * (1 + 1e-5) + 1e-12 * other.max())


def test_non_redundant_mode_leaves_A3_passive(results, rrr):
    nr = results["non-redundant"]
    assert nr.actuated == ("A1", "A2")
    assert np.all(nr.tau_for(["A3"]) == 0.0)
    # A3's joint transmits no moment about its axis: it really is passive
    j = nr.dynamics.joint_index("A3")
    assert np.abs(nr.joint_wrenches[:, j, 5]).max() < 1e-12
    # and A1, A2 carry all: the two-actuator equation N tau = r is square and solved exactly
    assert np.abs(np.einsum("kda,ka->kd", nr.problem.A, nr.tau) - nr.problem.b).max() < 1e-10


def test_section_5_conclusions(results):
    peak = {o: np.abs(r.tau).max() for o, r in results.items()}
    # "the peak value of driving torque in mode 2 is about half of that in mode 1"
    assert 0.4 < peak["min-force"] / peak["non-redundant"] < 0.65
    # "the driving torque in mode 3 is between the values in above two modes"
    assert peak["min-force"] < peak["min-power"] < peak["non-redundant"]
    # passive-joint forces: mode 3 larger than mode 2 (the paper: about twice)
    f = {o: max(np.linalg.norm(r.joint_force(j), axis=1).max() for j in r.passive_joints)
         for o, r in results.items()}
    assert 1.3 < f["min-power"] / f["min-force"] < 2.5


def test_min_power_reports_its_regularisation(results):
    reg = results["min-power"].problem.regularisation
    assert reg["eps"] > 0 and reg["floor_rad2_per_s2"] > 0
    assert reg["samples_at_rest"] == 2  # the quintic timing starts and ends at rest


def test_limits_are_respected_and_infeasible_limits_are_named(results, rrr):
    dyn = results["min-force"].dynamics
    free = results["min-force"].tau
    cap = 0.8 * np.abs(free[:, 0]).max()
    prob = build_problem(dyn, "min-force", passive_joints=rrr.passive_joints,
                         limits={"A1": (-cap, cap)})
    sol = solve(prob)
    assert np.abs(sol.tau[:, 0]).max() <= cap * (1 + 1e-9)
    assert np.abs(np.einsum("kda,ka->kd", prob.A, sol.tau) - prob.b).max() < 1e-9
    # limits so tight that no torques produce the motion
    tiny = 1e-3 * np.abs(free).max()
    prob = build_problem(dyn, "min-force", passive_joints=rrr.passive_joints,
                         limits={j: (-tiny, tiny) for j in dyn.actuated})
    with pytest.raises(InfeasibleLimitsError) as err:
        solve(prob)
    e = err.value
    assert e.joint in dyn.actuated and e.excess > 0
    assert f"sample {e.sample}" in str(e) and e.joint in str(e)
    # the named sample really is infeasible: every tau with N tau = r has
    # max|tau_i| >= ||tau||_2 / sqrt(n_act) >= ||tau_min_norm||_2 / sqrt(n_act) > tiny
    k = e.sample
    tau_mn = np.linalg.lstsq(prob.A[k], prob.b[k], rcond=None)[0]
    assert np.linalg.norm(tau_mn) / np.sqrt(len(dyn.actuated)) > tiny


def test_unknown_objective_lists_the_valid_ones(results):
    with pytest.raises(DistributionError, match="min-force"):
        build_problem(results["min-force"].dynamics, "min-energy")
    with pytest.raises(DistributionError, match="as many actuators"):
        build_problem(results["min-force"].dynamics, "non-redundant")


@pytest.mark.parametrize("method", ["stacked", "per-sample"])
def test_solution_reports_its_kkt_residuals_and_status(results, rrr, method):
    """Residuals as a QP solver reports them, recomputed here from the problem: primal
    |N tau - r| and the bound violation, dual |H tau + g + N^T y + z| (the multipliers
    of the samples ProxSuite solved with an active bound included: y accounts for z);
    an independent check of the dual: y equals the least-squares solution of N^T y =
    -(H tau + g + z) at every sample. A perturbed tau is 'solved inaccurate'."""
    from parallel_dyn.dynamics.distribution import SOLVED, SOLVED_INACCURATE, kkt_residuals
    dyn = results["min-force"].dynamics
    cap = 0.8 * np.abs(results["min-force"].tau[:, 0]).max()
    p = build_problem(dyn, "min-force", passive_joints=rrr.passive_joints,
                      limits={"A1": (-cap, cap)})
    sol = solve(p, method=method)
    active = np.nonzero(np.abs(sol.z).max(axis=1) > 0)[0]
    assert active.size > 0  # the limit binds somewhere: the ProxSuite samples are tested
    assert sol.status == SOLVED and sol.inaccurate.size == 0
    for k in list(active[:5]) + [0, len(p.t) // 2]:
        A, b, H, g = p.A[k], p.b[k], p.H[k], p.g[k]
        viol = np.maximum(sol.tau[k] - p.upper, 0) + np.maximum(p.lower - sol.tau[k], 0)
        assert sol.primal_residual[k] == pytest.approx(
            max(np.abs(A @ sol.tau[k] - b).max(), viol.max()), abs=1e-15)
        rhs = -(H @ sol.tau[k] + g + sol.z[k])
        y = np.linalg.lstsq(A.T, rhs, rcond=None)[0]
        assert np.abs(y - sol.y[k]).max() <= 1e-9 * max(1.0, np.abs(y).max()), k
        assert sol.dual_residual[k] <= 1e-9 * max(1.0, np.abs(H @ sol.tau[k]).max()), k
    bad = sol.tau.copy()
    bad[3] += 1e-3
    primal, dual, inaccurate = kkt_residuals(p, bad, sol.y, sol.z)
    viol = np.maximum(bad[3] - p.upper, 0) + np.maximum(p.lower - bad[3], 0)
    assert inaccurate.tolist() == [3]
    assert primal[3] == pytest.approx(max(np.abs(p.A[3] @ bad[3] - p.b[3]).max(), viol.max()))
    assert SOLVED_INACCURATE == "solved inaccurate"
