"""Tests of the hand template generator, the shipped meshes and marching tetrahedra."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.synth.hand import SMALL_HAND, HandShapeConfig, build_shape, load_hand, make_hand
from softact.synth.marching import marching_tetrahedra
from softact.synth.meshops import decimate, mesh_topology, taubin_smooth
from softact.synth.skeleton import FINGERTIP_JOINTS, JOINT_PARENTS

MESHES = Path(__file__).resolve().parents[2] / "meshes"


@pytest.fixture(scope="module")
def small_hand():
    """The small hand generated from its preset."""
    return make_hand(SMALL_HAND)


def _sphere_grid(n: int, r: float) -> tuple[np.ndarray, np.ndarray, float]:
    g = np.linspace(-1.0, 1.0, n)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    return np.sqrt(x**2 + y**2 + z**2) - r, np.array([-1.0, -1.0, -1.0]), float(g[1] - g[0])


def test_marching_tetrahedra_sphere_is_closed_and_accurate():
    """Marching tets on a sphere gives a closed genus-0 mesh with the right volume and radius."""
    values, origin, h = _sphere_grid(24, 0.7)
    v, f = marching_tetrahedra(values, origin, h)
    topo = mesh_topology(v, f)
    assert topo.is_watertight_sphere
    assert abs(topo.signed_volume - 4 / 3 * np.pi * 0.7**3) / (4 / 3 * np.pi * 0.7**3) < 0.03
    assert np.allclose(np.linalg.norm(v, axis=1), 0.7, atol=0.2 * h)


def test_marching_tetrahedra_torus_has_genus_one():
    """A torus gives Euler characteristic 0 (the extraction does not fake genus 0)."""
    g = np.linspace(-1.0, 1.0, 40)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    values = np.sqrt((np.sqrt(x**2 + y**2) - 0.6) ** 2 + z**2) - 0.25
    v, f = marching_tetrahedra(values, np.array([-1.0, -1.0, -1.0]), float(g[1] - g[0]))
    topo = mesh_topology(v, f)
    assert topo.edges_shared_by_two and topo.consistently_oriented and topo.num_components == 1
    assert topo.euler_characteristic == 0


def test_decimate_and_smooth_keep_topology(rng):
    """Edge collapse to a target count and Taubin smoothing keep a closed genus-0 mesh."""
    values, origin, h = _sphere_grid(20, 0.6)
    v, f = marching_tetrahedra(values + 0.01 * rng.standard_normal(values.shape), origin, h)
    v2, f2 = decimate(v, f, 200)
    assert len(v2) == 200
    v3 = taubin_smooth(v2, f2, 5)
    assert mesh_topology(v3, f2).is_watertight_sphere


def test_small_hand_is_watertight_and_labelled(small_hand):
    """The small hand is closed, single-component, genus 0, < 400 vertices, all fingers labelled."""
    topo = mesh_topology(small_hand.vertices, small_hand.faces)
    assert topo.is_watertight_sphere, topo
    assert small_hand.num_vertices < 400
    assert set(np.unique(small_hand.vertex_finger)) == {-1, 0, 1, 2, 3, 4}
    assert np.allclose(small_hand.skin_weights.sum(axis=1), 1.0)


def test_generation_is_deterministic(small_hand):
    """Two runs with the same config give identical meshes; a different jitter seed differs."""
    again = make_hand(SMALL_HAND)
    assert np.array_equal(again.faces, small_hand.faces)
    assert np.array_equal(again.vertices, small_hand.vertices)
    a = build_shape(HandShapeConfig(jitter=0.03, seed=1)).skeleton.positions
    b = build_shape(HandShapeConfig(jitter=0.03, seed=1)).skeleton.positions
    c = build_shape(HandShapeConfig(jitter=0.03, seed=2)).skeleton.positions
    assert np.array_equal(a, b) and not np.allclose(a, c)


@pytest.mark.parametrize("name, lo, hi", [("hand_template.npz", 2000, 6000), ("hand_small.npz", 150, 399)])
def test_shipped_meshes(name, lo, hi):
    """Shipped meshes load, are watertight, have the vertex count range and a valid skeleton."""
    hand = load_hand(MESHES / name)
    topo = mesh_topology(hand.vertices, hand.faces)
    assert topo.is_watertight_sphere, topo
    assert lo <= hand.num_vertices <= hi
    assert set(np.unique(hand.vertex_finger)) == {-1, 0, 1, 2, 3, 4}
    # Skeleton: a tree rooted at the wrist, parents before children, the common joint order.
    assert np.array_equal(hand.joint_parents, JOINT_PARENTS)
    assert hand.joint_parents[0] == -1 and np.all(hand.joint_parents[1:] < np.arange(1, 21))
    assert np.array_equal(hand.fingertip_joints, FINGERTIP_JOINTS)
    assert np.array_equal(hand.joint_finger[[2, 3, 4]], [0, 0, 0])
    for f in range(1, 5):
        assert np.array_equal(hand.joint_finger[4 * f + 1: 4 * f + 5], [-1, f, f, f])
    # Tip joints sit just inside the surface at the distal end of each finger.
    spacing = np.median(np.linalg.norm(hand.vertices[hand.faces[:, 0]] - hand.vertices[hand.faces[:, 1]], axis=1))
    for f, tip in enumerate(hand.fingertip_joints):
        d = np.linalg.norm(hand.vertices - hand.joints[tip], axis=1)
        assert d.min() < max(0.004, 0.6 * spacing)
        assert hand.vertex_finger[np.argmin(d)] == f
        assert abs(_winding_number(hand.vertices, hand.faces, hand.joints[tip]) - 1.0) < 1e-6
    assert abs(_winding_number(hand.vertices, hand.faces, np.array([0.0, 0.3, 0.0]))) < 1e-6


def _winding_number(v: np.ndarray, f: np.ndarray, p: np.ndarray) -> float:
    """Generalised winding number of point p w.r.t. a closed mesh (1 inside, 0 outside)."""
    a, b, c = v[f[:, 0]] - p, v[f[:, 1]] - p, v[f[:, 2]] - p
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la + np.einsum("ij,ij->i", c, a) * lb
    return float(np.sum(2.0 * np.arctan2(num, den)) / (4.0 * np.pi))


def test_template_proportions():
    """Wrist-to-middle-fingertip length is that of an adult hand (18-19 cm)."""
    hand = load_hand(MESHES / "hand_template.npz")
    length = np.linalg.norm(hand.joints[12] - hand.joints[0]) + 0.001
    assert 0.18 <= length <= 0.19
    breadth = np.ptp(hand.vertices[hand.vertex_finger == -1][:, 0])
    assert 0.07 <= breadth <= 0.10


def test_bad_hand_file_errors(tmp_path):
    """An unreadable or wrong-format hand file raises an InputError naming the file and key."""
    from softact.errors import InputError

    bad = tmp_path / "bad.npz"
    np.savez(bad, format=np.array("other/1"))
    with pytest.raises(InputError, match="format"):
        load_hand(bad)
    with pytest.raises(InputError, match="no such"):
        load_hand(tmp_path / "missing.npz")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04" + bytes(60))  # zip magic, broken archive: zipfile.BadZipFile
    with pytest.raises(InputError, match=r"corrupt\.npz: cannot read as a softact-hand/1"):
        load_hand(corrupt)
