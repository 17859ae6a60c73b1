"""Compiled (numba) forward kinematics and Jacobian of the quasi-static capsule spine.

The kinematics are those documented in :mod:`softact.hands.spine`: joint ``j`` of finger ``f``
bends by ``θ = τ / k`` about the local x axis, then about the rotated y axis; the fingertip is the
distal end of the last capsule plus the tip offset. Written as scalar loops because the arrays are
tiny (7 joints, 3 fingers): NumPy's per-call overhead, not arithmetic, dominated the vectorised
version (about 60 µs per call against about 1 µs here).

Every kernel is compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _mat3_mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a @ b`` for 3×3 matrices (``out`` must not alias ``a`` or ``b``)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@numba.njit(cache=True)
def spine_tip(
    tau: np.ndarray, frame: np.ndarray, joint1: np.ndarray, lengths: np.ndarray, stiffness: float, tip: np.ndarray
) -> None:
    """Fingertip of one finger at equilibrium (scalar code, no temporaries).

    Args:
        tau: ``(2 J,)`` bending torques (x, y per joint), N·m.
        frame: ``(3, 3)`` base orientation, columns = finger x, y, z axes.
        joint1: ``(3,)`` position of the first actuated joint, m.
        lengths: ``(J,)`` distance from each joint to the next (the last one reaches the tip), m.
        stiffness: joint stiffness k, N·m/rad.
        tip: ``(3,)`` output, m.
    """
    r00, r01, r02 = frame[0, 0], frame[0, 1], frame[0, 2]
    r10, r11, r12 = frame[1, 0], frame[1, 1], frame[1, 2]
    r20, r21, r22 = frame[2, 0], frame[2, 1], frame[2, 2]
    px, py, pz = joint1[0], joint1[1], joint1[2]
    for j in range(lengths.shape[0]):
        tx, ty = tau[2 * j] / stiffness, tau[2 * j + 1] / stiffness
        cx, sx, cy, sy = np.cos(tx), np.sin(tx), np.cos(ty), np.sin(ty)
        # rot ← rot · Rx(tx) Ry(ty), with Rx Ry = [[cy, 0, sy], [sx sy, cx, −sx cy], [−cx sy, sx, cx cy]].
        a0 = r00 * cy + r01 * sx * sy - r02 * cx * sy
        a1 = r01 * cx + r02 * sx
        a2 = r00 * sy - r01 * sx * cy + r02 * cx * cy
        b0 = r10 * cy + r11 * sx * sy - r12 * cx * sy
        b1 = r11 * cx + r12 * sx
        b2 = r10 * sy - r11 * sx * cy + r12 * cx * cy
        c0 = r20 * cy + r21 * sx * sy - r22 * cx * sy
        c1 = r21 * cx + r22 * sx
        c2 = r20 * sy - r21 * sx * cy + r22 * cx * cy
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = a0, a1, a2, b0, b1, b2, c0, c1, c2
        px += lengths[j] * r02
        py += lengths[j] * r12
        pz += lengths[j] * r22
    tip[0], tip[1], tip[2] = px, py, pz


@numba.njit(cache=True, inline="always")
def _bend(tx: float, ty: float, r: np.ndarray) -> None:
    """``r = Rx(tx) Ry(ty)``."""
    cx, sx, cy, sy = np.cos(tx), np.sin(tx), np.cos(ty), np.sin(ty)
    r[0, 0], r[0, 1], r[0, 2] = cy, 0.0, sy
    r[1, 0], r[1, 1], r[1, 2] = sx * sy, cx, -sx * cy
    r[2, 0], r[2, 1], r[2, 2] = -cx * sy, sx, cx * cy


@numba.njit(cache=True)
def spine_tip_jacobian(
    tau: np.ndarray,
    frame: np.ndarray,
    joint1: np.ndarray,
    lengths: np.ndarray,
    stiffness: float,
    tip: np.ndarray,
    jac: np.ndarray,
) -> None:
    """Fingertip and its Jacobian ``∂tip/∂τ`` for one finger.

    Column ``2j + a`` is ``(axis_a × (tip − origin_j)) / k``: joint ``j``'s world bending axis
    ``a`` (x, then the rotated y) crossed with the lever from the joint to the tip.

    Args:
        tau, frame, joint1, lengths, stiffness: as in :func:`spine_tip`.
        tip: ``(3,)`` output, m.
        jac: ``(3, 2 J)`` output, m/(N·m).
    """
    nj = lengths.shape[0]
    rot = frame.copy()
    nxt = np.empty((3, 3))
    loc = np.empty((3, 3))
    origins = np.empty((nj, 3))
    axes = np.empty((nj, 2, 3))
    p = joint1.copy()
    for j in range(nj):
        tx, ty = tau[2 * j] / stiffness, tau[2 * j + 1] / stiffness
        cx, sx = np.cos(tx), np.sin(tx)
        for d in range(3):
            origins[j, d] = p[d]
            axes[j, 0, d] = rot[d, 0]
            # Ry's axis after Rx(θx): Rx e_y = (0, cos θx, sin θx) in the parent capsule's frame.
            axes[j, 1, d] = cx * rot[d, 1] + sx * rot[d, 2]
        _bend(tx, ty, loc)
        _mat3_mul(rot, loc, nxt)
        rot[:, :] = nxt
        for d in range(3):
            p[d] += lengths[j] * rot[d, 2]
    tip[:] = p
    inv_k = 1.0 / stiffness
    for j in range(nj):
        lx, ly, lz = p[0] - origins[j, 0], p[1] - origins[j, 1], p[2] - origins[j, 2]
        for a in range(2):
            ax, ay, az = axes[j, a, 0], axes[j, a, 1], axes[j, a, 2]
            col = 2 * j + a
            jac[0, col] = (ay * lz - az * ly) * inv_k
            jac[1, col] = (az * lx - ax * lz) * inv_k
            jac[2, col] = (ax * ly - ay * lx) * inv_k


@numba.njit(cache=True)
def batch_tips(
    tau: np.ndarray, frames: np.ndarray, joint1: np.ndarray, lengths: np.ndarray, stiffness: float
) -> np.ndarray:
    """Fingertips of a batch: ``tau (M, N_f, 2J)`` → ``(M, N_f, 3)``, m."""
    m, nf = tau.shape[0], tau.shape[1]
    out = np.empty((m, nf, 3))
    for i in range(m):
        for f in range(nf):
            spine_tip(tau[i, f], frames[f], joint1[f], lengths, stiffness, out[i, f])
    return out


@numba.njit(cache=True)
def batch_tips_jacobians(
    tau: np.ndarray, frames: np.ndarray, joint1: np.ndarray, lengths: np.ndarray, stiffness: float
) -> tuple[np.ndarray, np.ndarray]:
    """Fingertips ``(M, N_f, 3)`` and Jacobians ``(M, N_f, 3, 2J)`` of a batch ``(M, N_f, 2J)``."""
    m, nf, a = tau.shape[0], tau.shape[1], tau.shape[2]
    tips = np.empty((m, nf, 3))
    jacs = np.empty((m, nf, 3, a))
    for i in range(m):
        for f in range(nf):
            spine_tip_jacobian(tau[i, f], frames[f], joint1[f], lengths, stiffness, tips[i, f], jacs[i, f])
    return tips, jacs
