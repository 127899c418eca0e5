"""The batched workspace map (issue 10) against independent computations.

- The point-by-point continuation it replaces, written here with the
  per-configuration Pinocchio path (computeJointJacobians, updateFramePlacements,
  the closures' and task map's one-configuration residuals and Jacobians, and the
  one-point :func:`~parallel_dyn.kinematics.singularity.measures`): same reachable
  cells, same measures to 1e-12 of each map's scale (the batched map solves with LU
  where the reference uses least squares: the rounding of a linear solve).
- Physics: at grid points of the 3-RRR, the configuration of the paper's closed form
  (no Newton, no Pinocchio Jacobian); there the type I / type II measures equal the
  inverse condition numbers of finite-difference loop and task Jacobians, and the
  conditioning index that of the finite-difference Jacobian of the closed form's
  actuated angles with respect to the task point.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import require_thirdparty, thirdparty_robot
from parallel_dyn.importers import load_robot
from parallel_dyn.kinematics.singularity import measures
from parallel_dyn.kinematics.workspace import integrate_batch, is_euclidean, workspace_map
from parallel_dyn.model import analytic


def _reference_map(robot, wmap, *, tol=1e-10, max_iter=30):
    """The continuation of kinematics.workspace, one grid point at a time (a FIFO queue)."""
    from collections import deque
    model, data = robot.model, robot.data
    coords = list(robot.task.coordinates)
    ia, ib = coords.index(wmap.axes[0]), coords.index(wmap.axes[1])
    mode = robot.working_mode()
    if mode.task is not None:
        base = np.array(mode.task, float)
    else:
        pin.framesForwardKinematics(model, data, mode.q_guess)
        base = robot.task.value(data)
    for c, val in wmap.fixed.items():
        base[coords.index(c)] = val
    periodic = np.asarray(getattr(robot.task, "_periodic", np.zeros(len(coords), bool)))
    sets = list(wmap.type_II)

    def newton(q, x):
        for it in range(max_iter + 1):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            e = robot.task.value(data) - x
            e[periodic] = np.arctan2(np.sin(e[periodic]), np.cos(e[periodic]))
            r = np.concatenate([robot.loops.residual(data), e])
            J = np.vstack([robot.loops.jacobian(model, data), robot.task.jacobian(model, data)])
            res = np.linalg.norm(r)
            if res < tol or it == max_iter:
                return q, res, J
            try:  # as kinematics.solvers._newton: LU when square, else least squares
                if J.shape[0] != J.shape[1]:
                    raise np.linalg.LinAlgError
                dq = -np.linalg.solve(J, r)
            except np.linalg.LinAlgError:
                dq = -np.linalg.lstsq(J, r, rcond=None)[0]
            if np.linalg.norm(dq) > 0.5:
                dq *= 0.5 / np.linalg.norm(dq)
            q = pin.integrate(model, q, dq)

    u, v = wmap.u, wmap.v
    shape = (len(v), len(u))
    out = {"reachable": np.zeros(shape, bool), "type_I": np.full(shape, np.nan)}
    for key in ("type_II", "det_II", "conditioning"):
        out[key] = {s: np.full(shape, np.nan) for s in sets}
    start = (int(np.argmin(np.abs(v - base[ib]))), int(np.argmin(np.abs(u - base[ia]))))
    queue, seen, sign0 = deque([(start, mode.q_guess)]), {start}, None
    while queue:
        (i, j), guess = queue.popleft()
        x = base.copy()
        x[ia], x[ib] = u[j], v[i]
        q, res, A = newton(np.array(guess, float), x)
        if not res < tol:
            continue
        sign = np.sign(np.linalg.det(A)) if A.shape[0] == A.shape[1] else 1.0
        sign0 = sign if sign0 is None else sign0
        if sign != sign0:
            continue
        out["reachable"][i, j] = True
        mm = measures(robot, q, sets)
        out["type_I"][i, j] = mm.type_I
        for s in sets:
            out["type_II"][s][i, j] = mm.type_II[s]
            out["det_II"][s][i, j] = mm.det_II[s]
            out["conditioning"][s][i, j] = mm.conditioning[s]
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nb = (i + di, j + dj)
            if 0 <= nb[0] < shape[0] and 0 <= nb[1] < shape[1] and nb not in seen:
                seen.add(nb)
                queue.append((nb, q))
    return out


def _assert_same(a, b, what):
    """Equal NaN pattern; finite values within 1e-12 of the array's scale (and 1e-9 each)."""
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=what)
    ok = np.isfinite(b)
    if ok.any():
        scale = max(np.abs(b[ok]).max(), 1e-300)
        np.testing.assert_allclose(a[ok], b[ok], rtol=1e-9, atol=1e-12 * scale, err_msg=what)
        assert np.abs(a[ok] - b[ok]).max() <= 1e-12 * scale, what


