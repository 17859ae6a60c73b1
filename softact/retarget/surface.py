"""The human hand surface of one demo: geodesics, finger regions, contact and fingertip vertices."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softact.demo import Demo
from softact.errors import ConfigError
from softact.geometry import SurfaceGeodesics
from softact.geometry.nearest import nearest_vertex_per_frame


def point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point to each segment.

    Args:
        points: ``(P, 3)``.
        a: ``(S, 3)`` segment starts.
        b: ``(S, 3)`` segment ends.

    Returns:
        ``(P, S)`` distances.
    """
    ab = b - a
    denom = np.maximum(np.einsum("sd,sd->s", ab, ab), 1e-18)
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("psd,sd->ps", ap, ab) / denom, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=-1)


def labels_from_bones(vertices: np.ndarray, joints: np.ndarray, parents: np.ndarray, joint_finger: np.ndarray) -> np.ndarray:
    """Finger label of each vertex from its nearest skeleton bone (the fallback segmentation).

    A bone is the segment parent → joint and carries ``joint_finger[joint]`` (−1 for palm bones).

    Args:
        vertices: ``(V, 3)``; joints: ``(J, 3)``; parents: ``(J,)``; joint_finger: ``(J,)``.

    Returns:
        ``(V,)`` labels in {−1, 0..4}.
    """
    child = np.flatnonzero(parents >= 0)
    if child.size == 0:
        return np.full(vertices.shape[0], -1, dtype=np.int64)
    d = point_segment_distance(vertices, joints[parents[child]], joints[child])
    return joint_finger[child][np.argmin(d, axis=1)].astype(np.int64)


@dataclass(eq=False)
class HandSurface:
    """Per-demo surface data shared by Stage 1 and Stage 2.

    Attributes:
        geodesics: Dijkstra geodesics on the reference frame's surface.
        vertex_finger: ``(V,)`` finger label per vertex (from the demo or the bone fallback).
        tip_vertex: ``(5,)`` surface vertex nearest each skeleton fingertip (reference frame).
        contact_vertex: ``(K,)`` vertex nearest each contact point, in the contact's own frame.
        segmentation: ``"labels"`` (from the file) or ``"bones"`` (nearest-bone fallback).
    """

    geodesics: SurfaceGeodesics
    vertex_finger: np.ndarray
    tip_vertex: np.ndarray
    contact_vertex: np.ndarray
    segmentation: str

    @classmethod
    def from_demo(cls, demo: Demo, *, reference_frame: int = 0) -> HandSurface:
        """Build the surface data of ``demo`` using frame ``reference_frame`` for geodesics.

        Raises:
            ConfigError: ``reference_frame`` (``stage1.geodesic_frame``) is not a frame of the demo.
        """
        if not 0 <= reference_frame < demo.num_frames:
            raise ConfigError(
                f"stage1.geodesic_frame: must be a frame of the demo, in [0, {demo.num_frames - 1}], got {reference_frame}"
            )
        ref = demo.hand_vertices[reference_frame]
        geo = SurfaceGeodesics(ref, demo.hand_faces)
        if demo.vertex_finger is not None:
            labels, seg = demo.vertex_finger.astype(np.int64), "labels"
        else:
            labels = labels_from_bones(ref, demo.joints[reference_frame], demo.joint_parents, demo.joint_finger)
            seg = "bones"
        tips = geo.nearest_vertex(demo.joints[reference_frame, demo.fingertip_joints])
        return cls(geo, labels, tips, contact_vertices(demo), seg)


def contact_vertices(demo: Demo) -> np.ndarray:
    """Nearest hand vertex of every contact, measured in the contact's own frame, ``(K,)``.

    Exact, by a compiled uniform-grid search per frame
    (:func:`softact.geometry.nearest.nearest_vertex_per_frame`).
    """
    return nearest_vertex_per_frame(demo.hand_vertices, demo.contact_frame, demo.contact_point)
