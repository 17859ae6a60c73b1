"""PNG previews of a demo frame: shaded hand mesh, object mesh and contact-force arrows.

Matplotlib's 3-D axes sort whole artists by depth, so a translucent hand mesh would hide the
contact markers behind it; here the depth sort is off (``computed_zorder = False``) and the
contacts and arrows are drawn last, on top of both meshes, in every view.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from softact.demo import Demo
from softact.fileio import atomic_path

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_FINGER_COLOURS = np.array(
    [[0.93, 0.78, 0.68], [0.90, 0.35, 0.30], [0.35, 0.75, 0.35], [0.30, 0.45, 0.90], [0.90, 0.80, 0.25], [0.70, 0.35, 0.80]]
)
"""Hand colours by label + 1: palm, thumb, index, middle, ring, little."""
_LEGEND_LABELS = ("palm", "thumb", "index", "middle", "ring", "little")
_OBJECT_COLOUR = np.array([0.6, 0.6, 0.65])
_CONTACT_COLOUR = "black"
_ARROW_COLOUR = (0.0, 0.55, 0.95)


def _shade(verts: np.ndarray, faces: np.ndarray, base: np.ndarray, light: np.ndarray) -> np.ndarray:
    n = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    k = 0.45 + 0.55 * np.clip(n @ light, 0.0, 1.0)
    return np.clip(base * k[:, None], 0.0, 1.0)


def render_frame(
    demo: Demo,
    frame: int,
    path: str | os.PathLike[str],
    **kwargs: object,
) -> Path:
    """Write :func:`preview_figure` of ``frame`` of ``demo`` as a PNG (atomically) at ``path``.

    Keyword arguments are those of :func:`preview_figure`.
    """
    fig = preview_figure(demo, frame, **kwargs)  # type: ignore[arg-type]
    target = Path(path)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, dpi=90)
    return target


def preview_figure(
    demo: Demo,
    frame: int,
    *,
    views: tuple[tuple[float, float], ...] = ((20.0, -60.0), (20.0, 30.0), (-70.0, -90.0)),
    force_scale: float = 0.01,
    title: str | None = None,
    closeup: bool = True,
) -> Figure:
    """A figure of ``frame`` of ``demo`` seen from each (elevation, azimuth) in degrees, with a legend.

    Args:
        demo: The demonstration.
        frame: Frame index.
        views: Camera (elevation, azimuth) pairs, deg; one subplot each.
        force_scale: Arrow length per newton of contact force on the hand, m/N.
        title: Figure title; task, frame and contact count if None.
        closeup: Add a last panel zoomed on the contacts (first view's camera, the meshes clipped
            to the zoomed box) where the force arrows are long enough to read.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator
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
    panels = [(elev, azim, None) for elev, azim in views]
    if closeup and len(pts):
        p_all = np.asarray(pts, dtype=np.float64)
        c_centre = 0.5 * (p_all.min(axis=0) + p_all.max(axis=0))
        c_radius = max(0.03, 0.6 * float(np.ptp(p_all, axis=0).max()))
        panels.append((views[0][0], views[0][1], (c_centre, c_radius)))
    fig = Figure(figsize=(5.0 * len(panels), 5.2))  # its own Agg canvas: no pyplot, the backend is left alone
    FigureCanvasAgg(fig)
    centre = verts.mean(axis=0) if obj_tris is None else 0.5 * (verts.mean(axis=0) + obj_tris[0].mean(axis=0))
    radius = 0.11
    for i, (elev, azim, zoom) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        c, r = (centre, radius) if zoom is None else zoom
        clip = {"axlim_clip": zoom is not None}
        ax.computed_zorder = False  # draw in zorder: contacts and arrows on top of the meshes
        ax.add_collection3d(Poly3DCollection(verts[faces], facecolors=_shade(verts, faces, hand_base, light),
                                             edgecolors="none", alpha=0.55, zorder=1, **clip))
        if obj_tris is not None:
            ov, of = obj_tris
            ax.add_collection3d(Poly3DCollection(ov[of], facecolors=_shade(ov, of, _OBJECT_COLOUR[None], light),
                                                 edgecolors="none", alpha=0.35, zorder=2, **clip))
        if len(pts):
            p = np.asarray(pts, dtype=np.float64)
            d = np.asarray(frc, dtype=np.float64) * force_scale
            ax.quiver(*p.T, *d.T, color=_ARROW_COLOUR, linewidth=2.0, arrow_length_ratio=0.3, zorder=5, **clip)
            ax.scatter(*p.T, color=_CONTACT_COLOUR, edgecolors="white", linewidths=0.6, s=22, depthshade=False, zorder=6, **clip)
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev, azim)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(nbins=4))
        ax.set_xlabel("x (m)", labelpad=8)
        ax.set_ylabel("y (m)", labelpad=8)
        if zoom is not None:
            ax.text2D(0.5, 0.97, f"close-up of the contacts ({2 * r * 100:.0f} cm box)", transform=ax.transAxes, ha="center", fontsize=8)
        if abs(elev) >= 60.0:  # the z axis is seen nearly end on: its ticks would pile up
            ax.set_zticklabels([])
            ax.text2D(0.5, 0.02, f"view from {'below' if elev < 0 else 'above'} (z axis end on)", transform=ax.transAxes,
                      ha="center", fontsize=8)
        else:
            ax.zaxis.set_rotate_label(False)  # upright, clear of the tick labels
            ax.set_zlabel("z (m)", labelpad=3, rotation=90)
        ax.tick_params(labelsize=6, pad=0)
    handles = [Patch(facecolor=_FINGER_COLOURS[k], label=_LEGEND_LABELS[k]) for k in range(6)]
    if obj_tris is not None:
        handles.append(Patch(facecolor=_OBJECT_COLOUR, alpha=0.5, label="object"))
    handles.append(Line2D([], [], linestyle="none", marker="o", markerfacecolor=_CONTACT_COLOUR, markeredgecolor="white",
                          markersize=6, label="contact point"))
    handles.append(Line2D([], [], color=_ARROW_COLOUR, linewidth=2.0, label=f"force on hand ({force_scale * 100:g} cm/N)"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle(title or f"{demo.task} — frame {frame} — {len(pts)} contacts (arrows: force on hand, {force_scale * 100:g} cm/N)")
    fig.subplots_adjust(left=0.02, right=0.97, bottom=0.08, top=0.9, wspace=0.3)  # room for the z labels between panels
    return fig
