"""A seeded generator of a human right-hand template mesh with a 21-joint skeleton.

The hand is an implicit surface: tapered capsules for the phalanges and the thumb metacarpal,
a rounded box for the palm and a capsule for the thenar eminence. Each finger is smoothly blended
into the palm (consecutive phalanges blend too) and the fingers are joined with a hard minimum,
so neighbouring fingers never web together beyond the knuckles. The surface is polygonised by
:func:`~softact.synth.marching.marching_tetrahedra` (watertight by construction), reduced by
topology-preserving edge collapse to the requested vertex count, Taubin-smoothed and projected
back onto the implicit surface. Finger labels come from the nearest primitive; skinning weights
blend the segment frames of the nearest primitive and its kinematic neighbours.

See ``docs/hand-template.md`` for the proportions and the file keys.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from softact.config import require
from softact.synth.marching import marching_tetrahedra
from softact.synth.meshops import decimate, largest_component, mesh_topology, taubin_smooth
from softact.synth.skeleton import (
    FINGERTIP_JOINTS,
    JOINT_FINGER,
    JOINT_PARENTS,
    NUM_JOINTS,
    Skeleton,
)

log = logging.getLogger(__name__)

HAND_FORMAT = "softact-hand/1"


@dataclass(kw_only=True, frozen=True)
class HandShapeConfig:
    """Shape and resolution of a generated hand (defaults: an adult right hand, ~18.7 cm)."""

    num_vertices: int = 3000
    """Target vertex count of the output mesh (the result is within a few vertices of it)."""
    scale: float = 1.0
    """Uniform scale of all lengths and radii (1 → 18.7 cm wrist joint to middle fingertip)."""
    finger_radius_scale: float = 1.0
    """Multiplier on finger and thumb radii (>1 gives fat fingers, used for the coarse hand)."""
    spread_scale: float = 1.0
    """Multiplier on the rest splay angles between fingers."""
    jitter: float = 0.0
    """Relative standard deviation of random per-segment length/radius variation (0 = canonical)."""
    seed: int = 0
    """Seed of the jitter random generator."""
    grid_spacing: float | None = None
    """Marching grid spacing, m; None picks one from the finger radii."""
    smoothing_iterations: int = 6
    """Taubin λ|μ iterations after decimation."""
    tip_inset: float = 0.001
    """Depth of each tip joint below the fingertip surface along the distal bone, m (coarse
    meshes need more so the joint stays inside the faceted surface)."""

    def __post_init__(self) -> None:
        require(self.num_vertices >= 150, "num_vertices", f"must be ≥ 150, got {self.num_vertices}")
        require(self.num_vertices <= 60000, "num_vertices", f"must be ≤ 60000, got {self.num_vertices}")
        require(0.3 <= self.scale <= 3.0, "scale", f"must be in [0.3, 3], got {self.scale}")
        require(0.5 <= self.finger_radius_scale <= 2.0, "finger_radius_scale", f"must be in [0.5, 2], got {self.finger_radius_scale}")
        require(0.0 <= self.spread_scale <= 3.0, "spread_scale", f"must be in [0, 3], got {self.spread_scale}")
        require(0.0 <= self.jitter <= 0.1, "jitter", f"must be in [0, 0.1], got {self.jitter}")
        require(self.grid_spacing is None or 0.0005 <= self.grid_spacing <= 0.01, "grid_spacing", "must be None or in [0.5, 10] mm (m units)")
        require(self.smoothing_iterations >= 0, "smoothing_iterations", "must be ≥ 0")
        require(0.0 <= self.tip_inset <= 0.006, "tip_inset", f"must be in [0, 6] mm (m units), got {self.tip_inset}")


SMALL_HAND = HandShapeConfig(num_vertices=340, finger_radius_scale=1.3, spread_scale=1.6, grid_spacing=0.005, tip_inset=0.004)
"""The coarse, fat-fingered test hand shipped as ``meshes/hand_small.npz``."""
TEMPLATE_HAND = HandShapeConfig(num_vertices=3000)
"""The template shipped as ``meshes/hand_template.npz``."""


@dataclass(kw_only=True, eq=False)
class HandTemplate:
    """A hand mesh in its rest pose (hand frame, m) with skeleton, labels and skinning weights."""

    vertices: np.ndarray
    """``(V, 3)`` rest vertices, m."""
    faces: np.ndarray
    """``(F, 3)`` int triangles, counter-clockwise seen from outside."""
    vertex_finger: np.ndarray
    """``(V,)`` int: 0 thumb, 1 index, 2 middle, 3 ring, 4 little, −1 palm."""
    vertex_segment: np.ndarray
    """``(V,)`` int: joint whose segment frame owns the vertex (0 for the palm)."""
    skin_weights: np.ndarray
    """``(V, 21)`` linear-blend-skinning weights over joint segment frames; rows sum to 1."""
    joints: np.ndarray
    """``(21, 3)`` rest joint positions, m."""
    joint_frames: np.ndarray
    """``(21, 3, 3)`` rest segment frames (columns x, y, z)."""
    joint_parents: np.ndarray = field(default_factory=lambda: JOINT_PARENTS.copy())
    """``(21,)`` parent joint, −1 for the wrist."""
    joint_finger: np.ndarray = field(default_factory=lambda: JOINT_FINGER.copy())
    """``(21,)`` finger label of the bone ending at each joint (−1 wrist and palm bones)."""
    fingertip_joints: np.ndarray = field(default_factory=lambda: FINGERTIP_JOINTS.copy())
    """``(5,)`` tip joint of each finger, thumb to little."""
    config: dict = field(default_factory=dict)
    """The :class:`HandShapeConfig` used (as a dict)."""

    @property
    def skeleton(self) -> Skeleton:
        """The rest skeleton."""
        return Skeleton(positions=self.joints, frames=self.joint_frames)

    @property
    def num_vertices(self) -> int:
        """Number of vertices ``V``."""
        return int(len(self.vertices))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the template atomically as a ``softact-hand/1`` ``.npz`` (float32 geometry)."""
        from softact.fileio import save_npz_atomic

        return save_npz_atomic(
            path,
            {
                "format": np.array(HAND_FORMAT),
                "vertices": self.vertices.astype(np.float32),
                "faces": self.faces.astype(np.int32),
                "vertex_finger": self.vertex_finger.astype(np.int8),
                "vertex_segment": self.vertex_segment.astype(np.int8),
                "skin_weights": self.skin_weights.astype(np.float32),
                "joints": self.joints.astype(np.float64),
                "joint_frames": self.joint_frames.astype(np.float64),
                "joint_parents": self.joint_parents.astype(np.int64),
                "joint_finger": self.joint_finger.astype(np.int64),
                "fingertip_joints": self.fingertip_joints.astype(np.int64),
                "config": np.array(json.dumps(self.config, sort_keys=True)),
            },
        )


