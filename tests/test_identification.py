"""Dynamic identification (docs/identification.md): the regressor against the pipeline,
the base parameters against a hand derivation, noise-free recovery from a perturbed
robot (unknown to the identification), honest deviations under noise, bad logs."""
from __future__ import annotations

import csv

import numpy as np
import pinocchio as pin
import pytest

import parallel_dyn as pd
from parallel_dyn.cli import main
from parallel_dyn.dynamics.inverse import closed_loop_dynamics
from parallel_dyn.errors import IdentificationError
from parallel_dyn.identification.base import base_parameters, cached_joint_reach, random_samples
from parallel_dyn.identification.estimate import predict_torques, wls
from parallel_dyn.identification.excite import closed_motion, fourier
from parallel_dyn.identification.regressor import regressor, standard_parameters
from parallel_dyn.identification.robot_folder import body_inertial, write_robot_folder
from parallel_dyn.kinematics.reach import home_configuration
from parallel_dyn.report.tables import write_csv, write_inverse_dynamics

#: The robots of the recovery checks and their measured actuation sets.
RECOVERY = {"3rrr": "redundant", "5bar": "non_redundant", "delta": "non_redundant",
            "6ups": "non_redundant"}
#: Their motions: (fraction of the joint reach, harmonics). The spatial robots need wide
#: motions to excite their actuator offsets apart from gravity.
MOTIONS = {"3rrr": (0.5, 3), "5bar": (0.5, 3), "delta": (0.9, 5), "6ups": (0.9, 5)}
#: The friction the synthetic logs add to every motor: viscous, Coulomb, offset.
FRICTION = (0.02, 0.01, 0.005)


#: Catalog entries that cannot load (tests/test_catalog.py KNOWN_FAILURES).
CANNOT_LOAD = {"gepetto/kangaroo_like"}


def catalog_names():
    from parallel_dyn.importers.catalog import entries
    return [e.name for e in entries() if e.name not in CANNOT_LOAD]


def near_home_samples(robot, n, seed, spread=0.1):
    """Closed samples near the working mode: the non-redundant set moved by up to spread
    [rad] (a tenth of it [m] for prismatic joints) from home
    (rad or m) from home, random rates and accelerations (no reach sweep: cheap)."""
    from parallel_dyn.kinematics.solvers import (KinematicTrajectory, acceleration_from_actuated,
                                                 solve_actuated, velocity_from_actuated)
    rng = np.random.default_rng(seed)
    joints = robot.actuation(robot.actuation_name("non_redundant"))
    q0 = home_configuration(robot)
    Q, V, A = [], [], []
    # prismatic joints (m) by a tenth of the revolute ones' spread (rad)
    amp = np.array([spread / 10 if "P" in robot.model.joints[robot.joint_id(j)].shortname()
                    else spread for j in joints])
    while len(Q) < n:
        qa = robot.joint_positions(q0, joints) + rng.uniform(-amp, amp)
        try:
            q = solve_actuated(robot, qa, joints, q0)
        except pd.ParallelDynError:
            continue
        v = velocity_from_actuated(robot, q, joints, rng.standard_normal(len(joints)))
        Q.append(q), V.append(v)
        A.append(acceleration_from_actuated(robot, q, v, joints, rng.standard_normal(len(joints))))
    z = np.zeros((n, robot.dof))
    return KinematicTrajectory(np.arange(n, dtype=float), z, z, z, np.array(Q), np.array(V),
                               np.array(A), np.ones(n))


def perturbed(robot, seed):
    """Standard parameters with every body's mass and rotational inertia about its
    centre of mass scaled by independent factors in [0.7, 1.3] (pinocchio.Inertia
    recomposes them, so they stay a rigid body)."""
    rng = np.random.default_rng(seed)
    out = []
    for j in range(1, robot.model.njoints):
        I = robot.model.inertias[j]
        m, c, Ic = I.mass, I.lever, I.inertia
        s1, s2 = 1 + rng.uniform(-0.3, 0.3, 2)
        out.append(pin.Inertia(m * s1, c, Ic * s2).toDynamicParameters())
    return np.concatenate(out)


