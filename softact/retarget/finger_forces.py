"""Attribution of a demonstration's contact forces to the robot fingers that track its human fingers.

**Demo force of robot finger i** at frame ``t``: the sum of the demonstration's contact forces at
frame ``t`` (forces on the hand, world frame, N) whose hand vertex belongs to the human finger
``π(i)`` that robot finger ``i`` tracks (the vertex's label from ``vertex_finger``; the contact's
vertex from the ``contact_vertex`` extra or else the nearest hand vertex), divided by the number of
robot fingers that share ``π(i)``. Contacts on the palm, or on human fingers no robot finger
tracks, are not attributed.

Used by Stage 2's force feed-forward (:mod:`softact.retarget.pipeline`) and by the study's
contact-force error (:mod:`softact.study.forces`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from softact.demo import Demo
from softact.errors import InputError


def contact_fingers(demo: Demo) -> np.ndarray:
    """Human finger label (0..4, −1 palm) of every demo contact ``(K,)``.

    Raises:
        InputError: The demo has no per-vertex finger labels.
    """
    if demo.vertex_finger is None:
        raise InputError("demo: key 'vertex_finger' is needed to attribute contact forces to fingers")
    labels = np.asarray(demo.vertex_finger, dtype=np.int64)
    if "contact_vertex" in demo.extras:
        vid = np.asarray(demo.extras["contact_vertex"], dtype=np.int64)
        if vid.shape == demo.contact_frame.shape and (vid.size == 0 or (vid.min() >= 0 and vid.max() < labels.size)):
            return labels[vid]
    out = np.full(demo.contact_frame.shape, -1, dtype=np.int64)
    for t in np.unique(demo.contact_frame):
        sel = demo.contact_frame == t
        _, vid = cKDTree(demo.hand_vertices[t]).query(demo.contact_point[sel])
        out[sel] = labels[vid]
    return out


def demo_finger_forces(demo: Demo, mapping: np.ndarray, *, normal_only: bool = False) -> np.ndarray:
    """Demonstrated contact force on each robot finger's human finger, ``(T, N_f, 3)`` N, world frame.

    Args:
        demo: The demonstration (needs ``vertex_finger``).
        mapping: ``(N_f,)`` human finger π(i) tracked by robot finger i.
        normal_only: Keep only each contact's component along the object normal (``(f·n) n``, the
            squeeze; ``n`` from the ``contact_normal`` extra, else the unit force itself).

    Returns:
        Force *on the hand* (the object pushes the finger), split evenly among robot fingers
        sharing a human finger (module docstring).
    """
    mapping = np.asarray(mapping, dtype=np.int64)
    fingers = contact_fingers(demo)
    per_human = np.zeros((demo.num_frames, 5, 3))
    ok = fingers >= 0
    force = np.asarray(demo.contact_force, dtype=np.float64)
    if normal_only and force.shape[0]:
        n = demo.extras.get("contact_normal")
        if n is not None and np.shape(n) == force.shape:
            n = np.asarray(n, dtype=np.float64)
            n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
            force = np.einsum("ki,ki->k", force, n)[:, None] * n
    np.add.at(per_human, (demo.contact_frame[ok], fingers[ok]), force[ok])
    share = np.array([np.count_nonzero(mapping == r) for r in mapping], dtype=np.float64)
    return per_human[:, mapping] / share[None, :, None]