# ---------------------------------------------------------------------------------------------
# Shape definition
# ---------------------------------------------------------------------------------------------

# Per long finger (index, middle, ring, little): MCP (x, y) in m, rest splay angle (deg, toward
# +x), segment lengths proximal/middle/distal (m, the distal one ends where the pad cap begins),
# radii at MCP, PIP, DIP and tip (m).  Adult proportions (e.g. hand length ≈ 18.7 cm, breadth
# ≈ 8.5 cm at the knuckles).
_LONG_FINGERS = (
    ((-0.026, 0.086), -6.0, (0.041, 0.024, 0.0165), (0.0094, 0.0086, 0.0079, 0.0074)),
    ((-0.006, 0.089), 0.0, (0.045, 0.028, 0.0175), (0.0096, 0.0089, 0.0081, 0.0076)),
    ((0.0135, 0.085), 7.0, (0.042, 0.027, 0.0170), (0.0090, 0.0083, 0.0076, 0.0071)),
    ((0.0315, 0.077), 15.0, (0.032, 0.019, 0.0150), (0.0080, 0.0073, 0.0068, 0.0064)),
)
_THUMB_CMC = np.array([-0.021, 0.019, -0.007])
_THUMB_DIR = np.array([-0.60, 0.74, -0.30])
_THUMB_PALMAR = np.array([0.55, 0.20, -0.81])
_THUMB_LENGTHS = (0.044, 0.031, 0.0205)
_THUMB_RADII = (0.0118, 0.0104, 0.0094, 0.0086)
_PALM_CENTER = np.array([0.002, 0.042, 0.0])
_PALM_HALF = np.array([0.037, 0.043, 0.0125])
_PALM_ROUND = 0.011
_BLEND_PALM = 0.008
_BLEND_SEGMENT = 0.003


