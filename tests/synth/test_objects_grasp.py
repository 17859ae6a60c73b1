"""Tests of the analytic objects, contact selection and finger closing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.synth.contacts import select_contacts
from softact.synth.grasp import close_finger, finger_vertices
from softact.synth.hand import load_hand
from softact.synth.meshops import mesh_topology
from softact.synth.objects import make_object
from softact.synth.posing import pose_hand

MESHES = Path(__file__).resolve().parents[2] / "meshes"
OBJECTS = {
    "sphere": dict(radius=0.02, mass=0.05),
    "cylinder": dict(radius=0.03, height=0.15, mass=0.3),
    "box": dict(size=0.06, mass=0.15),
    "bulb": dict(globe_radius=0.03, base_radius=0.013, base_height=0.025, mass=0.04),
}


@pytest.mark.parametrize("kind", sorted(OBJECTS))
def test_object_mass_properties_match_monte_carlo(kind, rng):
    """The SDF's solid has its centre of mass at the origin and the stated inertia (Monte Carlo)."""
    obj = make_object(kind, **OBJECTS[kind])
    pts = rng.uniform(-0.08, 0.08, size=(400_000, 3))
    inside = pts[obj.sdf(pts) < 0]
    com = inside.mean(axis=0)
    assert np.linalg.norm(com) < 1.5e-3
    r2 = np.sum(inside**2, axis=1)
    inertia = obj.mass * (np.mean(r2) * np.eye(3) - inside.T @ inside / len(inside))
    assert np.allclose(inertia, obj.inertia, rtol=0.06, atol=0.03 * np.abs(obj.inertia).max())
    assert obj.bottom == pytest.approx(-inside[:, 2].min(), abs=2e-3)


@pytest.mark.parametrize("kind", sorted(OBJECTS))
def test_object_mesh_lies_on_the_surface(kind):
    """Object mesh vertices are on (or, for the bulb union, inside) the SDF surface; the parts are closed."""
    obj = make_object(kind, **OBJECTS[kind])
    v, f = obj.mesh()
    d = obj.sdf(v)
    assert np.all(d < 1e-9) and np.mean(np.abs(d) < 1e-9) > 0.8
    topo = mesh_topology(v, f)
    assert topo.edges_shared_by_two and topo.consistently_oriented and topo.signed_volume > 0


def test_sphere_normals_are_radial(rng):
    """Numerical SDF normals of the sphere equal the radial direction."""
    obj = make_object("sphere", radius=0.02, mass=0.05)
    p = rng.normal(size=(50, 3))
    p = 0.02 * p / np.linalg.norm(p, axis=1, keepdims=True)
    assert np.allclose(obj.normal(p), p / 0.02, atol=1e-6)


def test_select_contacts_thins_per_segment(rng):
    """At most `per_segment` contacts per segment, all touching and at least min_separation apart."""
    pts = rng.uniform(0, 0.03, size=(300, 3))
    seg = rng.integers(0, 3, size=300)
    dist = rng.uniform(-0.002, 0.004, size=300)
    ids = select_contacts(pts, seg, dist, threshold=0.0008, per_segment=3, min_separation=0.005)
    assert np.all(dist[ids] < 0.0008)
    for s in range(3):
        mine = ids[seg[ids] == s]
        assert 1 <= len(mine) <= 3
        assert np.argmin(np.where(seg == s, dist, np.inf)) in mine  # deepest point kept
        d = np.linalg.norm(pts[mine][:, None] - pts[mine][None], axis=2)
        assert np.all(d[np.triu_indices(len(mine), 1)] >= 0.005)


def test_close_finger_stops_at_the_target_depth():
    """Closing the index onto a sphere stops at the target penetration; slightly less flexion is clear."""
    hand = load_hand(MESHES / "hand_small.npz")
    obj = make_object("sphere", radius=0.02, mass=0.05)
    rot = np.eye(3)
    pos = np.array([0.026, -0.125, 0.06])  # wrist in the sphere frame: sphere below the index finger
    open_ = np.zeros((5, 4))
    closed = np.zeros((5, 4))
    closed[1, 1:] = np.deg2rad([90.0, 90.0, 60.0])
    angles, touched = close_finger(hand, obj, 1, open_, closed, rot, pos, penetration=0.0015)
    assert touched
    verts = finger_vertices(hand, 1)
    _, v = pose_hand(hand, angles, rot, pos, vertex_subset=verts)
    assert obj.sdf(v).min() == pytest.approx(-0.0015, abs=2e-4)
    less = open_.copy()
    less[1] = angles[1] * 0.97
    _, v2 = pose_hand(hand, less, rot, pos, vertex_subset=verts)
    assert obj.sdf(v2).min() > -0.0015
