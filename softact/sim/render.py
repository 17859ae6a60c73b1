"""Matplotlib rendering of recorded scenes: a PNG of one frame and a GIF of all frames (Agg backend).

Drawn per frame: each finger's soft-body surface (boundary triangles of its tet mesh, shaded
per finger), its spine (capsule centres joined by a line), fingertips, objects (wireframes of
their shapes) and a patch of the ground.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from softact.sim.builder import WorldLayout, quat_xyzw_to_matrix
from softact.sim.config import HandSimConfig

log = logging.getLogger(__name__)

_COLOURS = ["tab:orange", "tab:blue", "tab:green", "tab:purple", "tab:red", "tab:brown"]


def _object_lines(kind: str, size: tuple[float, float, float], pose: np.ndarray) -> list[np.ndarray]:
    """Wireframe polylines ``(n, 3)`` of an object in the world frame."""
    rot = quat_xyzw_to_matrix(pose[3:])
    u = np.linspace(0, 2 * np.pi, 25)
    lines: list[np.ndarray] = []
    a, b, c = size
    if kind in ("sphere", "bulb"):
        for k in range(3):
            circ = np.zeros((len(u), 3))
            circ[:, k] = a * np.cos(u)
            circ[:, (k + 1) % 3] = a * np.sin(u)
            lines.append(circ)
    if kind == "cylinder" or kind == "bulb":
        r, hh = (a, b) if kind == "cylinder" else (b, c)
        z0 = 0.0 if kind == "cylinder" else -(a + c) * 0.9
        for z in (z0 - hh, z0 + hh):
            lines.append(np.stack([r * np.cos(u), r * np.sin(u), np.full_like(u, z)], axis=1))
        for ang in np.linspace(0, 2 * np.pi, 6, endpoint=False):
            lines.append(np.array([[r * np.cos(ang), r * np.sin(ang), z0 - hh], [r * np.cos(ang), r * np.sin(ang), z0 + hh]]))
    if kind == "box":
        corners = np.array([[x, y, z] for x in (-a, a) for y in (-b, b) for z in (-c, c)])
        for i in range(8):
            for j in range(i + 1, 8):
                if np.sum(corners[i] != corners[j]) == 1:
                    lines.append(corners[[i, j]])
    return [pose[:3] + ln @ rot.T for ln in lines]


def _draw(ax, rec, layout: WorldLayout, cfg: HandSimConfig, i: int) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.cla()
    faces = layout.mesh.surface_triangles() if len(layout.mesh.tets) else np.zeros((0, 3), dtype=int)
    pts = rec.particles[i]
    for k in range(cfg.num_fingers):
        col = _COLOURS[k % len(_COLOURS)]
        if len(faces):
            tri = pts[layout.finger_particles[k]][faces]
            ax.add_collection3d(Poly3DCollection(tri, facecolor=col, edgecolor="k", linewidths=0.1, alpha=0.35))
        spine = rec.bodies[i][layout.spine_bodies[k], :3]
        ax.plot(spine[:, 0], spine[:, 1], spine[:, 2], "-o", color="k", ms=2, lw=1.5)
        tip = rec.fingertips[i][k]
        ax.scatter([tip[0]], [tip[1]], [tip[2]], color=col, s=20, edgecolor="k")
    for o, obj in enumerate(cfg.objects):
        for ln in _object_lines(obj.kind, obj.size, rec.objects[i][o]):
            ax.plot(ln[:, 0], ln[:, 1], ln[:, 2], color="tab:gray", lw=0.8)
    half = cfg.base_radius + cfg.finger.radius + 0.03
    centre = np.array(cfg.ee_position, dtype=float)
    z_hi = max(centre[2], float(np.max(rec.bodies[:, :, 2]))) + 0.03
    z_lo = max(0.0, centre[2] - cfg.finger.length - 0.03) if cfg.ground else centre[2] - cfg.finger.length - 0.03
    if cfg.ground:
        g = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]]) + [centre[0], centre[1], 0]
        ax.add_collection3d(Poly3DCollection([g], facecolor="0.85", edgecolor="0.6", alpha=0.4))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(z_lo, z_hi)
    ax.set_box_aspect((2 * half, 2 * half, z_hi - z_lo))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"t = {rec.times[i]:.3f} s")


def render_frame(rec, layout: WorldLayout, cfg: HandSimConfig, index: int, path: str | Path) -> None:
    """Write frame ``index`` (negative counts from the end) of ``rec`` to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from softact.fileio import atomic_path

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    _draw(ax, rec, layout, cfg, index % len(rec.times))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def render_animation(rec, layout: WorldLayout, cfg: HandSimConfig, path: str | Path, fps: float = 25.0) -> None:
    """Write every recorded frame to an animated GIF (Pillow writer) at ``fps`` frames per second."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    from softact.fileio import atomic_path

    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    anim = FuncAnimation(fig, lambda i: _draw(ax, rec, layout, cfg, i), frames=len(rec.times))
    with atomic_path(path) as tmp:
        anim.save(str(tmp), writer=PillowWriter(fps=max(1, int(round(fps)))), dpi=80)
    plt.close(fig)
