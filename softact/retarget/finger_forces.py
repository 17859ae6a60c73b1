"""Attribution of a demonstration's contact forces to the robot fingers that track its human fingers.

**Demo force of robot finger i** at frame ``t``: the sum of the demonstration's contact forces at
frame ``t`` (forces on the hand, world frame, N) whose hand vertex belongs to the human finger
``π(i)`` that robot finger ``i`` tracks (the vertex's label from ``vertex_finger``, or in the
retargeter the nearest-bone fallback labels of a demo without them; the contact's
vertex from the ``contact_vertex`` extra or else the nearest hand vertex), divided by the number of
robot fingers that share ``π(i)``. Contacts on the palm, or on human fingers no robot finger
tracks, are not attributed.

Used by Stage 2's force feed-forward (:mod:`softact.retarget.pipeline`) and by the study's
contact-force error (:mod:`softact.study.forces`).
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial import cKDTree

from softact.demo import Demo
from softact.errors import InputError

log = logging.getLogger(__name__)


def contact_normals(demo: Demo) -> np.ndarray | None:
    """The demo's ``contact_normal`` extra as unit vectors ``(K, 3)``, or None when it has none.

    Raises:
        InputError: The extra is not ``(K, 3)`` (one normal per contact) or holds a non-finite or
            zero-length normal.
    """
    if "contact_normal" not in demo.extras:
        return None
    n = np.asarray(demo.extras["contact_normal"], dtype=np.float64)
    k = np.shape(demo.contact_point)[0]
    if n.shape != (k, 3):
        raise InputError(f"demo: key 'contact_normal': expected shape [K,3] with K={k} (one normal per contact), got {list(n.shape)}")
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise InputError("demo: key 'contact_normal': expected finite non-zero normals")
    return n / norm


def contact_vertex_ids(demo: Demo) -> np.ndarray | None:
    """The demo's ``contact_vertex`` extra ``(K,)`` (hand vertex of each contact), or None when it has none.

    Raises:
        InputError: The extra is not ``(K,)`` integers in ``[0, V)``.
    """
    if "contact_vertex" not in demo.extras:
        return None
    raw = np.asarray(demo.extras["contact_vertex"])
    k, v = demo.contact_frame.shape[0], demo.num_vertices
    if raw.dtype.kind not in "iu" or raw.shape != (k,):
        raise InputError(f"demo: key 'contact_vertex': expected integer array [K] with K={k}, got {raw.dtype} {list(raw.shape)}")
    vid = raw.astype(np.int64)
    if vid.size and (vid.min() < 0 or vid.max() >= v):
        bad = int(vid[(vid < 0) | (vid >= v)][0])
        raise InputError(f"demo: key 'contact_vertex': index {bad} out of range: expected hand vertex indices in [0, {v - 1}]")
    return vid


def contact_fingers(demo: Demo, vertex_finger: np.ndarray | None = None) -> np.ndarray:
    """Human finger label (0..4, −1 palm) of every demo contact ``(K,)``.

    Args:
        demo: The demonstration.
        vertex_finger: ``(V,)`` finger label per hand vertex; default the demo's ``vertex_finger``.
            The retargeter passes :attr:`HandSurface.vertex_finger
            <softact.retarget.surface.HandSurface.vertex_finger>`, which falls back to the
            nearest-bone labels for a demo without them.

    Raises:
        InputError: No labels (neither given nor in the demo), labels not of shape ``(V,)``, or a
            malformed ``contact_vertex`` extra.
    """
    if vertex_finger is None:
        vertex_finger = demo.vertex_finger
    if vertex_finger is None:
        raise InputError("demo: key 'vertex_finger' is needed to attribute contact forces to fingers")
    labels = np.asarray(vertex_finger, dtype=np.int64)
    if labels.shape != (demo.num_vertices,):
        raise InputError(f"vertex_finger: expected shape [V] with V={demo.num_vertices}, got {list(labels.shape)}")
    vid = contact_vertex_ids(demo)
    if vid is not None:
        return labels[vid]
    out = np.full(demo.contact_frame.shape, -1, dtype=np.int64)
    for t in np.unique(demo.contact_frame):
        sel = demo.contact_frame == t
        _, vid = cKDTree(demo.hand_vertices[t]).query(demo.contact_point[sel])
        out[sel] = labels[vid]
    return out


def demo_finger_forces(
    demo: Demo, mapping: np.ndarray, *, normal_only: bool = False, vertex_finger: np.ndarray | None = None,
) -> np.ndarray:
    """Demonstrated contact force on each robot finger's human finger, ``(T, N_f, 3)`` N, world frame.

    Args:
        demo: The demonstration (needs ``vertex_finger`` unless the labels are passed).
        mapping: ``(N_f,)`` human finger π(i) tracked by robot finger i.
        normal_only: Keep only each contact's component along the object normal (``(f·n) n``, the
            squeeze; ``n`` from the ``contact_normal`` extra). A demo without normals keeps the full
            force (the normal is unknown), with a warning.
        vertex_finger: ``(V,)`` labels per hand vertex (:func:`contact_fingers`); default the demo's.

    Returns:
        Force *on the hand* (the object pushes the finger), split evenly among robot fingers
        sharing a human finger (module docstring).
    """
    mapping = np.asarray(mapping, dtype=np.int64)
    fingers = contact_fingers(demo, vertex_finger)
    per_human = np.zeros((demo.num_frames, 5, 3))
    ok = fingers >= 0
    force = np.asarray(demo.contact_force, dtype=np.float64)
    if normal_only and force.shape[0]:
        n = contact_normals(demo)
        if n is None:
            log.warning("stage2.force_component='normal': the demo has no 'contact_normal'; feeding forward the full contact forces")
        else:
            force = np.einsum("ki,ki->k", force, n)[:, None] * n
    np.add.at(per_human, (demo.contact_frame[ok], fingers[ok]), force[ok])
    share = np.array([np.count_nonzero(mapping == r) for r in mapping], dtype=np.float64)
    return per_human[:, mapping] / share[None, :, None]
