"""Rigid transforms for drawing: 4x4 homogeneous matrices and axis-aligning rotations."""
from __future__ import annotations

import numpy as np


def translation(p: np.ndarray) -> np.ndarray:
    """The 4x4 transform that translates by p [m], shape (3,)."""
    T = np.eye(4)
    T[:3, 3] = p
    return T


def rigid(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The 4x4 transform of rotation R, shape (3, 3), and translation p [m], shape (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def rotation_z_to(d: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z axis (coal cylinders' axis) is the unit vector along d."""
    z = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def rotation_y_to(d: np.ndarray) -> np.ndarray:
    """A rotation whose y axis (three.js cylinders' axis) is the unit vector d, continuous in d."""
    y = d / np.linalg.norm(d)
    a = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(y, a)
    x /= np.linalg.norm(x)
    return np.column_stack([x, y, np.cross(x, y)])
