"""PNG previews of a demo frame: shaded hand mesh, object mesh and contact-force arrows."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from softact.demo import Demo
from softact.fileio import atomic_path

_FINGER_COLOURS = np.array(
    [[0.93, 0.78, 0.68], [0.90, 0.35, 0.30], [0.35, 0.75, 0.35], [0.30, 0.45, 0.90], [0.90, 0.80, 0.25], [0.70, 0.35, 0.80]]
)


def _shade(verts: np.ndarray, faces: np.ndarray, base: np.ndarray, light: np.ndarray) -> np.ndarray:
    n = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    k = 0.45 + 0.55 * np.clip(n @ light, 0.0, 1.0)
    return np.clip(base * k[:, None], 0.0, 1.0)


def render_frame(
    demo: Demo,
    frame: int,
    path: str | os.PathLike[str],
    *,
    views: tuple[tuple[float, float], ...] = ((20.0, -60.0), (20.0, 30.0), (-70.0, -90.0)),
    force_scale: float = 0.01,
    title: str | None = None,
) -> Path:
    """Write a PNG of ``frame`` of ``demo`` seen from each (elevation, azimuth) in degrees.

    Args:
        demo: The demonstration.
        frame: Frame index.
        path: Output PNG (written atomically).
        views: Camera (elevation, azimuth) pairs, deg; one subplot each.
        force_scale: Arrow length per newton of contact force on the hand, m/N.
        title: Figure title; task, frame and contact count if None.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    verts = np.asarray(demo.hand_vertices[frame], dtype=np.float64)
    faces = np.asarray(demo.hand_faces)
    labels = demo.vertex_finger if demo.vertex_finger is not None else np.full(len(verts), -1)
    hand_base = _FINGER_COLOURS[np.asarray(labels)[faces[:, 0]] + 1]
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    obj_tris = None
    if demo.object_vertices is not None and demo.object_faces is not None and demo.object_pose is not None:
        pose = demo.object_pose[frame]
        rot = Rotation.from_quat([pose[4], pose[5], pose[6], pose[3]]).as_matrix()
        ov = np.asarray(demo.object_vertices, dtype=np.float64) @ rot.T + pose[:3]
        obj_tris = (ov, np.asarray(demo.object_faces))
    pts, frc = demo.contacts_at(frame)
    fig = Figure(figsize=(5 * len(views), 5.2))  # its own Agg canvas: no pyplot, the backend is left alone
    FigureCanvasAgg(fig)
    centre = verts.mean(axis=0) if obj_tris is None else 0.5 * (verts.mean(axis=0) + obj_tris[0].mean(axis=0))
    radius = 0.11
    for i, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, len(views), i + 1, projection="3d")
        ax.add_collection3d(Poly3DCollection(verts[faces], facecolors=_shade(verts, faces, hand_base, light), edgecolors="none", alpha=0.85))
        if obj_tris is not None:
            ov, of = obj_tris
            ax.add_collection3d(Poly3DCollection(ov[of], facecolors=_shade(ov, of, np.array([[0.6, 0.6, 0.65]]), light), edgecolors="none", alpha=0.45))
        if len(pts):
            ax.scatter(*np.asarray(pts).T, color="k", s=6)
            ax.quiver(*np.asarray(pts).T, *(np.asarray(frc) * force_scale).T, color="k", linewidth=1.0, arrow_length_ratio=0.2)
        ax.set_xlim(centre[0] - radius, centre[0] + radius)
        ax.set_ylim(centre[1] - radius, centre[1] + radius)
        ax.set_zlim(centre[2] - radius, centre[2] + radius)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev, azim)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.tick_params(labelsize=6)
    fig.suptitle(title or f"{demo.task} — frame {frame} — {len(pts)} contacts (arrows: force on hand, {force_scale * 100:.0f} cm/N)")
    fig.tight_layout()
    target = Path(path)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, dpi=90)
    return target