@pytest.mark.parametrize("name,options", [
    ("3rrr", dict(resolution=31)),
    ("5bar", dict(resolution=15)),
    ("3rrr_platform", dict(resolution=11, fixed={"rz": 0.1}, u_range=(-0.1, 0.1),
                           v_range=(-0.1, 0.1))),
    ("delta", dict(resolution=5, u_range=(-0.1, 0.1), v_range=(-0.1, 0.1))),  # free flyer
])
@pytest.mark.parametrize("numpy_newton", [False, True], ids=["kernels", "numpy-newton"])
def test_map_equals_the_point_by_point_continuation(name, options, numpy_newton, monkeypatch):
    """On the kernels in use, and with the point solves forced onto the NumPy Newton
    (the path of robots the compiled Newton does not know)."""
    from parallel_dyn import kernels
    if numpy_newton:
        monkeypatch.setattr(kernels, "newton_points", kernels.python.newton_points)
    robot = load_robot(name)
    wmap = workspace_map(robot, **options)
    ref = _reference_map(robot, wmap)
    assert wmap.reachable.sum() > 10
    np.testing.assert_array_equal(wmap.reachable, ref["reachable"])
    _assert_same(wmap.type_I, ref["type_I"], "type_I")
    for s in wmap.type_II:
        for key in ("type_II", "det_II", "conditioning"):
            _assert_same(getattr(wmap, key)[s], ref[key][s], f"{key}[{s}]")


def test_map_stops_where_newton_fails_as_before():
    """A range straddling the workspace boundary: some points fail, the fill goes round."""
    robot = load_robot("3rrr")
    wmap = workspace_map(robot, resolution=17, u_range=(0.0, 0.5), v_range=(-0.2, 0.3))
    ref = _reference_map(robot, wmap)
    assert 0 < wmap.reachable.sum() < wmap.reachable.size
    np.testing.assert_array_equal(wmap.reachable, ref["reachable"])
    _assert_same(wmap.type_I, ref["type_I"], "type_I")


def test_progress_reaches_every_point_tried():
    robot = load_robot("3rrr")
    seen = []
    wmap = workspace_map(robot, resolution=9, progress=seen.append)
    assert seen == sorted(seen) and seen[-1] + 1 >= wmap.reachable.sum()


def _inv_cond(M):
    s = np.linalg.svd(M, compute_uv=False)
    return s[-1] / s[0]


def test_measures_match_finite_differences_of_the_closed_form():
    robot = load_robot("3rrr")
    model, data = robot.model, robot.data
    wmap = workspace_map(robot, resolution=21)
    rows, cols = np.nonzero(wmap.reachable)
    pick = np.linspace(0, len(rows) - 1, 7).astype(int)
    h = 1e-6
    m = robot.loops.rows

    def residuals(q):
        pin.framesForwardKinematics(model, data, q)
        return np.concatenate([robot.loops.residual(data), robot.task.value(data)])

    for k in pick:
        i, j = rows[k], cols[k]
        x = np.array([wmap.u[j], wmap.v[i]])
        q = analytic.inverse_kinematics(robot, x[None])[0]
        assert np.all(np.isfinite(q))
        # [K; J_task] by central differences of the loop residual and task coordinates
        A = np.column_stack([(residuals(q + h * e) - residuals(q - h * e)) / (2 * h)
                             for e in np.eye(model.nv)])
        assert wmap.type_I[i, j] == pytest.approx(_inv_cond(A), rel=1e-6)
        for s in wmap.type_II:
            joints = robot.actuation(s)
            S = robot.selection(joints)
            assert wmap.type_II[s][i, j] == pytest.approx(_inv_cond(np.vstack([A[:m], S])),
                                                          rel=1e-6)
            # the actuated angles' derivatives with respect to the task point, closed form
            iq = [model.joints[robot.joint_id(n)].idx_q for n in joints]
            Jq = np.column_stack([
                (analytic.inverse_kinematics(robot, (x + h * e)[None])[0, iq] -
                 analytic.inverse_kinematics(robot, (x - h * e)[None])[0, iq]) / (2 * h)
                for e in np.eye(2)])
            assert wmap.conditioning[s][i, j] == pytest.approx(_inv_cond(Jq), rel=1e-6)


@pytest.mark.parametrize("name", ["3rrr", "delta"])
def test_integrate_batch_is_pin_integrate(name):
    robot = load_robot(name)
    model = robot.model
    rng = np.random.default_rng(3)
    Q = np.array([pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
                  for _ in range(4)]) if name == "3rrr" else np.array(
        [pin.integrate(model, robot.working_mode().q_guess, 0.1 * rng.standard_normal(model.nv))
         for _ in range(4)])
    V = rng.standard_normal((4, model.nv))
    assert is_euclidean(model) == (name == "3rrr")
    want = np.array([pin.integrate(model, q, dq) for q, dq in zip(Q, V)])
    np.testing.assert_array_equal(integrate_batch(model, Q, V), want)