@dataclass(frozen=True, eq=False)
class _Capsule:
    a: np.ndarray
    b: np.ndarray
    ra: float
    rb: float
    label: int
    segment_joint: int


@dataclass(frozen=True, eq=False)
class HandShape:
    """Implicit description of the hand: primitives plus the rest skeleton."""

    skeleton: Skeleton
    capsules: tuple
    thenar: _Capsule
    palm_center: np.ndarray
    palm_half: np.ndarray
    palm_round: float
    blend_palm: float
    blend_segment: float

    @property
    def primitive_labels(self) -> np.ndarray:
        """Finger label of each primitive: palm, thenar, then the capsules."""
        return np.array([-1, -1] + [c.label for c in self.capsules], dtype=np.int64)

    @property
    def primitive_joints(self) -> np.ndarray:
        """Segment joint of each primitive: palm, thenar, then the capsules."""
        return np.array([0, 0] + [c.segment_joint for c in self.capsules], dtype=np.int64)

    def primitive_distances(self, p: np.ndarray) -> np.ndarray:
        """Approximate signed distance of points ``(n, 3)`` to every primitive → ``(n, P)``."""
        p = np.asarray(p, dtype=np.float64)
        cols = [_rounded_box(p, self.palm_center, self.palm_half, self.palm_round), _capsule(p, self.thenar)]
        cols += [_capsule(p, c) for c in self.capsules]
        return np.stack(cols, axis=1)

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """Approximate signed distance to the hand surface (negative inside), m, for ``(n, 3)``."""
        d = self.primitive_distances(p)
        palm = _smin(d[:, 0], d[:, 1], self.blend_palm)
        labels = self.primitive_labels
        out = palm
        for finger in range(5):
            cols = np.flatnonzero(labels == finger)
            chain = d[:, cols[0]]
            for c in cols[1:]:
                chain = _smin(chain, d[:, c], self.blend_segment)
            out = np.minimum(out, _smin(palm, chain, self.blend_palm))
        return out

    def project(self, p: np.ndarray, iterations: int = 3) -> np.ndarray:
        """Move points onto the zero level set by Newton steps along the numerical gradient."""
        x = np.asarray(p, dtype=np.float64).copy()
        h = 1e-5
        for _ in range(iterations):
            f = self.sdf(x)
            grad = np.stack(
                [(self.sdf(x + h * e) - self.sdf(x - h * e)) / (2 * h) for e in np.eye(3)], axis=1
            )
            g2 = np.maximum(np.sum(grad * grad, axis=1), 1e-12)
            x = x - (f / g2)[:, None] * grad
        return x


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum with blend radius ``k`` (m)."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _capsule(p: np.ndarray, c: _Capsule) -> np.ndarray:
    ab = c.b - c.a
    t = np.clip(((p - c.a) @ ab) / float(ab @ ab), 0.0, 1.0)
    closest = c.a + t[:, None] * ab
    return np.linalg.norm(p - closest, axis=1) - (c.ra + (c.rb - c.ra) * t)


def _rounded_box(p: np.ndarray, center: np.ndarray, half: np.ndarray, r: float) -> np.ndarray:
    q = np.abs(p - center) - (half - r)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside - r


def _frame(y: np.ndarray, z_hint: np.ndarray) -> np.ndarray:
    y = y / np.linalg.norm(y)
    z = z_hint - (z_hint @ y) * y
    z = z / np.linalg.norm(z)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1)