def fourier_motion(robot, seed, samples, harmonics=3, f=0.5, fraction=0.5):
    """A random periodic motion of the non-redundant set within half its reach."""
    joints = robot.actuation(robot.actuation_name("non_redundant"))
    q_home, reach = cached_joint_reach(robot, joints)
    bound = fraction * np.minimum(reach.minus, reach.plus) / (3 * harmonics)
    rng = np.random.default_rng(seed)
    a, b = (rng.uniform(-1, 1, (len(joints), harmonics)) * bound[:, None] for _ in range(2))
    t = np.linspace(0, 1 / f, samples, endpoint=False)
    return closed_motion(robot, t, *fourier(t, reach.home, a, b, f), joints, q_home)


def add_friction(robot, result):
    """Measured motor torques: the inverse dynamics plus viscous, Coulomb and offset."""
    fv, fc, off = FRICTION
    v = result.dynamics.actuated_rates
    return result.tau + fv * v + fc * np.sign(v) + off


def true_theta(robot, reg, pi):
    theta = np.zeros(reg.p)
    theta[:reg.n_inertial] = pi
    index = {n: k for k, n in enumerate(reg.names)}
    for j in reg.actuated:
        for prefix, value in zip(("fv_", "fc_", "off_"), FRICTION):
            theta[index[prefix + j]] = value
    return theta


def relative_errors(beta, truth, Wb, y):
    """|beta - truth| relative to max(|truth|, the size that alone would make the whole
    measured side): a parameter that is 0 in truth is judged by its effect."""
    effect = np.linalg.norm(y) / np.maximum(np.linalg.norm(Wb.reshape(-1, Wb.shape[-1]), axis=0),
                                            1e-300)
    return np.abs(beta - truth) / np.maximum(np.abs(truth), effect)


# -- 1. the regressor ----------------------------------------------------------------
@pytest.mark.parametrize("name", catalog_names())
def test_regressor_and_base_parameters_on_every_catalog_robot(name):
    """Y pi = r (the pipeline's projection of RNEA) to 1e-12 for every actuation set; the
    base parameters of half the samples reproduce the regressor on the other half."""
    try:
        robot = pd.load_robot(name)
    except pd.ParallelDynError as exc:
        pytest.skip(f"{name} does not load here ({str(exc)[:80]})")
    p = 10 * (robot.model.njoints - 1)
    n = p // robot.dof + 8
    motion = near_home_samples(robot, 2 * n, seed=2)
    for set_name in robot.actuation_sets:
        act = robot.actuation(set_name)
        reg = regressor(robot, motion, act)
        dyn = closed_loop_dynamics(robot, motion, act)
        r = reg.W[:, :, :reg.n_inertial] @ standard_parameters(robot)
        assert np.abs(r - dyn.r).max() <= 1e-12 * np.abs(dyn.r).max()
        assert np.array_equal(reg.N, dyn.N)
    from parallel_dyn.identification.base import qr_base
    from parallel_dyn.identification.regressor import parameter_units
    W = reg.W
    bp = qr_base(W[:n].reshape(-1, reg.p), reg.names, parameter_units(robot, reg.actuated))
    assert 0 < bp.rank < reg.p
    theta = np.random.default_rng(1).standard_normal(reg.p) * np.maximum(
        np.abs(np.concatenate([standard_parameters(robot), np.zeros(reg.p - p)])), 1e-3)
    full = W[n:] @ theta
    assert np.abs(full - bp.base_columns(W[n:]) @ bp.values(theta)).max() <= \
        1e-8 * np.abs(full).max(), bp.rank


