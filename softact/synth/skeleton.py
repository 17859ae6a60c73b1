"""The 21-joint right-hand skeleton of the template and its forward kinematics.

Joint order (the common MediaPipe/MANO-style order): 0 wrist; thumb 1–4 = CMC, MCP, IP, tip;
index 5–8 = MCP, PIP, DIP, tip; middle 9–12; ring 13–16; little 17–20.

Hand frame (metres): origin at the wrist joint, +y toward the fingers, +z out of the back of the
hand (the palm faces −z), +x toward the little finger (so the thumb is on −x; a right hand).

Every joint ``j`` owns a *segment frame* ``R_j`` whose y axis points along the bone from ``j`` to
its child, z axis toward the back of that bone (nail side) and x = y × z. A joint rotation is
``Rz(abduction) @ Rx(−flexion)`` in that frame, so positive flexion curls the bone toward its
palmar side and positive abduction swings it toward its +x side. Tip joints have no child and no
rotation.

Pose angles are an array ``(5, 4)`` per finger, thumb to little: ``(abduction of the base joint,
flexion of the base joint, flexion of the middle joint, flexion of the distal joint)`` in radians;
for the thumb the three joints are CMC, MCP, IP, for the other fingers MCP, PIP, DIP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NUM_JOINTS = 21
JOINT_NAMES = (
    "wrist",
    "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "little_mcp", "little_pip", "little_dip", "little_tip",
)
JOINT_PARENTS = np.array([-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19], dtype=np.int64)
FINGERTIP_JOINTS = np.array([4, 8, 12, 16, 20], dtype=np.int64)
BASE_JOINTS = np.array([1, 5, 9, 13, 17], dtype=np.int64)
"""First joint of each finger chain (thumb CMC, then the MCPs)."""
JOINT_FINGER = np.array([-1, -1, 0, 0, 0, -1, 1, 1, 1, -1, 2, 2, 2, -1, 3, 3, 3, -1, 4, 4, 4], dtype=np.int64)
"""Finger label of the bone *ending* at each joint. Carpal/metacarpal bones inside the palm
(wrist → thumb CMC and wrist → each MCP) are −1; the thumb metacarpal (CMC → MCP) is a visible,
mobile part of the thumb and is labelled 0, like the thumb surface around it."""


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Rest pose of the skeleton in the hand frame."""

    positions: np.ndarray
    """``(21, 3)`` rest joint positions, m."""
    frames: np.ndarray
    """``(21, 3, 3)`` rest segment frames (columns x, y, z) in the hand frame."""

    def __post_init__(self) -> None:
        if self.positions.shape != (NUM_JOINTS, 3) or self.frames.shape != (NUM_JOINTS, 3, 3):
            raise ValueError(
                f"Skeleton expects positions (21, 3) and frames (21, 3, 3), got {self.positions.shape} and {self.frames.shape}"
            )


def rot_x(angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` about x by ``angle`` (rad)."""
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], axis=-1).reshape(*a.shape, 3, 3)


def rot_z(angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` about z by ``angle`` (rad)."""
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape(*a.shape, 3, 3)


def joint_rotations(angles: np.ndarray) -> np.ndarray:
    """Local joint rotations ``(..., 21, 3, 3)`` from pose angles ``(..., 5, 4)`` (rad)."""
    a = np.asarray(angles, dtype=np.float64)
    if a.shape[-2:] != (5, 4):
        raise ValueError(f"pose angles must have shape (..., 5, 4) (abduction, 3 flexions per finger, rad), got {a.shape}")
    batch = a.shape[:-2]
    rot = np.broadcast_to(np.eye(3), (*batch, NUM_JOINTS, 3, 3)).copy()
    for f, base in enumerate(BASE_JOINTS):
        rot[..., base, :, :] = rot_z(a[..., f, 0]) @ rot_x(-a[..., f, 1])
        rot[..., base + 1, :, :] = rot_x(-a[..., f, 2])
        rot[..., base + 2, :, :] = rot_x(-a[..., f, 3])
    return rot


def forward_kinematics(
    skeleton: Skeleton,
    angles: np.ndarray,
    wrist_rotation: np.ndarray | None = None,
    wrist_position: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Posed joint positions and segment frames.

    Args:
        skeleton: Rest skeleton (hand frame).
        angles: ``(..., 5, 4)`` pose angles, rad (see module docstring).
        wrist_rotation: ``(..., 3, 3)`` hand-to-world rotation; identity if None.
        wrist_position: ``(..., 3)`` wrist position in the world, m; origin if None.

    Returns:
        ``positions (..., 21, 3)`` in m and ``frames (..., 21, 3, 3)`` (world segment frames).
    """
    local = joint_rotations(angles)
    batch = local.shape[:-3]
    wr = np.broadcast_to(np.eye(3) if wrist_rotation is None else np.asarray(wrist_rotation, float), (*batch, 3, 3))
    wp = np.broadcast_to(np.zeros(3) if wrist_position is None else np.asarray(wrist_position, float), (*batch, 3))
    rest_p, rest_r = skeleton.positions, skeleton.frames
    pos = np.empty((*batch, NUM_JOINTS, 3))
    frames = np.empty((*batch, NUM_JOINTS, 3, 3))
    # Segment frame of joint j: R_j = R_parent · (Rrest_parent^T Rrest_j) · local_j.
    frames[..., 0, :, :] = wr @ rest_r[0] @ local[..., 0, :, :]
    pos[..., 0, :] = wp + np.einsum("...ij,j->...i", wr, rest_p[0])
    for j in range(1, NUM_JOINTS):
        p = JOINT_PARENTS[j]
        rel = rest_r[p].T @ rest_r[j]
        offset = rest_r[p].T @ (rest_p[j] - rest_p[p])
        frames[..., j, :, :] = frames[..., p, :, :] @ rel @ local[..., j, :, :]
        pos[..., j, :] = pos[..., p, :] + np.einsum("...ij,j->...i", frames[..., p, :, :], offset)
    return pos, frames


def skinning_transforms(skeleton: Skeleton, positions: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint rigid maps from rest to posed space: ``x' = A_j x + b_j``.

    Returns:
        ``A (..., 21, 3, 3)`` and ``b (..., 21, 3)``.
    """
    a = frames @ np.swapaxes(skeleton.frames, -1, -2)
    b = positions - np.einsum("...jik,jk->...ji", a, skeleton.positions)
    return a, b


def linear_blend_skinning(
    rest_vertices: np.ndarray, weights: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """Linear blend skinning ``x'_v = Σ_j w_vj (A_j x_v + b_j)``.

    Args:
        rest_vertices: ``(V, 3)`` rest positions, m (hand frame).
        weights: ``(V, 21)`` skinning weights (rows sum to 1).
        a: ``(..., 21, 3, 3)`` joint rotations from :func:`skinning_transforms`.
        b: ``(..., 21, 3)`` joint translations.

    Returns:
        ``(..., V, 3)`` posed vertices, m.
    """
    blend_a = np.einsum("vj,...jik->...vik", weights, a)
    blend_b = np.einsum("vj,...ji->...vi", weights, b)
    return np.einsum("...vik,vk->...vi", blend_a, rest_vertices) + blend_b