def test_next_layer_is_the_queue_order_of_the_point_by_point_fill():
    from parallel_dyn.kinematics.workspace import _next_layer
    rng = np.random.default_rng(7)
    for _ in range(20):
        shape = (9, 7)
        seen = rng.random(shape) < 0.3
        cells = np.argwhere(rng.random(shape) < 0.4)
        rng.shuffle(cells)
        seen[cells[:, 0], cells[:, 1]] = True
        ok = rng.random(len(cells)) < 0.7
        want, want_parent, ref_seen = [], [], seen.copy()
        for k in np.nonzero(ok)[0]:
            i, j = cells[k]
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a, b = i + di, j + dj
                if 0 <= a < shape[0] and 0 <= b < shape[1] and not ref_seen[a, b]:
                    ref_seen[a, b] = True
                    want.append((a, b))
                    want_parent.append(k)
        got, parent = _next_layer(cells, ok, seen)
        np.testing.assert_array_equal(got, np.array(want, dtype=int).reshape(-1, 2))
        np.testing.assert_array_equal(parent, want_parent)
        np.testing.assert_array_equal(seen, ref_seen)


@pytest.mark.parametrize("name", ["3rrr", "5bar", "delta", "linear_delta", "3rrr_platform",
                                  "3prr", "6ups", thirdparty_robot("gepetto/5bar_linkage_iso6d"),
                                  thirdparty_robot("gepetto/talos_like")])
def test_compiled_point_newton_equals_the_python_one(name):
    """kernels.newton_points (C++) against workspace.newton_batch on the Python kernels:
    the same points and starts, far enough for several steps, some out of reach. The
    Gepetto imports' subspace closures run on the C++ too (closures.cpp)."""
    from parallel_dyn import kernels
    from parallel_dyn.kinematics.workspace import newton_batch
    compiled = kernels.compiled_or_none()
    if compiled is None:
        pytest.skip("the compiled kernels are not built")
    robot = load_robot(name)
    mode = robot.working_mode()
    pin.framesForwardKinematics(robot.model, robot.data, mode.q_guess)
    x0 = np.array(mode.task if mode.task is not None else robot.task.value(robot.data), float)
    rng = np.random.default_rng(11)
    X = x0 + rng.uniform(-0.05, 0.05, (40, len(x0)))
    X[:3] += 5.0  # out of reach: Newton runs to max_iter
    Q0 = np.tile(mode.q_guess, (len(X), 1))
    fast = compiled.newton_points(robot.model, robot.loops, robot.task, Q0, X, tol=1e-10,
                                  max_iter=30)
    assert fast is not None
    previous = kernels.use("python")
    try:
        Q, res, A = newton_batch(robot, Q0, X, tol=1e-10, max_iter=30)
    finally:
        kernels.use(previous)
    ok = res < 1e-10
    assert ok.sum() >= 30 and not ok[:3].any()
    np.testing.assert_array_equal(fast[1] < 1e-10, ok)
    np.testing.assert_allclose(fast[0][ok], Q[ok], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast[2][ok], A[ok], rtol=1e-12, atol=1e-12 * np.abs(A).max())
    assert np.all(fast[3][~ok] == 30)


def test_compiled_point_newton_declines_what_it_does_not_know():
    """Cassie's two-foot task (a multi-frame task): None, the caller's NumPy Newton."""
    from parallel_dyn import kernels
    compiled = kernels.compiled_or_none()
    if compiled is None:
        pytest.skip("the compiled kernels are not built")
    require_thirdparty("cassie")
    robot = load_robot("cassie")
    Q0 = robot.working_mode().q_guess[None]
    X = np.zeros((1, robot.task.size))
    assert compiled.newton_points(robot.model, robot.loops, robot.task, Q0, X, tol=1e-10,
                                  max_iter=30) is None
    assert kernels.python.newton_points(robot.model, robot.loops, robot.task, Q0, X,
                                        tol=1e-10, max_iter=30) is None


def test_gimbal_lock_raises_on_both_paths():
    """A pitch target of pi/2 for the 6-UPS, from a configuration pitched by 80 degrees:
    the compiled Newton hands the points back (None) and the NumPy one raises
    TaskSingularityError, as the point-by-point solver did."""
    from parallel_dyn import kernels
    from parallel_dyn.errors import TaskSingularityError
    from parallel_dyn.kinematics.workspace import newton_batch
    robot = load_robot("6ups")
    mode = robot.working_mode()
    q = np.array(mode.q_guess, float)
    for pitch in np.linspace(0, np.radians(80), 17)[1:]:  # continuation to 80 degrees
        x = np.array(mode.task, float)
        x[4] = pitch
        Q, res, _ = newton_batch(robot, q[None], x[None], tol=1e-10, max_iter=30)
        assert res[0] < 1e-10
        q = Q[0]
    x[4] = np.pi / 2
    compiled = kernels.compiled_or_none()
    if compiled is not None:
        assert compiled.newton_points(robot.model, robot.loops, robot.task, q[None], x[None],
                                      tol=1e-10, max_iter=30) is None
    with pytest.raises(TaskSingularityError):
        newton_batch(robot, q[None], x[None], tol=1e-10, max_iter=30)
