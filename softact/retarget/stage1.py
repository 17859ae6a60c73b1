"""Stage 1: offline force-balanced finger assignment (paper Appendix C).

1. Per-finger loads ``F_r = Σ_t Σ_{v∈R_r} h_v^t`` with the geodesic heat kernel
   ``h_v^t = Σ_{(c,f)∈C_t} ‖f‖ exp(−λ d_geo(v, c))``. Since the sum is linear in the contacts,
   ``F_r = Σ_c ‖f_c‖ G[u_c, r]`` with ``G[u, r] = Σ_{v∈R_r} exp(−λ d_geo(v, u))``, evaluated once
   per distinct contact vertex ``u`` (one multi-source Dijkstra, cut off where the kernel is
   below ``heat_cutoff``).
2. Allocation ``n_r`` (:func:`softact.retarget.allocation.allocate_fingers`).
3. Workspace-aware matching: fingertip envelopes in the wrist frame, plane fit (normal → EE z),
   then an in-plane similarity (rotation about z, scale, translation) found by Procrustes on
   matched finger centroids, alternating with the Hungarian assignment from several initial
   angles; the final assignment adds ``β`` where the workspaces do not overlap.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from softact.demo import Demo
from softact.geometry import fit_plane, procrustes, quat_to_matrix, rotation_between
from softact.hands.base import SoftHandModel
from softact.retarget.allocation import allocate_fingers
from softact.retarget.config import Stage1Config
from softact.retarget.surface import HandSurface

log = logging.getLogger(__name__)
NUM_HUMAN_FINGERS = 5


def finger_loads(demo: Demo, surface: HandSurface, *, heat_decay: float, heat_cutoff: float = 1e-4) -> np.ndarray:
    """Per-finger contact loads ``F_r`` (N summed over frames and vertices), ``(5,)``."""
    loads = np.zeros(NUM_HUMAN_FINGERS)
    if demo.contact_frame.size == 0:
        return loads
    uniq, inverse = np.unique(surface.contact_vertex, return_inverse=True)
    limit = -np.log(heat_cutoff) / heat_decay
    dist = surface.geodesics.distances(uniq, limit=limit)  # (U, V), inf beyond the cutoff
    kernel = np.exp(-heat_decay * dist)
    onehot = np.zeros((surface.vertex_finger.shape[0], NUM_HUMAN_FINGERS))
    fingers = surface.vertex_finger >= 0
    onehot[np.flatnonzero(fingers), surface.vertex_finger[fingers]] = 1.0
    g = kernel @ onehot  # (U, 5)
    magnitude = np.linalg.norm(demo.contact_force, axis=1)
    per_vertex = np.bincount(inverse, weights=magnitude, minlength=uniq.size)
    loads = per_vertex @ g
    return loads


def heat_values(demo: Demo, surface: HandSurface, frame: int, *, heat_decay: float) -> np.ndarray:
    """Heat ``h_v^t`` of every vertex at one frame, ``(V,)`` (for plots and tests)."""
    mask = demo.contact_frame == frame
    if not np.any(mask):
        return np.zeros(surface.geodesics.num_vertices)
    d = surface.geodesics.distances(surface.contact_vertex[mask])
    return np.linalg.norm(demo.contact_force[mask], axis=1) @ np.exp(-heat_decay * d)


def fingertip_envelopes(demo: Demo) -> np.ndarray:
    """Skeleton fingertip trajectories in the wrist (human end-effector) frame, ``(T, 5, 3)``, m."""
    rot = quat_to_matrix(demo.wrist_pose[:, 3:])  # (T, 3, 3)
    tips = demo.joints[:, demo.fingertip_joints]  # (T, 5, 3)
    return np.einsum("tji,tkj->tki", rot, tips - demo.wrist_pose[:, None, :3])


@dataclass(frozen=True)
class Alignment:
    """Similarity map from the wrist frame to the robot EE frame: ``x = s R p + t``.

    Attributes:
        scale: ``s``. rotation: ``R (3, 3)``. translation: ``t (3,)``, m.
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map ``(..., 3)`` wrist-frame points to the EE frame."""
        return self.scale * points @ self.rotation.T + self.translation


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _similarity_about_z(human: np.ndarray, robot: np.ndarray, *, scale: bool) -> tuple[float, np.ndarray, np.ndarray]:
    """Rotation about z, scale and translation taking matched ``human`` (n, 3) to ``robot`` (n, 3)."""
    if human.shape[0] >= 2 and np.ptp(human[:, :2], axis=0).max() > 1e-9:
        s, r2, t2 = procrustes(human[:, :2], robot[:, :2], scale=scale)
    else:
        s, r2, t2 = 1.0, np.eye(2), robot[:, :2].mean(0) - human[:, :2].mean(0)
    rot = np.eye(3)
    rot[:2, :2] = r2
    tz = float(robot[:, 2].mean() - s * human[:, 2].mean())
    return s, rot, np.array([t2[0], t2[1], tz])


def align_and_match(
    envelopes: np.ndarray,
    slots: np.ndarray,
    robot_centroids: np.ndarray,
    *,
    scale: bool = True,
    angles: int = 24,
    iterations: int = 10,
) -> tuple[Alignment, np.ndarray, float]:
    """Find the wrist→EE alignment and the finger assignment by distance between centroids.

    Args:
        envelopes: ``(T, 5, 3)`` fingertip trajectories in the wrist frame, m.
        slots: ``(S,)`` human finger of each assignable slot (finger r repeated n_r times), S ≥ N_f.
        robot_centroids: ``(N_f, 3)`` robot workspace centroids μ_i, EE frame, m.
        scale: Estimate a scale.
        angles: Initial in-plane rotations tried.
        iterations: Maximum Procrustes/Hungarian rounds per initial angle.

    Returns:
        ``(alignment, slot index per robot finger (N_f,), total distance cost)``.
    """
    pts = envelopes.reshape(-1, 3)
    centroid, normal = fit_plane(pts)
    if np.dot(normal, centroid) < 0:  # fingertips lie on the +z side of the wrist, like the robot's
        normal = -normal
    r_plane = rotation_between(normal, np.array([0.0, 0.0, 1.0]))
    mu_h = envelopes.mean(axis=0)  # (5, 3)
    q = (mu_h - centroid) @ r_plane.T  # plane frame, centred
    robot_mean = robot_centroids.mean(0)
    spread_r = np.sqrt(np.mean(np.sum((robot_centroids[:, :2] - robot_mean[:2]) ** 2, axis=1)))
    spread_h = np.sqrt(np.mean(np.sum(q[slots][:, :2] ** 2, axis=1)))
    s0 = spread_r / spread_h if scale and spread_h > 1e-9 and spread_r > 1e-9 else 1.0
    def hungarian(s: float, rot: np.ndarray, t: np.ndarray) -> np.ndarray:
        mapped = s * q @ rot.T + t
        cost = np.linalg.norm(robot_centroids[:, None, :] - mapped[slots][None, :, :], axis=-1)
        rows, cols = linear_sum_assignment(cost)
        return cols[np.argsort(rows)]

    # After the first round, a round's outcome depends on the current assignment only (the
    # similarity is refit to it), so rounds reached again from another initial angle are looked up.
    fits: dict[bytes, tuple[float, np.ndarray, np.ndarray]] = {}
    successors: dict[bytes, np.ndarray] = {}

    def fit(assign: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        key = assign.tobytes()
        if key not in fits:
            fits[key] = _similarity_about_z(q[slots[assign]], robot_centroids, scale=scale)
        return fits[key]

    def successor(assign: np.ndarray) -> np.ndarray:
        key = assign.tobytes()
        if key not in successors:
            successors[key] = hungarian(*fit(assign))
        return successors[key]

    best: tuple[float, Alignment, np.ndarray] | None = None
    for k in range(angles):
        rot0 = _rot_z(2.0 * np.pi * k / angles)
        assign = hungarian(s0, rot0, np.array([robot_mean[0], robot_mean[1], robot_mean[2] - s0 * q[:, 2].mean()]))
        for _ in range(iterations - 1):  # alternate Procrustes and Hungarian until the assignment repeats
            nxt = successor(assign)
            if np.array_equal(nxt, assign):
                break
            assign = nxt
        s, rot, t = fit(assign)
        mapped = s * q @ rot.T + t
        total = float(np.linalg.norm(robot_centroids - mapped[slots[assign]], axis=1).sum())
        if best is None or total < best[0] - 1e-12:
            rotation = rot @ r_plane
            best = (total, Alignment(s, rotation, t - s * rotation @ centroid), assign.copy())
    assert best is not None
    return best[1], best[2], best[0]


def workspace_overlap(
    aligned_envelopes: np.ndarray, samples: np.ndarray, *, radius: float, min_fraction: float
) -> np.ndarray:
    """Overlap test ``W_i ∩ W_r ≠ ∅`` for every robot finger i and human finger r.

    ``W_i`` is the set of sampled fingertip positions; finger r's envelope overlaps it when at
    least ``min_fraction`` of its aligned trajectory points lie within ``radius`` of a sample.

    Args:
        aligned_envelopes: ``(T, 5, 3)`` in the EE frame.
        samples: ``(N_f, n, 3)`` workspace samples.

    Returns:
        ``(N_f, 5)`` bool.
    """
    stride = max(1, aligned_envelopes.shape[0] // 128)
    env = aligned_envelopes[::stride]
    out = np.zeros((samples.shape[0], env.shape[1]), dtype=bool)
    for i in range(samples.shape[0]):
        tree = cKDTree(samples[i])
        d, _ = tree.query(env.reshape(-1, 3), distance_upper_bound=radius)
        inside = np.isfinite(d).reshape(env.shape[:2])
        out[i] = inside.mean(axis=0) >= min_fraction
    return out


@dataclass(frozen=True)
class Stage1Result:
    """Output of Stage 1.

    Attributes:
        loads: ``(5,)`` per-finger loads F_r. allocation: ``(5,)`` robot fingers per human finger.
        mapping: ``(N_f,)`` human finger π(i) tracked by robot finger i.
        alignment: wrist → EE similarity. overlap: ``(N_f, 5)`` workspace overlap.
        workspace_centroids: ``(N_f, 3)`` μ_i. envelopes: ``(T, 5, 3)`` wrist-frame fingertips.
        match_cost: total assignment cost (m).
    """

    loads: np.ndarray
    allocation: np.ndarray
    mapping: np.ndarray
    alignment: Alignment
    overlap: np.ndarray
    workspace_centroids: np.ndarray
    envelopes: np.ndarray
    match_cost: float


def run_stage1(
    demo: Demo, surface: HandSurface, hand: SoftHandModel, config: Stage1Config, *, method: str, rng: np.random.Generator
) -> Stage1Result:
    """Loads → allocation → workspace-aware matching for one demo.

    ``method="kinematic"`` skips force attribution: each robot finger takes a distinct human
    finger (while N_f ≤ 5) chosen by workspace geometry alone.
    """
    loads = finger_loads(demo, surface, heat_decay=config.heat_decay, heat_cutoff=config.heat_cutoff)
    nf = hand.num_fingers
    if method == "kinematic":
        allocation = np.zeros(NUM_HUMAN_FINGERS, dtype=np.int64)
        slots = np.tile(np.arange(NUM_HUMAN_FINGERS), -(-nf // NUM_HUMAN_FINGERS))
    else:
        alloc_loads = loads if config.allocation == "force" else np.ones(NUM_HUMAN_FINGERS)
        allocation = allocate_fingers(alloc_loads, nf)
        slots = np.repeat(np.arange(NUM_HUMAN_FINGERS), allocation)
    samples = hand.sample_workspace(config.workspace_samples, rng)
    centroids = samples.mean(axis=1)
    envelopes = fingertip_envelopes(demo)
    alignment, _, _ = align_and_match(
        envelopes, slots, centroids, scale=config.alignment_scale, angles=config.alignment_angles,
        iterations=config.alignment_iterations,
    )
    aligned = alignment.apply(envelopes)
    overlap = workspace_overlap(aligned, samples, radius=config.overlap_radius, min_fraction=config.overlap_min_fraction)
    mu_h = aligned.mean(axis=0)
    cost = np.linalg.norm(centroids[:, None, :] - mu_h[None], axis=-1) + config.mismatch_penalty * (~overlap)
    mapping, total = assign_fingers(cost, slots)
    if method == "kinematic":
        allocation = np.bincount(mapping, minlength=NUM_HUMAN_FINGERS).astype(np.int64)
    log.info("stage 1: loads %s allocation %s mapping %s", np.round(loads, 2), allocation, mapping)
    return Stage1Result(loads, allocation, mapping, alignment, overlap, centroids, envelopes, total)


def assign_fingers(cost: np.ndarray, slots: np.ndarray) -> tuple[np.ndarray, float]:
    """Minimum-cost assignment of robot fingers to human-finger slots (Hungarian).

    Args:
        cost: ``(N_f, 5)`` cost C_ir of robot finger i tracking human finger r.
        slots: ``(S,)`` human finger of each slot (finger r appears n_r times), S ≥ N_f.

    Returns:
        ``(mapping (N_f,) human finger per robot finger, total cost)``; every human finger r
        receives at most as many robot fingers as it has slots (exactly n_r when S = N_f).
    """
    expanded = cost[:, slots]
    rows, cols = linear_sum_assignment(expanded)
    mapping = slots[cols[np.argsort(rows)]]
    return mapping, float(expanded[rows, cols].sum())
