"""Quaternion helpers shared by the host's methods and the scenario generator.

Arrays of shape (..., 4), order w, x, y, z; body->NED attitude (docs/filters.md frames);
ZYX Euler angles (roll, pitch, heading) as in the paper's eq. 12.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a*b (broadcasting)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def qconj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def qnormalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v by q: q v q* (paper eq. 16). Body->NED when q is body->NED."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def qrot_inv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q* v q: NED->body when q is body->NED."""
    return qrot(qconj(q), v)


def axis_angle_quat(axis: Sequence[float], angle_rad) -> np.ndarray:
    """Rotation of angle about the unit axis (paper eq. 14); angle may be an array."""
    n = np.asarray(axis, dtype=float)
    n = n / np.linalg.norm(n)
    half = 0.5 * np.asarray(angle_rad, dtype=float)
    s = np.sin(half)[..., None]
    return np.concatenate([np.cos(half)[..., None], s * n], axis=-1)


def quat_to_euler_deg(q: np.ndarray) -> np.ndarray:
    """Body->NED quaternion -> (roll, pitch, heading) in degrees, ZYX (paper eq. 12)."""
    q = qnormalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    heading = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.degrees(np.stack([roll, pitch, heading], axis=-1))


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """Body->NED direction cosine matrix C (v_ned = C v_body), paper eq. 12."""
    q = qnormalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quat_angle_deg(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Total rotation angle between two attitudes (deg), sign-agnostic. Uses
    2 atan2(|v|, |w|) of q2* q1, accurate for small angles too (arccos of a dot is not)."""
    d = qmul(qconj(qnormalize(q2)), qnormalize(q1))
    return np.degrees(2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0])))
