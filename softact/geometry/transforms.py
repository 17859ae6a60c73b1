"""Unit quaternions (w, x, y, z) and rotation matrices."""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from unit quaternions ``(..., 4)`` (w, x, y, z) → ``(..., 3, 3)``."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    r = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return r.reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) with w ≥ 0 from rotation matrices ``(..., 3, 3)``.

    Shepperd's method: each matrix uses the formula pivoting on the largest of ``tr R`` and the
    diagonal entries, which keeps the square root away from zero.
    """
    m = np.asarray(r, dtype=float)
    a = m.reshape(-1, 3, 3)
    d0, d1, d2 = a[:, 0, 0], a[:, 1, 1], a[:, 2, 2]
    tr = d0 + d1 + d2
    # Four candidate (unnormalised) quaternions, each 4 × its pivot component squared.
    cand = np.stack(
        [
            np.stack([1 + tr, a[:, 2, 1] - a[:, 1, 2], a[:, 0, 2] - a[:, 2, 0], a[:, 1, 0] - a[:, 0, 1]], -1),
            np.stack([a[:, 2, 1] - a[:, 1, 2], 1 + d0 - d1 - d2, a[:, 0, 1] + a[:, 1, 0], a[:, 0, 2] + a[:, 2, 0]], -1),
            np.stack([a[:, 0, 2] - a[:, 2, 0], a[:, 0, 1] + a[:, 1, 0], 1 + d1 - d0 - d2, a[:, 1, 2] + a[:, 2, 1]], -1),
            np.stack([a[:, 1, 0] - a[:, 0, 1], a[:, 0, 2] + a[:, 2, 0], a[:, 1, 2] + a[:, 2, 1], 1 + d2 - d0 - d1], -1),
        ],
        axis=1,
    )  # (N, 4, 4)
    pivot = np.argmax(np.stack([tr, d0, d1, d2], axis=-1), axis=-1)
    q = cand[np.arange(a.shape[0]), pivot]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(*m.shape[:-2], 4)
