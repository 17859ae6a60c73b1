"""Small generated meshes and demos for tests (no shipped files needed)."""

from __future__ import annotations

import numpy as np

from softact.demo import Demo


def icosphere(subdivisions: int = 2, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A subdivided icosahedron projected to a sphere: ``(vertices (V, 3), faces (F, 3))``."""
    t = (1.0 + 5**0.5) / 2.0
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    verts = [np.array(p, dtype=float) / np.linalg.norm(p) for p in v]
    faces = [tuple(x) for x in f]
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def mid(i: int, j: int) -> int:
            key = (min(i, j), max(i, j))
            if key not in cache:
                m = verts[i] + verts[j]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return radius * np.array(verts), np.array(faces, dtype=np.int64)


def random_mesh(rng: np.random.Generator, n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """A jittered icosphere (irregular edge lengths) with about ``n`` vertices."""
    sub = 1 if n <= 42 else 2 if n <= 162 else 3
    v, f = icosphere(sub, 0.05)
    return v * rng.uniform(0.7, 1.3, size=(v.shape[0], 1)), f


def tiny_demo(*, frames: int = 12, fps: float = 30.0, seed: int = 0, with_labels: bool = True) -> Demo:
    """A minimal valid demo: a sphere "hand" with a 21-joint star skeleton and fingertip contacts.

    The five skeleton fingers radiate from the wrist in the upper hemisphere; contacts sit on
    the surface near the thumb, index and middle tips, the thumb pressing twice as hard.
    """
    rng = np.random.default_rng(seed)
    verts, faces = icosphere(2, 0.05)
    dirs = np.array([[1.0, -0.6, 0.8], [0.6, 0.3, 1.0], [0.0, 0.5, 1.0], [-0.6, 0.3, 1.0], [-1.0, -0.2, 0.8]])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    joints0 = [np.zeros(3)]
    parents = [-1]
    jfinger = [-1]
    for r in range(5):
        for k in range(4):
            joints0.append(dirs[r] * 0.05 * (k + 1) / 4.0)
            parents.append(0 if k == 0 else len(joints0) - 2)
            jfinger.append(-1 if k == 0 else r)
    joints0 = np.array(joints0)
    tips = np.array([4, 8, 12, 16, 20])
    T = frames
    offsets = np.linspace(0, 0.01, T)[:, None] * np.array([0.0, 0.0, 1.0])
    hand_vertices = verts[None] + offsets[:, None]
    joints = joints0[None] + offsets[:, None]
    wrist = np.zeros((T, 7))
    wrist[:, :3] = offsets
    wrist[:, 3] = 1.0
    cframe, cpoint, cforce = [], [], []
    for t in range(T // 3, T):
        for r, mag in ((0, 2.0), (1, 1.0), (2, 1.0)):
            p = hand_vertices[t][np.argmax(verts @ dirs[r])] + rng.normal(0, 1e-4, 3)
            cframe.append(t)
            cpoint.append(p)
            cforce.append(-dirs[r] * mag)
    labels = None
    if with_labels:
        cos = (verts / np.linalg.norm(verts, axis=1, keepdims=True)) @ dirs.T
        labels = np.where(cos.max(axis=1) > 0.8, np.argmax(cos, axis=1), -1)
    return Demo(
        fps=fps, hand_faces=faces, hand_vertices=hand_vertices, joints=joints,
        joint_parents=np.array(parents), joint_finger=np.array(jfinger), fingertip_joints=tips,
        wrist_pose=wrist, contact_frame=np.array(cframe, dtype=np.int64), contact_point=np.array(cpoint),
        contact_force=np.array(cforce), vertex_finger=labels, task="tiny",
    )
