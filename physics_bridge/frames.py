"""Rotation conventions in one place: quaternions are (w, x, y, z) across the interface.

PyBullet speaks (x, y, z, w); these helpers convert at the adapter's edge, and turn
quaternions and URDF roll-pitch-yaw angles into rotation matrices.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quat_to_matrix", "xyzw", "wxyz", "rpy_matrix", "matrix_rpy"]


def quat_to_matrix(quat) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z), normalised first."""
    # plain floats: arithmetic on numpy scalars costs several times more, on every env step
    w, x, y, z = np.asarray(quat, dtype=float).tolist()
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    # one flat list: numpy builds it in half the time of a nested one
    return np.array([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]).reshape(3, 3)


def xyzw(wxyz_quat) -> list[float]:
    """(w, x, y, z) -> [x, y, z, w], PyBullet's order."""
    w, x, y, z = wxyz_quat
    return [float(x), float(y), float(z), float(w)]


def wxyz(xyzw_quat) -> np.ndarray:
    """PyBullet's [x, y, z, w] -> (w, x, y, z)."""
    x, y, z, w = xyzw_quat
    return np.array([w, x, y, z], dtype=float)


def rpy_matrix(rpy) -> np.ndarray:
    """Rotation matrix of URDF roll-pitch-yaw angles (fixed axes x, y, z) [rad]."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_rpy(rot) -> np.ndarray:
    """URDF roll-pitch-yaw [rad] of a rotation matrix, the inverse of `rpy_matrix`.

    Yaw is read first and removed; roll and pitch then come from Rz(yaw)^T R, whose entries
    stay O(1) near pitch = ±90°, so the angles reproduce the matrix to ~1e-16 everywhere (the
    textbook atan2 formulas lose digits as cos(pitch) goes to 0)."""
    r = np.asarray(rot, dtype=float)
    yaw = math.atan2(r[1, 0], r[0, 0]) if math.hypot(r[1, 0], r[0, 0]) > 1e-300 else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    rest = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ r  # Ry(pitch) Rx(roll)
    return np.array([math.atan2(-rest[1, 2], rest[1, 1]), math.atan2(-rest[2, 0], rest[0, 0]),
                     yaw])
