"""Rigid transforms as 4x4 matrices; quaternions wxyz (MuJoCo order) unless a name says xyzw."""

from __future__ import annotations

import mujoco
import numpy as np

# MuJoCo's own conversions: these run inside every simulation step of a trial, where scipy's
# Rotation (with its input validation) cost as much as the physics step itself.


def quat_wxyz_to_matrix(q) -> np.ndarray:
    """3x3 rotation of a wxyz quaternion (normalised first)."""
    q = np.asarray(q, dtype=np.float64)
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, q / np.linalg.norm(q))
    return out.reshape(3, 3)


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """wxyz quaternion of a rotation matrix, with w >= 0."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q if q[0] >= 0 else -q


def pose_to_matrix(pos, quat_wxyz) -> np.ndarray:
    """4x4 transform from a position and a wxyz quaternion."""
    T = np.eye(4)
    T[:3, :3] = quat_wxyz_to_matrix(quat_wxyz)
    T[:3, 3] = pos
    return T


def matrix_to_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, wxyz quaternion) of a 4x4 transform."""
    return T[:3, 3].copy(), matrix_to_quat_wxyz(T[:3, :3])


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) mapped by a 4x4 transform."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return points @ T[:3, :3].T + T[:3, 3]


def look_frame(approach: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """3x3 rotation whose +z is `approach` and whose +x is `x_hint` made orthogonal to it."""
    z = np.asarray(approach, float)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_hint, float) - z * (np.asarray(x_hint, float) @ z)
    n = np.linalg.norm(x)
    if n < 1e-9:  # hint parallel to the approach: any perpendicular will do
        x = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 1.0, 0])
        n = np.linalg.norm(x)
    x = x / n
    return np.column_stack([x, np.cross(z, x), z])
