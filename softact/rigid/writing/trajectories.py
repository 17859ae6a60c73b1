"""Target trajectories on the writing plane: circle, line, heart, figure-eight, spiral.

Each shape is a closed-form path ``p(s)`` for ``s ∈ [0, 1]`` scaled by ``size`` (m), shifted so
``p(0) = 0``: targets are offsets from the pen tip's position at the start of an episode.
"""

from __future__ import annotations

import numpy as np

SHAPES = ("circle", "line", "heart", "figure_eight", "spiral")


def shape_path(name: str, s: np.ndarray, size: float) -> np.ndarray:
    """Points ``(n, 2)`` m of shape ``name`` at parameters ``s (n,)`` in [0, 1], starting at the origin.

    Args:
        name: One of :data:`SHAPES`.
        s: Path parameter.
        size: Radius (circle), half length (line), half width (heart, figure-eight) or outer
            radius (spiral), m.

    Raises:
        ValueError: Unknown shape.
    """
    th = 2 * np.pi * s
    if name == "circle":
        p = np.stack([np.cos(th), np.sin(th)], -1) * size
    elif name == "line":
        # Out and back along x: 0 → 2·size → 0.
        p = np.stack([2 * size * (1 - np.abs(1 - 2 * s)), np.zeros_like(s)], -1)
    elif name == "heart":
        x = 16 * np.sin(th) ** 3
        y = 13 * np.cos(th) - 5 * np.cos(2 * th) - 2 * np.cos(3 * th) - np.cos(4 * th)
        p = np.stack([x, y], -1) * size / 16
    elif name == "figure_eight":
        p = np.stack([np.sin(th), np.sin(2 * th) / 2], -1) * size
    elif name == "spiral":
        r = size * s
        p = np.stack([r * np.cos(2 * th), r * np.sin(2 * th)], -1)
    else:
        raise ValueError(f"unknown shape {name!r}; expected one of {SHAPES}")
    start = shape_path_start(name, size) if name in ("circle", "heart") else p[..., :1, :] * 0
    return p - start


def shape_path_start(name: str, size: float) -> np.ndarray:
    """Un-shifted start point ``(1, 2)`` of a closed shape (``p(0)`` before the shift)."""
    if name == "circle":
        return np.array([[size, 0.0]])
    if name == "heart":
        return np.array([[0.0, (13 - 5 - 2 - 1) * size / 16]])
    return np.zeros((1, 2))


def target_sequence(name: str, steps: int, size: float, dt: float, rotation: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Targets and velocities for an episode of ``steps`` control steps.

    Returns:
        ``(x (steps + 1, 2) m, v (steps + 1, 2) m/s)``; row ``t`` is the target at step ``t``.
    """
    s = np.linspace(0.0, 1.0, steps + 1)
    p = shape_path(name, s, size)
    c, sn = np.cos(rotation), np.sin(rotation)
    p = p @ np.array([[c, sn], [-sn, c]])
    v = np.gradient(p, dt, axis=0)
    return p, v