def build_shape(cfg: HandShapeConfig) -> HandShape:
    """Skeleton and implicit primitives of the hand described by ``cfg`` (hand frame, m)."""
    rng = np.random.default_rng(cfg.seed)

    def jit(n: int) -> np.ndarray:
        return 1.0 + cfg.jitter * rng.standard_normal(n) if cfg.jitter > 0 else np.ones(n)

    s, rs = cfg.scale, cfg.finger_radius_scale
    pos = np.zeros((NUM_JOINTS, 3))
    frames = np.zeros((NUM_JOINTS, 3, 3))
    frames[0] = np.eye(3)
    capsules: list[_Capsule] = []
    # Thumb: CMC → MCP → IP → tip.
    tdir = _THUMB_DIR / np.linalg.norm(_THUMB_DIR)
    tframe = _frame(tdir, -_THUMB_PALMAR)
    lengths = np.array(_THUMB_LENGTHS) * s * jit(3)
    radii = np.array(_THUMB_RADII) * s * rs * jit(4)
    pos[1] = _THUMB_CMC * s
    for k in range(3):
        frames[1 + k] = tframe
        pos[2 + k] = pos[1 + k] + lengths[k] * tdir
    capsules += [_Capsule(pos[1 + k].copy(), pos[2 + k].copy(), radii[k], radii[k + 1], 0, 1 + k) for k in range(3)]
    pos[4] = pos[4] + (radii[3] - cfg.tip_inset * s) * tdir
    frames[4] = tframe
    # Long fingers.
    for f, (mcp, splay, seg, rad) in enumerate(_LONG_FINGERS, start=1):
        base = 1 + 4 * f
        ang = np.deg2rad(splay * cfg.spread_scale)
        d = np.array([np.sin(ang), np.cos(ang), 0.0])
        fr = _frame(d, np.array([0.0, 0.0, 1.0]))
        lengths = np.array(seg) * s * jit(3)
        radii = np.array(rad) * s * rs * jit(4)
        pos[base] = np.array([mcp[0], mcp[1], 0.0]) * s
        if cfg.spread_scale > 1.0:
            # Spread the knuckles apart too so fat fingers stay separate.
            pos[base, 0] += (cfg.spread_scale - 1.0) * 0.25 * (mcp[0] - _LONG_FINGERS[1][0][0]) * s
        for k in range(3):
            frames[base + k] = fr
            pos[base + k + 1] = pos[base + k] + lengths[k] * d
        capsules += [_Capsule(pos[base + k].copy(), pos[base + k + 1].copy(), radii[k], radii[k + 1], f, base + k) for k in range(3)]
        pos[base + 3] = pos[base + 3] + (radii[3] - cfg.tip_inset * s) * d
        frames[base + 3] = fr
    palm_half = _PALM_HALF * s * jit(3)
    if cfg.spread_scale > 1.0:
        palm_half = palm_half * np.array([1.0 + 0.25 * (cfg.spread_scale - 1.0), 1.0, 1.0])
    palm_half = palm_half * np.array([1.0, 1.0, max(1.0, 0.5 + 0.5 * rs)])
    thenar = _Capsule(
        np.array([-0.010, 0.014, -0.004]) * s, pos[1] + 0.55 * (pos[2] - pos[1]), 0.014 * s * rs, 0.0125 * s * rs, -1, 0
    )
    return HandShape(
        skeleton=Skeleton(positions=pos, frames=frames),
        capsules=tuple(capsules),
        thenar=thenar,
        palm_center=_PALM_CENTER * s,
        palm_half=palm_half,
        palm_round=_PALM_ROUND * s,
        blend_palm=_BLEND_PALM * s,
        blend_segment=_BLEND_SEGMENT * s,
    )


# Primitive adjacency for skinning: palm(0), thenar(1), capsules from index 2 (thumb 2,3,4;
# index 5,6,7; middle 8,9,10; ring 11,12,13; little 14,15,16).
def _primitive_neighbours(num_primitives: int) -> list[set[int]]:
    nb: list[set[int]] = [set() for _ in range(num_primitives)]

    def link(i: int, j: int) -> None:
        nb[i].add(j)
        nb[j].add(i)

    link(0, 1)
    for f in range(5):
        first = 2 + 3 * f
        link(0, first)
        link(first, first + 1)
        link(first + 1, first + 2)
    link(1, 2)
    return nb


