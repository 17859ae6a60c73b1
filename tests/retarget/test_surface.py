"""Contact projection onto the hand surface."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.demo import load_demo
from softact.retarget.surface import contact_vertices
from tests.meshes import tiny_demo

DEMOS = sorted(Path(__file__).resolve().parents[2].joinpath("demos").glob("*.npz"))


def _brute(demo) -> np.ndarray:
    verts = demo.hand_vertices[demo.contact_frame]
    return np.linalg.norm(verts - demo.contact_point[:, None], axis=-1)


@pytest.mark.parametrize("path", DEMOS[:2], ids=lambda p: p.stem)
def test_contact_vertices_match_brute_force(path: Path) -> None:
    """Pruned brute force finds the nearest vertex of every contact in shipped demos."""
    demo = load_demo(path)
    idx = contact_vertices(demo)
    d = _brute(demo)
    np.testing.assert_allclose(d[np.arange(idx.size), idx], d.min(axis=1), atol=1e-9)


def test_contact_vertices_tiny() -> None:
    """The same holds on the generated tiny demo, including contacts far off the surface."""
    demo = tiny_demo()
    demo.contact_point = demo.contact_point + np.random.default_rng(1).normal(0, 0.03, demo.contact_point.shape)
    idx = contact_vertices(demo)
    d = _brute(demo)
    np.testing.assert_allclose(d[np.arange(idx.size), idx], d.min(axis=1), atol=1e-12)