def test_standard_parameters_are_pinocchios_and_the_3rrr_point_mass_is_body_P():
    robot = pd.load_robot("3rrr")
    pi = standard_parameters(robot)
    names = regressor(robot, random_samples(robot, 3), None).names
    P = robot.model.getJointId("Py")
    k = names.index("m_P")
    assert k == 10 * (P - 1)
    assert pi[k] == robot.model.inertias[P].mass > 0
    # first moment in the joint frame, inertia about the joint origin (parallel axes)
    I = robot.model.inertias[robot.model.getJointId("B1")]
    m, c, Ic = body_inertial(I.toDynamicParameters())
    assert np.allclose(c, I.lever) and np.allclose(Ic, I.inertia, atol=1e-18)


# -- 2. base parameters --------------------------------------------------------------
def test_base_parameters_of_the_3rrr_match_the_hand_derivation():
    """docs/identification.md: 11 inertial base parameters, 3 per chain (Izz of the
    proximal link with the elbow's share of the distal link, and the distal link's two
    first moments), the slider's mass (it moves along x only) and the point P's mass
    with the tips' shares. Their rows must span the QR's."""
    robot = pd.load_robot("3rrr")
    bp = base_parameters(robot, "redundant", friction=False)
    assert bp.rank == 11
    names = bp.names
    l1 = l2 = 0.244
    hand = []

    def row(**coef):
        r = np.zeros(len(names))
        for k, v in coef.items():
            r[names.index(k)] = v
        return r
    for i in "123":
        # Izz_proximal + l1^2 m_distal (the elbow's mass) ... with the tip's share of the
        # distal link moved to P: Izz_distal - l2 mx_distal, m_distal - mx_distal / l2
        hand.append(row(**{f"Izz_proximal{i}": 1, f"m_distal{i}": l1 ** 2,
                           f"mx_distal{i}": -l1 ** 2 / l2}))
        hand.append(row(**{f"Izz_distal{i}": 1, f"mx_distal{i}": -l2}))
        hand.append(row(**{f"my_distal{i}": 1}))
    hand.append(row(m_slider_x=1))
    hand.append(row(m_P=1, mx_distal1=1 / l2, mx_distal2=1 / l2, mx_distal3=1 / l2))
    H = np.array(hand)
    B = bp.B
    assert np.linalg.matrix_rank(H) == 11
    # each hand row is a combination of the QR's rows (and so the same 11-dim space)
    coef = np.linalg.lstsq(B.T, H.T, rcond=None)[0]
    assert np.abs(B.T @ coef - H.T).max() < 1e-10


