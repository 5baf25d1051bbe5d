"""Head rotation conventions: Euler angles nod x, yaw y, roll z in a right-handed frame with Y up.

Frame: X points to the camera's right (the subject's left), Y up, Z out of the face towards the camera.
Order: R = Ry(yaw) @ Rx(nod) @ Rz(roll), applied to column vectors: roll about the face axis first, then nod,
then yaw about the vertical. Yaw outermost keeps gimbal lock at nod = +-90 degrees, far outside head motion.
Signs: positive nod x tips the face down, positive yaw y turns the face towards +X, positive roll z tilts
the top of the head towards -X. All angles are in degrees.
"""

from __future__ import annotations

import numpy as np


def _rx(a: np.ndarray) -> np.ndarray:
    """Rotation matrices about X for angles a in radians, shape (..., 3, 3)."""
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    """Rotation matrices about Y for angles a in radians, shape (..., 3, 3)."""
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    """Rotation matrices about Z for angles a in radians, shape (..., 3, 3)."""
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def euler_to_matrix(angles_deg: np.ndarray) -> np.ndarray:
    """Rotation matrices R = Ry(y) Rx(x) Rz(z) from angles (..., 3) = (nod x, yaw y, roll z) in degrees."""
    a = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    return _ry(a[..., 1]) @ _rx(a[..., 0]) @ _rz(a[..., 2])  # (..., 3, 3)


def matrix_to_euler(r: np.ndarray) -> np.ndarray:
    """Inverse of `euler_to_matrix`: angles (..., 3) in degrees from rotation matrices (..., 3, 3)."""
    r = np.asarray(r, dtype=np.float64)
    # R = Ry Rx Rz gives R[1,2] = -sin x, R[0,2] = cos x sin y, R[2,2] = cos x cos y,
    # R[1,0] = cos x sin z, R[1,1] = cos x cos z.
    x = np.arcsin(np.clip(-r[..., 1, 2], -1.0, 1.0))
    y = np.arctan2(r[..., 0, 2], r[..., 2, 2])
    z = np.arctan2(r[..., 1, 0], r[..., 1, 1])
    return np.rad2deg(np.stack([x, y, z], -1))
