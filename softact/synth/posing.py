"""Posing the hand template: skeleton forward kinematics plus linear blend skinning."""

from __future__ import annotations

import numpy as np

from softact.synth.hand import HandTemplate
from softact.synth.skeleton import forward_kinematics, linear_blend_skinning, skinning_transforms


def pose_hand(
    template: HandTemplate,
    angles: np.ndarray,
    wrist_rotation: np.ndarray | None = None,
    wrist_position: np.ndarray | None = None,
    vertex_subset: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Pose the template: joint positions and skinned surface vertices.

    Args:
        template: The rest-pose hand.
        angles: ``(..., 5, 4)`` pose angles in rad (abduction and three flexions per finger, see
            :mod:`softact.synth.skeleton`).
        wrist_rotation: ``(..., 3, 3)`` hand-to-world rotation, identity if None.
        wrist_position: ``(..., 3)`` wrist position, m; origin if None.
        vertex_subset: Optional vertex indices to skin (others are skipped).

    Returns:
        ``joints (..., 21, 3)`` and ``vertices (..., V', 3)`` in m (``V' = len(vertex_subset)`` or V).
    """
    skel = template.skeleton
    pos, frames = forward_kinematics(skel, angles, wrist_rotation, wrist_position)
    a, b = skinning_transforms(skel, pos, frames)
    rest = template.vertices if vertex_subset is None else template.vertices[vertex_subset]
    w = template.skin_weights if vertex_subset is None else template.skin_weights[vertex_subset]
    used = np.flatnonzero(w.sum(axis=0) > 0)
    verts = linear_blend_skinning(rest, w[:, used], a[..., used, :, :], b[..., used, :])
    return pos, verts