def skinning_weights(
    shape: HandShape, vertices: np.ndarray, sigma: float = 0.002, cutoff: float = 0.01
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finger labels, owning segment joint and LBS weights for rest vertices.

    Each vertex belongs to its nearest primitive; weights are ``exp(−(d_i − d_min)/σ)`` over that
    primitive and its kinematic neighbours (palm ↔ thenar ↔ thumb metacarpal, palm ↔ each
    proximal phalanx, consecutive phalanges), truncated below ``cutoff`` and normalised, so the
    blend zone around a joint is about ``2 σ ln(1/cutoff)`` ≈ 2 cm wide and vertices away from
    the joints move rigidly with their bone.

    Returns:
        ``vertex_finger (V,)``, ``vertex_segment (V,)`` and ``weights (V, 21)``.
    """
    d = shape.primitive_distances(vertices)
    owner = np.argmin(d, axis=1)
    labels = shape.primitive_labels[owner]
    joints = shape.primitive_joints
    nb = _primitive_neighbours(d.shape[1])
    allowed = np.zeros_like(d, dtype=bool)
    for p in range(d.shape[1]):
        rows = owner == p
        allowed[rows, p] = True
        for q in nb[p]:
            allowed[rows, q] = True
    w = np.where(allowed, np.exp(-(d - d.min(axis=1, keepdims=True)) / sigma), 0.0)
    w[w < cutoff] = 0.0
    w /= w.sum(axis=1, keepdims=True)
    weights = np.zeros((len(vertices), NUM_JOINTS))
    for p in range(d.shape[1]):
        weights[:, joints[p]] += w[:, p]
    return labels, joints[owner], weights


def make_hand(cfg: HandShapeConfig | None = None) -> HandTemplate:
    """Generate a watertight, single-component right-hand template (deterministic for a config).

    Args:
        cfg: Shape, resolution and seed; :data:`TEMPLATE_HAND` if None.

    Returns:
        The template in its rest pose (hand frame, m).

    Raises:
        RuntimeError: If the generated mesh fails the watertightness checks (a bug, not bad input).
    """
    cfg = cfg or TEMPLATE_HAND
    shape = build_shape(cfg)
    r_min = min(min(c.ra, c.rb) for c in shape.capsules)
    if cfg.grid_spacing is not None:
        h = cfg.grid_spacing
    else:  # fine enough to resolve the fingers, about 3-4x the target vertex count before decimation
        h = float(np.clip(0.005 * cfg.scale * np.sqrt(3000.0 / cfg.num_vertices), 0.0008 * cfg.scale, 0.42 * r_min))
    lo = shape.skeleton.positions.min(axis=0) - 0.03 * cfg.scale
    hi = shape.skeleton.positions.max(axis=0) + 0.03 * cfg.scale
    n = np.ceil((hi - lo) / h).astype(int) + 1
    gx, gy, gz = (lo[i] + h * np.arange(n[i]) for i in range(3))
    grid = np.stack(np.meshgrid(gx, gy, gz, indexing="ij"), axis=-1).reshape(-1, 3)
    values = shape.sdf(grid).reshape(*n)
    values[values == 0.0] = 1e-12
    verts, faces = marching_tetrahedra(values, lo, h)
    verts, faces = largest_component(verts, faces)
    log.info("marching tetrahedra: h=%.2f mm, %d vertices, %d faces", h * 1e3, len(verts), len(faces))
    verts = shape.project(verts)
    # Keep one vertex at each fingertip apex so coarse meshes keep the full finger length.
    apex = np.array([c.b + c.rb * (c.b - c.a) / np.linalg.norm(c.b - c.a) for c in shape.capsules[2::3]])
    locked = np.array([int(np.argmin(np.linalg.norm(verts - p, axis=1))) for p in apex])
    verts[locked] = shape.project(apex)
    if len(verts) > cfg.num_vertices:
        verts, faces = decimate(verts, faces, cfg.num_vertices, locked=locked)
        locked = np.array([int(np.argmin(np.linalg.norm(verts - p, axis=1))) for p in shape.project(apex)])
    if cfg.smoothing_iterations:
        smooth = taubin_smooth(verts, faces, cfg.smoothing_iterations)
        smooth[locked] = verts[locked]
        verts = shape.project(smooth)
    topo = mesh_topology(verts, faces)
    if not topo.is_watertight_sphere:
        raise RuntimeError(f"generated hand mesh is not a watertight genus-0 surface: {topo}")
    labels, segment, weights = skinning_weights(shape, verts)
    return HandTemplate(
        vertices=verts,
        faces=faces,
        vertex_finger=labels,
        vertex_segment=segment,
        skin_weights=weights,
        joints=shape.skeleton.positions.copy(),
        joint_frames=shape.skeleton.frames.copy(),
        config=dataclasses.asdict(cfg),
    )


def _normalised(w: np.ndarray) -> np.ndarray:
    """Rows rescaled to sum to exactly 1 (float32 storage leaves ~1e-8 errors)."""
    return w / w.sum(axis=1, keepdims=True)


def load_hand(path: str | os.PathLike[str]) -> HandTemplate:
    """Read a ``softact-hand/1`` file written by :meth:`HandTemplate.save`.

    Raises:
        InputError: Unreadable file, wrong format tag, a missing key or a wrong shape (named).
    """
    from softact.errors import InputError

    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError as exc:
        raise InputError(f"{p}: no such hand file") from exc
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{p}: cannot read as a {HAND_FORMAT} .npz archive ({exc})") from exc
    if "format" not in arrays or str(arrays["format"]) != HAND_FORMAT:
        raise InputError(f"{p}: key 'format': expected '{HAND_FORMAT}', got {arrays.get('format')!r}")
    shapes = {
        "vertices": (None, 3), "faces": (None, 3), "vertex_finger": (None,), "vertex_segment": (None,),
        "skin_weights": (None, NUM_JOINTS), "joints": (NUM_JOINTS, 3), "joint_frames": (NUM_JOINTS, 3, 3),
        "joint_parents": (NUM_JOINTS,), "joint_finger": (NUM_JOINTS,), "fingertip_joints": (5,),
    }
    for key, shp in shapes.items():
        if key not in arrays:
            raise InputError(f"{p}: missing key '{key}' (format {HAND_FORMAT}, see docs/hand-template.md)")
        a = arrays[key]
        if a.ndim != len(shp) or any(w is not None and w != g for w, g in zip(shp, a.shape)):
            raise InputError(f"{p}: key '{key}': expected shape {shp}, got {a.shape}")
    nv = len(arrays["vertices"])
    for key in ("vertex_finger", "vertex_segment", "skin_weights"):
        if len(arrays[key]) != nv:
            raise InputError(f"{p}: key '{key}': expected {nv} rows (one per vertex), got {len(arrays[key])}")
    w = arrays["skin_weights"].astype(np.float64)
    if not np.all(np.isfinite(w)) or w.min() < 0 or np.any(w.sum(axis=1) <= 0):
        raise InputError(f"{p}: key 'skin_weights': expected finite non-negative weights with positive row sums")
    vf = arrays["vertex_finger"].astype(np.int64)
    if vf.size and (vf.min() < -1 or vf.max() > 4):
        raise InputError(f"{p}: key 'vertex_finger': expected labels in [-1, 4] (−1 palm, 0 thumb .. 4 little)")
    faces = arrays["faces"].astype(np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= nv):
        raise InputError(f"{p}: key 'faces': vertex index out of range [0, {nv - 1}]")
    return HandTemplate(
        vertices=arrays["vertices"].astype(np.float64),
        faces=faces,
        vertex_finger=arrays["vertex_finger"].astype(np.int64),
        vertex_segment=arrays["vertex_segment"].astype(np.int64),
        skin_weights=_normalised(arrays["skin_weights"].astype(np.float64)),
        joints=arrays["joints"].astype(np.float64),
        joint_frames=arrays["joint_frames"].astype(np.float64),
        joint_parents=arrays["joint_parents"].astype(np.int64),
        joint_finger=arrays["joint_finger"].astype(np.int64),
        fingertip_joints=arrays["fingertip_joints"].astype(np.int64),
        config=json.loads(str(arrays["config"])) if "config" in arrays else {},
    )
