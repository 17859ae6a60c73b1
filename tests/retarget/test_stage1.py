"""Stage 1: heat-kernel loads, bone fallback, alignment and matching."""

from __future__ import annotations

import networkx as nx
import numpy as np

from softact.geometry import mesh_edges
from softact.retarget.stage1 import align_and_match, finger_loads, heat_values
from softact.retarget.surface import HandSurface, labels_from_bones
from tests.meshes import tiny_demo


def test_loads_equal_brute_force_heat_sum() -> None:
    """F_r equals Σ_t Σ_{v∈R_r} Σ_c ‖f‖exp(−λ d) with networkx distances."""
    demo = tiny_demo()
    surf = HandSurface.from_demo(demo)
    lam = 80.0
    loads = finger_loads(demo, surf, heat_decay=lam, heat_cutoff=1e-12)
    v = demo.hand_vertices[0]
    g = nx.Graph()
    for i, j in mesh_edges(demo.hand_faces):
        g.add_edge(int(i), int(j), weight=float(np.linalg.norm(v[i] - v[j])))
    ref = np.zeros(5)
    for t in range(demo.num_frames):
        h = np.zeros(v.shape[0])
        for k in np.flatnonzero(demo.contact_frame == t):
            dist = nx.single_source_dijkstra_path_length(g, int(surf.contact_vertex[k]))
            h += np.linalg.norm(demo.contact_force[k]) * np.exp(-lam * np.array([dist[i] for i in range(v.shape[0])]))
        np.testing.assert_allclose(heat_values(demo, surf, t, heat_decay=lam), h, rtol=1e-10)
        for r in range(5):
            ref[r] += h[surf.vertex_finger == r].sum()
    np.testing.assert_allclose(loads, ref, rtol=1e-9)
    assert loads[0] > loads[1] > 0 and loads[0] > loads[2]


def test_bone_fallback_labels() -> None:
    """Without segmentation, vertices take the label of the nearest bone."""
    joints = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    parents = np.array([-1, 0, 0])
    labels = labels_from_bones(np.array([[0.8, 0.1, 0], [0.1, 0.9, 0], [0.6, 0.5, 0.0]]), joints, parents, np.array([-1, 3, 1]))
    np.testing.assert_array_equal(labels, [3, 1, 3])


def test_alignment_recovers_known_similarity(rng: np.random.Generator) -> None:
    """Human fingertip envelopes that are a similarity image of the robot centroids are matched exactly."""
    # An irregular triangle in an EE xy-plane (a symmetric ring would make matches ambiguous).
    centroids = np.array([[0.03, 0.0, 0.08], [-0.01, 0.025, 0.08], [-0.02, -0.015, 0.08]])
    perm = np.array([2, 0, 1])  # robot finger i ← human finger slots[perm[i]]
    slots = np.array([1, 2, 4])
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    mu_h = np.zeros((5, 3))
    # Human centroids: inverse of x = 0.5 R p + t applied to the robot centroids.
    t = np.array([0.01, -0.02, 0.03])
    for i, s in enumerate(perm):
        mu_h[slots[s]] = rot.T @ (centroids[i] - t) / 0.5
    mu_h[[0, 3]] = mu_h[slots].mean(0) + np.array([0.2, 0.2, 0.0])
    env = mu_h[None] + rng.normal(0, 1e-3, size=(40, 5, 3)) * np.array([1, 1, 0])
    env -= env.mean(0) - mu_h  # exact centroids
    align, assign, cost = align_and_match(env, slots, centroids)
    np.testing.assert_array_equal(assign, perm)
    assert cost < 1e-8
    np.testing.assert_allclose(align.apply(mu_h[slots[perm]]), centroids, atol=1e-9)
    assert abs(align.scale - 0.5) < 1e-9
