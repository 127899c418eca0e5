"""Roll-pitch-yaw task coordinates (parallel_dyn.model.rotation_coordinates): the
vectorised closed forms equal Pinocchio's ``pin.rpy`` functions, and the Jacobian and
its time derivative equal central finite differences."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from parallel_dyn.errors import TaskSingularityError
from parallel_dyn.model.rotation_coordinates import (inverse_rpy_jacobian, rpy_from_matrix,
                                                     rpy_jacobian, rpy_jacobian_derivative,
                                                     wrap_angle)

WORLD = pin.ReferenceFrame.WORLD


def _samples(n=20, seed=0):
    rng = np.random.default_rng(seed)
    rpy = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n)])
    return rpy, rng.normal(size=(n, 3))


def test_closed_forms_equal_pinocchio():
    rpy, rd = _samples()
    R = np.array([pin.rpy.rpyToMatrix(r) for r in rpy])
    np.testing.assert_allclose(rpy_from_matrix(R), rpy, atol=1e-12)
    np.testing.assert_allclose(rpy_from_matrix(R), [pin.rpy.matrixToRpy(r) for r in R], atol=1e-12)
    np.testing.assert_allclose(rpy_jacobian(rpy), [pin.rpy.computeRpyJacobian(r, WORLD) for r in rpy],
                               atol=1e-14)
    np.testing.assert_allclose(inverse_rpy_jacobian(rpy),
                               [pin.rpy.computeRpyJacobianInverse(r, WORLD) for r in rpy], atol=1e-10)
    np.testing.assert_allclose(rpy_jacobian_derivative(rpy, rd),
                               [pin.rpy.computeRpyJacobianTimeDerivative(r, d, WORLD)
                                for r, d in zip(rpy, rd)], atol=1e-14)


def test_jacobian_and_derivative_against_finite_differences():
    rpy, rd = _samples(seed=1)
    h = 1e-6
    R = lambda x: np.array([pin.rpy.rpyToMatrix(r) for r in x])  # noqa: E731
    Rd = (R(rpy + h * rd) - R(rpy - h * rd)) / (2 * h)
    W = np.einsum("nij,nkj->nik", Rd, R(rpy))  # omega^ = Rdot R^T (world axes)
    omega = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", rpy_jacobian(rpy), rd), omega, atol=1e-8)
    Ed = (rpy_jacobian(rpy + h * rd) - rpy_jacobian(rpy - h * rd)) / (2 * h)
    np.testing.assert_allclose(rpy_jacobian_derivative(rpy, rd), Ed, atol=1e-8)


def test_gimbal_lock_is_a_clear_error():
    rpy = np.array([[0.1, 0.2, 0.3], [0.0, np.pi / 2 - 1e-8, 0.0]])
    with pytest.raises(TaskSingularityError, match="frame 'foot'.*gimbal lock.*end_effector.reference"):
        inverse_rpy_jacobian(rpy, frame="foot")
    np.testing.assert_allclose(wrap_angle(np.array([np.pi + 0.1, -np.pi - 0.1])), [-np.pi + 0.1, np.pi - 0.1])