# -- 3. noise-free recovery from a perturbed robot -------------------------------------
@pytest.fixture(scope="module", params=list(RECOVERY))
def recovery(request, tmp_path_factory):
    name = request.param
    robot = pd.load_robot(name)
    tmp = tmp_path_factory.mktemp(name.replace("/", "_"))
    pi_true = perturbed(robot, seed=11)
    true_robot = pd.load_robot(str(write_robot_folder(robot, pi_true, tmp / "perturbed",
                                                      name=f"{name}_perturbed")))
    assert np.abs(standard_parameters(true_robot) - pi_true).max() < 1e-15 * np.abs(pi_true).max()
    set_name = robot.actuation_name(RECOVERY[name])
    objective = "non-redundant" if RECOVERY[name] == "non_redundant" else "min-norm"
    samples = 60 if robot.dof > 3 else 80
    fraction, harmonics = MOTIONS[name]
    logs = []
    for seed in (1, 2):
        motion = fourier_motion(robot, seed, samples, harmonics=harmonics, fraction=fraction)
        res = pd.inverse_dynamics(true_robot, motion, objective, actuation=set_name)
        folder = tmp / f"log{seed}"
        write_inverse_dynamics(res, folder, plots=False, robot=true_robot)
        tau = add_friction(true_robot, res)
        write_csv(folder / "torques.csv", ["t", *res.actuated], np.column_stack([res.t, tau]))
        logs.append((folder, res, tau))
    bp = base_parameters(robot, set_name,
                         samples=max(30, len(standard_parameters(robot)) // robot.dof + 10))
    # the spatial robots' actuator offsets differ from gravity only by the legs' tilt: a
    # random motion may not reach the default bound (excite's motions do; the noisy
    # checks are on the planar robots)
    result = pd.identify(robot, logs[0][0], validate=logs[1][0], base=bp,
                         max_cond=1e5 if robot.dof < 3 else 1e7)
    return robot, true_robot, pi_true, bp, result, logs, tmp


def test_base_parameters_are_printable_and_reproduce_the_regressor(recovery):
    robot, _, _, bp, result, logs, _ = recovery
    text = bp.describe()
    assert f"{bp.rank} base parameters" in text and len(text.splitlines()) == bp.rank + 1
    assert bp.diagonal[bp.rank - 1] > 1e3 * bp.tol > 1e3 * bp.diagonal[bp.rank]
    reg = result.validation_log[1]                       # another motion than the base's
    theta = np.random.default_rng(0).standard_normal(reg.p)
    full = reg.W @ theta
    assert np.abs(full - bp.base_columns(reg.W) @ bp.values(theta)).max() <= 1e-9 * np.abs(full).max()


def test_noise_free_base_parameters_recovered(recovery):
    robot, _, pi_true, bp, result, logs, _ = recovery
    reg = result.regressor
    truth = bp.values(true_theta(robot, reg, pi_true))
    Wb = bp.base_columns(reg.W)
    err = relative_errors(result.beta, truth, Wb, reg.lhs(result.log.tau))
    assert err.max() < 1e-8, (bp.base_names[int(np.argmax(err))], err.max())
    # the nominal robot is far from it: the test can fail
    assert relative_errors(result.nominal, truth, Wb, reg.lhs(result.log.tau)).max() > 1e-2


def test_noise_free_prediction_on_another_trajectory(recovery):
    """The identified model's torques on the second trajectory equal the perturbed
    robot's inverse dynamics (plus friction) to 1e-8."""
    robot, _, _, _, result, logs, _ = recovery
    _, res, tau = logs[1]
    vlog, vreg, tau_v = result.validation_log
    pred = result.predict(vreg, tau_v)
    if len(result.actuated) == robot.dof:       # unique torques: compare with the truth
        assert np.abs(pred - tau).max() <= 1e-8 * np.abs(tau).max()
    # every set: the model's equations hold for the measured torques
    gap = vreg.lhs(tau_v) - bp_rhs(result, vreg)
    assert np.abs(gap).max() <= 1e-8 * np.abs(vreg.lhs(tau_v)).max()
    assert max(result.validation["relative_rms"].values()) < 1e-8


def bp_rhs(result, reg):
    return result.base.base_columns(reg.W) @ result.beta


def test_identified_robot_folder_reproduces_the_model(recovery, tmp_path):
    """Write the outputs; robot/ loads, checks, and its inverse dynamics (with the
    friction its robot.yaml holds) equals the identified model's prediction to 1e-8."""
    from parallel_dyn.identification.outputs import write_identification
    robot, _, _, _, result, logs, _ = recovery
    summary = write_identification(result, robot, tmp_path, plots=False)
    from parallel_dyn.identification.consistent import available
    if summary["robot_folder"] is None and available() is not None:
        pytest.skip(f"the corrected parameters need the consistent fallback: {available()}")
    assert summary["robot_folder"] == "robot", summary["robot_folder_note"]
    ident = pd.load_robot(str(tmp_path / "robot"))
    assert main(["check", str(tmp_path / "robot")]) == 0
    section, clipped = result.friction_section()
    assert not clipped and ident.friction is not None
    spec = __import__("yaml").safe_load((tmp_path / "robot" / "robot.yaml").read_text())
    assert spec["friction"] == section
    vlog, vreg, tau_v = result.validation_log
    if len(result.actuated) != robot.dof:
        objective, act = "min-norm", robot.actuation_name("redundant")
    else:
        objective, act = "non-redundant", None
    res = pd.inverse_dynamics(ident, vlog.motion, objective, actuation=act)
    pred = result.predict(vreg, tau_v)
    if len(result.actuated) == robot.dof:  # unique torques: the folder's are the model's
        assert np.abs(res.tau - pred).max() <= 1e-8 * np.abs(pred).max()
    # every set: the folder's torques satisfy the identified model's equations
    lhs = np.einsum("kda,ka->kd", vreg.N, res.tau)
    assert np.abs(lhs - bp_rhs(result, vreg)).max() <= 1e-8 * np.abs(lhs).max()
    # and without its friction they would not (the check can fail)
    bare = pd.inverse_dynamics(__import__("dataclasses").replace(ident, friction=None),
                               vlog.motion, objective, actuation=act)
    gap = np.einsum("kda,ka->kd", vreg.N, bare.tau) - bp_rhs(result, vreg)
    assert np.abs(gap).max() > 1e-4 * np.abs(lhs).max()
    rows = list(csv.DictReader(open(tmp_path / "parameters.csv")))
    assert len(rows) == result.base.rank and rows[0]["combination"]
    fr = list(csv.DictReader(open(tmp_path / "friction.csv")))
    a = result.actuated[0]
    row = next(r for r in fr if r["joint"] == a)
    if row["viscous"]:
        assert float(row["viscous"]) == pytest.approx(FRICTION[0], rel=1e-8)


# -- 4. noise: honest deviations ----------------------------------------------------------
def noisy_runs(path: str) -> None:
    """The Monte Carlo of :func:`test_noisy_estimates_within_three_sigma` on the arrays
    saved in ``path`` (.npz): writes the fraction of runs each base parameter is within
    3 deviations, the mean estimated noise and the worst |error| / std beside it."""
    d = np.load(path)
    Wb, N, tau0, truth, sigma = d["Wb"], d["N"], d["tau0"], d["truth"], float(d["sigma"])
    rng = np.random.default_rng(2024)
    inside = np.zeros(len(truth))
    runs, noise, worst = 100, 0.0, 0.0
    for _ in range(runs):
        tau = tau0 + sigma * rng.standard_normal(tau0.shape)
        est = wls(Wb, np.einsum("kda,ka->kd", N, tau), N)
        z = np.abs(est.beta - truth) / est.std
        inside += z <= 3
        worst = max(worst, float(z.max()))
        noise += est.sigma_tau / runs
    np.savez(path.replace(".npz", "_out.npz"), frac=inside / runs, noise=noise, worst=worst)


def test_noisy_estimates_within_three_sigma(recovery, tmp_path):
    """1% of the peak torque, seeded, 100 runs: every base parameter within 3 standard
    deviations of the truth in at least 95% of the runs (regressor computed once).

    The runs are in a child process with one BLAS thread: on this loaded 2-core
    machine the threaded QR of the 6ups' 360 x 130 regressor is 6 times slower."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    robot, _, pi_true, bp, result, logs, _ = recovery
    reg = result.regressor
    tau0 = result.log.tau
    sigma = 0.01 * np.abs(tau0).max()
    path = str(tmp_path / "mc.npz")
    np.savez(path, Wb=bp.base_columns(reg.W), N=reg.N, tau0=tau0, sigma=sigma,
             truth=bp.values(true_theta(robot, reg, pi_true)))
    tests = Path(__file__).resolve().parent
    code = (f"import sys; sys.path.insert(0, {str(tests)!r}); "
            f"from test_identification import noisy_runs; noisy_runs({path!r})")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    out = np.load(path.replace(".npz", "_out.npz"))
    frac, noise = out["frac"], out["noise"]
    assert frac.min() >= 0.95, (float(out["worst"]), dict(zip(bp.base_names, frac)))
    # and the deviations are not inflated: the noise estimate is the noise (a redundant
    # set's per-actuator noise is seen only through N: looser)
    assert np.allclose(noise, sigma, rtol=0.1 if robot.dof == len(reg.actuated) else 0.3), noise


def test_actuator_variances_with_alike_columns_of_N():
    """Residuals N_k e_k with known, unequal per-actuator variances and the columns of
    N_k alike (six legs nearly along one direction, their scale varying 100 times
    between samples, as on the Gough-Stewart platform): the whitened moment fit gives
    the variances to the sampling error of 2000 samples, as the torque residuals' own
    mean squares do (an independent estimate: N^-1 res)."""
    from parallel_dyn.identification.estimate import actuator_variances
    rng = np.random.default_rng(3)
    n, na = 2000, 6
    s2 = np.array([1.0, 4.0, 0.25, 2.0, 1.0, 0.5]) * 1e-4
    base = np.ones((6, 6)) + 0.05 * rng.standard_normal((6, 6))
    N = base[None] + 0.05 * rng.standard_normal((n, 6, 6))
    N *= 10 ** rng.uniform(-1, 1, (n, 1, 1))
    e = rng.standard_normal((n, na)) * np.sqrt(s2)
    res = np.einsum("kda,ka->kd", N, e)
    direct = np.mean(np.linalg.solve(N, res[..., None])[..., 0] ** 2, axis=0)
    est = actuator_variances(res, N)
    assert np.allclose(est, direct, rtol=1e-6), (est / s2, direct / s2)
    assert np.allclose(est, s2, rtol=0.1), est / s2


# -- 5. logs: the filtered path and bad logs -----------------------------------------------
@pytest.fixture(scope="module")
def fivebar_log(tmp_path_factory):
    """A positions-only log of the 5-bar at 500 Hz (t, A1_q, A2_q, tau_A1, tau_A2)."""
    robot = pd.load_robot("5bar")
    tmp = tmp_path_factory.mktemp("fivebar")
    motion = fourier_motion(robot, 5, 1000, f=0.5)
    res = pd.inverse_dynamics(robot, motion, "non-redundant")
    iq = [robot.model.joints[robot.joint_id(j)].idx_q for j in res.actuated]
    header = ["t"] + [f"{j}_q" for j in res.actuated] + [f"tau_{j}" for j in res.actuated]
    table = np.column_stack([res.t, motion.q[:, iq], res.tau])
    write_csv(tmp / "log.csv", header, table)
    return robot, tmp, header, table, res


def test_filtered_log_identifies_the_robot(fivebar_log):
    """Positions only: filtering (10 Hz) and differentiation give the robot's own
    torques back to 1e-4 of their peak."""
    robot, tmp, _, _, res = fivebar_log
    result = pd.identify(robot, tmp / "log.csv", validate=tmp / "log.csv")
    assert result.log.settings["derivatives"] == "filtered"
    assert result.log.settings["decimate"] == 25
    assert max(result.validation["relative_rms"].values()) < 1e-4


def write_log(path, header, table):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(table.tolist())


def bad_logs(header, table, robot):
    t = table[:, 0]
    yield "missing", [h for h in header if h != "A2_q"], np.delete(table, 2, axis=1), "missing position"
    yield "unknown", header + ["foo"], np.column_stack([table, t]), "unknown column"
    back = table.copy()
    back[10, 0] = back[8, 0]
    yield "non-monotonic", header, back, "not strictly increasing"
    uneven = table.copy()
    uneven[:, 0] = t ** 1.2
    yield "uneven", header, uneven, "uneven time steps"
    yield "short", header, table[:30], "too short"
    nan = table.astype(object)
    nan[5, 1] = "nan"
    yield "nan", header, nan, "must be finite"
    out = table.copy()
    out[300:400, 1] += 2.5
    yield "workspace", header, out, "leaves the workspace"
    still = table.copy()
    still[:, 1] = still[0, 1]
    yield "still", header, still, "does not excite"


def test_bad_logs_one_message_exit_2(fivebar_log, tmp_path, capsys):
    robot, tmp, header, table, _ = fivebar_log
    for label, h, tab, words in bad_logs(header, table, robot):
        path = tmp_path / f"{label}.csv"
        write_log(path, h, np.asarray(tab))
        out = tmp_path / f"out_{label}"
        code = main(["identify", "5bar", "--data", str(path), "-o", str(out), "--no-plots"])
        err = capsys.readouterr().err.strip()
        assert code == 2, (label, err)
        assert words in err and "Traceback" not in err, (label, err)
        assert not out.exists(), label
        if label == "still":   # the API names what the log cannot see
            with pytest.raises(IdentificationError) as info:
                pd.identify(robot, path)
            assert "fv_A1" in info.value.parameters and "fv_A2" not in info.value.parameters


# -- 6. the commands end to end ------------------------------------------------------------
def test_excite_then_inverse_dynamics_then_identify(tmp_path, capsys):
    """excite writes a trajectory inverse-dynamics accepts; identify on its output folder
    (no conversion) writes every file; the identified robot folder is a robot."""
    import json
    exc = tmp_path / "excite"
    assert main(["excite", "5bar", "-o", str(exc), "--evaluations", "4", "--starts", "2", "--periods", "1",
                 "--rate", "100"]) == 0
    summary = json.loads((exc / "summary.json").read_text())
    assert summary["condition_number"] <= summary["condition_number_start"]
    # the motion keeps within the reach it was bounded by (0.7 of it) from home
    q0, reach = cached_joint_reach(pd.load_robot("5bar"), tuple(summary["joints"]))
    rows = np.loadtxt(exc / "excitation.csv", delimiter=",", skiprows=1)
    dq = rows[:, 1::3] - np.array(summary["q0"])
    assert np.all(np.abs(dq) <= 0.7 * np.minimum(reach.minus, reach.plus) + 1e-12)
    idd = tmp_path / "id"
    assert main(["inverse-dynamics", "5bar", "--trajectory", str(exc / "trajectory.csv"),
                 "--distribution", "non-redundant", "-o", str(idd), "--no-plots"]) == 0
    sim = tmp_path / "sim"     # our simulator replays the torques: a simulated log
    assert main(["simulate", "5bar", "--torques", str(idd / "torques.csv"), "--trajectory",
                 str(exc / "trajectory.csv"), "-o", str(sim)]) == 0
    out = tmp_path / "ident"
    assert main(["identify", "5bar", "--data", str(idd), "--validate", str(sim), "-o",
                 str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["log_processing"]["kinematics"].startswith("the log's")
    # the simulate folder: positions and rates, accelerations by filtering at 100 Hz
    assert max(doc["validation"]["relative_rms"].values()) < 1e-2
    for f in ("parameters.csv", "friction.csv", "summary.json", "torques_fit.png",
              "torques_validation.png", "robot/robot.urdf", "robot/robot.yaml"):
        assert (out / f).is_file(), f
    assert main(["check", str(out / "robot")]) == 0


def test_blocked_least_squares_is_lapacks():
    """estimate.tall_lstsq (blocked QR, one-thread LAPACK sizes) against NumPy's lstsq:
    a ragged row count, a wide and a rank-deficient matrix."""
    from parallel_dyn.identification.estimate import tall_lstsq, tall_r
    rng = np.random.default_rng(3)
    for rows, cols in ((5003, 31), (2000, 70), (7, 3)):
        A = rng.standard_normal((rows, cols)) * np.logspace(0, 3, cols)
        y = rng.standard_normal(rows)
        x, R, res = tall_lstsq(A, y)
        ref, rres, _, _ = np.linalg.lstsq(A, y, rcond=None)
        assert np.abs(x - ref).max() <= 1e-10 * np.abs(ref).max()
        assert res == pytest.approx(np.sqrt(rres[0]), rel=1e-10)
        assert np.abs(np.abs(R) - np.abs(np.linalg.qr(A, mode="r"))).max() <= 1e-10 * np.abs(R).max()
    A[:, 1] = A[:, 0]                                  # rank-deficient: the minimum norm
    x, _, _ = tall_lstsq(A, y)
    assert np.abs(x - np.linalg.lstsq(A, y, rcond=None)[0]).max() <= 1e-8 * np.abs(x).max()
    assert tall_r(np.zeros((600, 4))).shape == (4, 4)
