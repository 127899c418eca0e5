"""Every closure type: residual, Jacobian and drift against finite differences."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from parallel_dyn.model.closures import CLOSURE_ROWS, LoopClosure

RNG = np.random.default_rng(7)


def spatial_model_with_closed_frames():
    """A 6-joint spatial arm with frames 'fa' (world) and 'fb' (body 6) coinciding at q0.

    The 6 joints between them give every closure type its full row rank.
    """
    model = pin.buildSampleModelManipulator()
    data = model.createData()
    q0 = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    pin.forwardKinematics(model, data, q0)
    Ma = pin.SE3(pin.exp3(RNG.normal(size=3)), RNG.normal(size=3) * 0.1)
    fa = model.addFrame(pin.Frame("fa", 0, 0, Ma, pin.FrameType.OP_FRAME))
    oMa = Ma
    Mb = data.oMi[6].inverse() * oMa  # frame on body 6 at the same pose at q0
    fb = model.addFrame(pin.Frame("fb", 6, 0, Mb, pin.FrameType.OP_FRAME))
    return model, model.createData(), q0, fa, fb


def evaluate(model, data, closure, q, v=None):
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    r, K = closure.residual(data), closure.jacobian(model, data)
    g = None
    if v is not None:
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        g = closure.drift(model, data)
    return r, K, g


@pytest.mark.parametrize("kind", sorted(CLOSURE_ROWS))
def test_closure_derivatives(kind):
    model, data, q0, fa, fb = spatial_model_with_closed_frames()
    c = LoopClosure("L", kind, "fa", "fb", fa, fb, 0, 6, np.array([0.3, -0.2, 0.9]))
    r0, K, _ = evaluate(model, data, c, q0)
    assert r0.shape == (CLOSURE_ROWS[kind],) and K.shape == (c.rows, model.nv)
    assert np.abs(r0).max() < 1e-12  # the frames coincide at q0
    # full row rank on the manifold
    assert np.linalg.matrix_rank(K, tol=1e-9) == c.rows
    h = 1e-6
    for _ in range(3):
        dq = RNG.normal(size=model.nv)
        rp, _, _ = evaluate(model, data, c, pin.integrate(model, q0, h * dq))
        rm, _, _ = evaluate(model, data, c, pin.integrate(model, q0, -h * dq))
        fd = (rp - rm) / (2 * h)
        assert np.abs(fd - K @ dq).max() < 1e-8 * max(1.0, np.abs(K @ dq).max())
    # drift: gamma = d/dt (K(q(t))) v along q(t) = q0 + t v
    v = RNG.normal(size=model.nv)
    _, _, g = evaluate(model, data, c, q0, v)
    _, Kp, _ = evaluate(model, data, c, pin.integrate(model, q0, h * v))
    _, Km, _ = evaluate(model, data, c, pin.integrate(model, q0, -h * v))
    fd = (Kp - Km) @ v / (2 * h)
    assert np.abs(fd - g).max() < 1e-6 * max(1.0, np.abs(g).max())


@pytest.mark.parametrize("kind", sorted(CLOSURE_ROWS))
def test_wrench_map_is_the_dual_of_the_jacobian(kind):
    """The generalized force K^T lam equals the loop wrenches W lam applied on the two bodies."""
    model, data, q0, fa, fb = spatial_model_with_closed_frames()
    c = LoopClosure("L", kind, "fa", "fb", fa, fb, 0, 6, np.array([0.0, 0.0, 1.0]))
    _, K, _ = evaluate(model, data, c, q0)
    lam = RNG.normal(size=c.rows)
    w = c.wrench_map(data) @ lam  # (force, torque about frame A's origin), world axes
    force = pin.Force(w[:3], w[3:])
    Ja = pin.getFrameJacobian(model, data, fa, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    Jb = pin.getFrameJacobian(model, data, fb, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    gen = Ja.T @ force.vector - Jb.T @ force.vector  # frames coincide: same point and axes
    assert np.allclose(gen, K.T @ lam, atol=1e-10)


def test_task_error_derivative_is_the_task_jacobian_for_any_orientation():
    """Rotation coordinates: d(error)/dq at the target equals J_task (angular velocity rows),
    for a general 3-D orientation, so Newton on the error is quadratic."""
    from parallel_dyn.model.frames import FrameSampler
    from parallel_dyn.model.tasks import TaskMap
    model, data, q0, fa, fb_id = spatial_model_with_closed_frames()
    task = TaskMap("fb", fb_id, ["x", "y", "z", "rx", "ry", "rz"])
    sampler = FrameSampler([fb_id], rotations=True, angular_velocity=False)

    def batch(q):
        return sampler.sample_positions(model, data, np.atleast_2d(q))

    target = task.value_batch(batch(q0))  # the pose at q0, whatever its orientation
    assert np.linalg.norm(target[0, 3:]) > 0.5  # a genuinely 3-D rotation
    assert np.abs(task.error_batch(batch(q0), target)).max() < 1e-12
    J = task.jacobian_batch(batch(q0))[0]
    h = 1e-6
    for _ in range(3):
        dq = RNG.normal(size=model.nv)
        ep = task.error_batch(batch(pin.integrate(model, q0, h * dq)), target)[0]
        em = task.error_batch(batch(pin.integrate(model, q0, -h * dq)), target)[0]
        assert np.abs((ep - em) / (2 * h) - J @ dq).max() < 1e-7 * max(1.0, np.abs(J @ dq).max())
