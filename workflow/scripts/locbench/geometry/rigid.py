"""Rigid-body conventions shared by every stage.

Poses are world-to-camera, ``x_cam = R x_world + t``, stored as ``(qw, qx, qy, qz, tx, ty, tz)``
(kapture and COLMAP text order). The camera centre is ``c = -R^T t``.
"""
from __future__ import annotations

import numpy as np

UNIT_QUATERNION_TOLERANCE = 1e-3


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z); also accepts an (N, 4) array."""
    q = np.asarray(q, dtype=np.float64)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R[0] if single else R


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (or an (N, 3, 3) stack).

    Uses the symmetric 4x4 eigen-formulation (Bar-Itzhack), which is stable for every angle and
    also returns the nearest rotation's quaternion when R is slightly non-orthogonal.
    """
    R = np.asarray(R, dtype=np.float64)
    single = R.ndim == 2
    R = R.reshape(-1, 3, 3)
    out = np.empty((len(R), 4))
    for i, m in enumerate(R):
        K = np.array(
            [
                [m[0, 0] - m[1, 1] - m[2, 2], m[1, 0] + m[0, 1], m[2, 0] + m[0, 2], m[2, 1] - m[1, 2]],
                [m[1, 0] + m[0, 1], m[1, 1] - m[0, 0] - m[2, 2], m[2, 1] + m[1, 2], m[0, 2] - m[2, 0]],
                [m[2, 0] + m[0, 2], m[2, 1] + m[1, 2], m[2, 2] - m[0, 0] - m[1, 1], m[1, 0] - m[0, 1]],
                [m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], m[0, 0] + m[1, 1] + m[2, 2]],
            ]
        ) / 3.0
        values, vectors = np.linalg.eigh(K)
        x, y, z, w = vectors[:, np.argmax(values)]
        q = np.array([w, x, y, z])
        out[i] = q if w >= 0 else -q
    return out[0] if single else out


def camera_center(qvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """Camera centre ``-R^T t`` of a world-to-camera pose."""
    return -quaternion_to_rotation(qvec).T @ np.asarray(tvec, dtype=np.float64)


def pose_from_center(R: np.ndarray, center: np.ndarray) -> np.ndarray:
    """World-to-camera translation ``t = -R c`` for rotation R and centre c."""
    return -np.asarray(R) @ np.asarray(center, dtype=np.float64)


def compose(q_a, t_a, q_b, t_b):
    """Pose of ``a o b`` (apply b, then a): returns (q, t)."""
    R_a, R_b = quaternion_to_rotation(q_a), quaternion_to_rotation(q_b)
    R = R_a @ R_b
    t = R_a @ np.asarray(t_b, dtype=np.float64) + np.asarray(t_a, dtype=np.float64)
    return rotation_to_quaternion(R), t


def look_at(center, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """World-to-camera rotation of a camera at ``center`` looking at ``target``.

    Camera axes follow COLMAP/kapture: x right, y down, z forward. ``up`` is the world's up.
    """
    center, target, up = (np.asarray(v, dtype=np.float64) for v in (center, target, up))
    z = target - center
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: any perpendicular right axis
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def rotation_error_deg(R_est: np.ndarray, R_gt: np.ndarray) -> float:
    """Angle of the smallest rotation between two rotations, in degrees."""
    cos = (np.trace(np.asarray(R_est).T @ np.asarray(R_gt)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def viewing_direction(qvec: np.ndarray) -> np.ndarray:
    """Unit optical axis (camera +z) in world coordinates."""
    return quaternion_to_rotation(qvec)[2]
