"""The ``softact-demo/1`` virtual human demonstration format (see ``docs/demo-format.md``).

A demo is an ``.npz`` archive in SI units, world frame, z up. :func:`load_demo` checks every key,
dtype, shape, finiteness and index range; a failure raises :class:`~softact.errors.InputError`
naming the file, the key and what was expected. :func:`save_demo` validates, then writes
atomically.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softact.errors import InputError
from softact.fileio import save_npz_atomic

FORMAT = "softact-demo/1"
FINGER_NAMES = ("thumb", "index", "middle", "ring", "little")
"""Finger labels 0..4; −1 marks palm/wrist."""

HAND_EXTENT_RANGE = (0.03, 1.0)
"""Plausible size of a hand, m: the largest side of the axis-aligned bounding box of
``hand_vertices`` (and of ``joints``) in every frame must lie in this range. A human hand is
about 0.2 m; the shipped demos span 0.11–0.19 m. Catches positions in mm (×1000) or cm (×100)."""
OBJECT_EXTENT_MAX = 2.0
"""Largest plausible side of the ``object_vertices`` bounding box, m (catches an object in mm)."""
OBJECT_HAND_DISTANCE_MAX = 1.0
"""Farthest plausible gap between the object and the hand in any frame, m: the ``object_pose``
position, less the object mesh's radius about its origin (0 without ``object_vertices``), from
the bounding box of that frame's ``hand_vertices`` (the shipped demos: at most 0.1 m). Catches an
object pose in mm with the hand in m."""
WRIST_ROOT_DISTANCE_MAX = 0.05
"""Farthest plausible distance of the ``wrist_pose`` position from the skeleton root (the joint
whose parent is −1) in any frame, m (the shipped demos: below 1e-8 m). Catches a wrist in mm."""
CONTACT_DISTANCE_MAX = 0.02
"""A contact point farther than this from its frame's hand surface is implausible, m: a warning
names how many and how far; an error if no contact is this close."""

log = logging.getLogger(__name__)


@dataclass(kw_only=True, eq=False)
class Demo:
    """A virtual human demonstration. Shapes: T frames, V hand vertices, F faces, J joints, K contacts."""

    fps: float
    """Frame rate, 1/s."""
    hand_faces: np.ndarray
    """``(F, 3)`` int: vertex indices of each triangle (fixed topology)."""
    hand_vertices: np.ndarray
    """``(T, V, 3)`` float: hand surface vertices per frame, m."""
    joints: np.ndarray
    """``(T, J, 3)`` float: skeleton joint positions, m."""
    joint_parents: np.ndarray
    """``(J,)`` int: parent joint index, −1 for the root."""
    joint_finger: np.ndarray
    """``(J,)`` int: finger label (0..4) of the bone ending at the joint, −1 for wrist/palm."""
    fingertip_joints: np.ndarray
    """``(5,)`` int: joint index of each fingertip, thumb to little."""
    wrist_pose: np.ndarray
    """``(T, 7)`` float: wrist position (m) and unit quaternion (w, x, y, z)."""
    contact_frame: np.ndarray
    """``(K,)`` int: frame index of each contact."""
    contact_point: np.ndarray
    """``(K, 3)`` float: contact location on the hand surface, m."""
    contact_force: np.ndarray
    """``(K, 3)`` float: force applied to the hand at the contact, N."""
    vertex_finger: np.ndarray | None = None
    """``(V,)`` int or None: finger label per vertex (0..4, −1 palm)."""
    object_pose: np.ndarray | None = None
    """``(T, 7)`` float or None: object position (m) and unit quaternion (w, x, y, z)."""
    object_vertices: np.ndarray | None = None
    """``(Vo, 3)`` float or None: object mesh in its own frame, m."""
    object_faces: np.ndarray | None = None
    """``(Fo, 3)`` int or None: object triangles."""
    task: str | None = None
    """Free-text task name (e.g. ``"power_grasp_cylinder"``)."""
    extras: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    """Further keys found in the file. Two are interpreted by the retargeter and checked by
    :func:`validate_arrays`: ``contact_normal`` ``(K, 3)`` float, the object's outward normal at each
    contact (non-zero; need not be unit), and ``contact_vertex`` ``(K,)`` int, the hand vertex of
    each contact (in ``[0, V)``). The rest are kept, not interpreted (e.g. ``object_mass``)."""

    @property
    def num_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.hand_vertices.shape[0])

    @property
    def num_vertices(self) -> int:
        """Number of hand vertices ``V``."""
        return int(self.hand_vertices.shape[1])

    @property
    def duration(self) -> float:
        """Length of the demo, s."""
        return self.num_frames / self.fps

    def contacts_at(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Contact points ``(k, 3)`` and forces ``(k, 3)`` of one frame."""
        mask = self.contact_frame == frame
        return self.contact_point[mask], self.contact_force[mask]

    def to_arrays(self) -> dict[str, Any]:
        """The archive contents, ready for :func:`save_demo`."""
        out: dict[str, Any] = {"format": np.array(FORMAT), "fps": np.array(float(self.fps))}
        for f in dataclasses.fields(self):
            if f.name in ("fps", "extras"):
                continue
            value = getattr(self, f.name)
            if value is None:
                continue
            out[f.name] = np.array(value) if f.name == "task" else value
        out.update(self.extras)
        return out


_INT_KEYS = ("hand_faces", "joint_parents", "joint_finger", "fingertip_joints", "contact_frame", "vertex_finger", "object_faces")
_REQUIRED = (
    "format", "fps", "hand_faces", "hand_vertices", "joints", "joint_parents", "joint_finger",
    "fingertip_joints", "wrist_pose", "contact_frame", "contact_point", "contact_force",
)


class _Checker:
    """Collects the archive and raises errors that name the file and key."""

    def __init__(self, arrays: dict[str, np.ndarray], source: str) -> None:
        self.arrays = arrays
        self.source = source

    def fail(self, key: str, message: str) -> None:
        raise InputError(f"{self.source}: key '{key}': {message}")

    def get(self, key: str, shape: tuple[int | str | None, ...], kind: str, *, sizes: dict[str, int]) -> np.ndarray:
        """Fetch ``key`` checking dtype kind ('int' or 'float'), rank and named sizes."""
        a = self.arrays[key]
        spec = "[" + ",".join(str(s) for s in shape) + "]"
        if kind == "int":
            if a.dtype.kind not in "iu":
                self.fail(key, f"expected integer array {spec}, got dtype {a.dtype}")
        elif a.dtype.kind not in "fiu" or a.dtype.kind == "b":
            self.fail(key, f"expected float array {spec}, got dtype {a.dtype}")
        if a.ndim != len(shape):
            self.fail(key, f"expected shape {spec}, got {list(a.shape)}")
        for dim, (want, got) in enumerate(zip(shape, a.shape)):
            if isinstance(want, int) and want != got:
                self.fail(key, f"expected shape {spec}, got {list(a.shape)} (axis {dim} must be {want})")
            if isinstance(want, str):
                if want in sizes and sizes[want] != got:
                    self.fail(key, f"expected shape {spec} with {want}={sizes[want]}, got {list(a.shape)}")
                sizes.setdefault(want, got)
        if kind == "float":
            a = a.astype(np.float64)
            if not np.all(np.isfinite(a)):
                bad = np.argwhere(~np.isfinite(a))[0].tolist()
                self.fail(key, f"non-finite value (NaN or inf) at index {bad}")
        else:
            a = a.astype(np.int64)
        return a

    def index_range(self, key: str, a: np.ndarray, lo: int, hi: int, what: str) -> None:
        if a.size and (a.min() < lo or a.max() >= hi):
            bad = int(a[(a < lo) | (a >= hi)][0])
            self.fail(key, f"index {bad} out of range: expected {what} in [{lo}, {hi - 1}]")


def validate_arrays(arrays: dict[str, np.ndarray], source: str = "<demo>") -> Demo:
    """Check a dict of arrays against ``softact-demo/1`` and build a :class:`Demo`.

    Raises:
        InputError: Naming ``source``, the key and what was expected.
    """
    ck = _Checker(arrays, source)
    for key in _REQUIRED:
        if key not in arrays:
            raise InputError(f"{source}: missing required key '{key}' (format {FORMAT}, see docs/demo-format.md)")
    fmt = arrays["format"]
    if fmt.shape != () or str(fmt) != FORMAT:
        ck.fail("format", f"expected '{FORMAT}', got '{fmt}'")
    if arrays["fps"].shape != () or arrays["fps"].dtype.kind not in "fiu":
        ck.fail("fps", f"expected a scalar frame rate (1/s), got {arrays['fps']!r}")
    fps = float(arrays["fps"])
    if not np.isfinite(fps) or fps <= 0:
        ck.fail("fps", f"expected a positive finite frame rate (1/s), got {fps}")
    n: dict[str, int] = {}
    verts = ck.get("hand_vertices", ("T", "V", 3), "float", sizes=n)
    if n["T"] < 1 or n["V"] < 3:
        ck.fail("hand_vertices", f"expected at least 1 frame and 3 vertices, got shape {list(verts.shape)}")
    faces = ck.get("hand_faces", ("F", 3), "int", sizes=n)
    ck.index_range("hand_faces", faces, 0, n["V"], "vertex indices")
    joints = ck.get("joints", ("T", "J", 3), "float", sizes=n)
    parents = ck.get("joint_parents", ("J",), "int", sizes=n)
    ck.index_range("joint_parents", parents, -1, n["J"], "parent joint indices (−1 for the root)")
    _check_tree(ck, parents)
    jfinger = ck.get("joint_finger", ("J",), "int", sizes=n)
    ck.index_range("joint_finger", jfinger, -1, 5, "finger labels (0 thumb .. 4 little, −1 palm)")
    tips = ck.get("fingertip_joints", (5,), "int", sizes=n)
    ck.index_range("fingertip_joints", tips, 0, n["J"], "joint indices")
    values, counts = np.unique(tips, return_counts=True)
    if np.any(counts > 1):
        ck.fail("fingertip_joints", f"joint {int(values[counts > 1][0])} is listed for more than one finger; expected 5 distinct joints")
    wrist = ck.get("wrist_pose", ("T", 7), "float", sizes=n)
    _check_quaternions(ck, "wrist_pose", wrist)
    cframe = ck.get("contact_frame", ("K",), "int", sizes=n)
    ck.index_range("contact_frame", cframe, 0, n["T"], "frame indices")
    cpoint = ck.get("contact_point", ("K", 3), "float", sizes=n)
    cforce = ck.get("contact_force", ("K", 3), "float", sizes=n)
    if "contact_normal" in arrays:
        cnormal = ck.get("contact_normal", ("K", 3), "float", sizes=n)
        zero = np.flatnonzero(np.linalg.norm(cnormal, axis=1) < 1e-12)
        if zero.size:
            ck.fail("contact_normal", f"contact {int(zero[0])}: zero-length normal, expected the object's outward normal [K,3]")
    if "contact_vertex" in arrays:
        cvertex = ck.get("contact_vertex", ("K",), "int", sizes=n)
        ck.index_range("contact_vertex", cvertex, 0, n["V"], "hand vertex indices")
    vfinger = None
    if "vertex_finger" in arrays:
        vfinger = ck.get("vertex_finger", ("V",), "int", sizes=n)
        ck.index_range("vertex_finger", vfinger, -1, 5, "finger labels (0 thumb .. 4 little, −1 palm)")
    opose = overt = oface = None
    if "object_pose" in arrays:
        opose = ck.get("object_pose", ("T", 7), "float", sizes=n)
        _check_quaternions(ck, "object_pose", opose)
    if "object_vertices" in arrays:
        overt = ck.get("object_vertices", ("Vo", 3), "float", sizes=n)
    if "object_faces" in arrays:
        if overt is None:
            ck.fail("object_faces", "given without 'object_vertices'")
        oface = ck.get("object_faces", ("Fo", 3), "int", sizes=n)
        ck.index_range("object_faces", oface, 0, n["Vo"], "object vertex indices")
    _check_extent(ck, "hand_vertices", verts, "hand mesh")
    _check_extent(ck, "joints", joints, "skeleton")
    if overt is not None and overt.size and np.ptp(overt, axis=0).max() > OBJECT_EXTENT_MAX:
        ck.fail("object_vertices", f"object mesh spans {np.ptp(overt, axis=0).max():.3g} m (largest side), more than "
                f"{OBJECT_EXTENT_MAX:g} m; positions must be in metres (mm given?)")
    _check_wrist_at_root(ck, wrist, joints, parents)
    if opose is not None:
        _check_object_near_hand(ck, opose, overt, verts)
    _check_contacts_near_hand(ck, verts, faces, cframe, cpoint)
    if "contact_normal" in arrays:
        _check_force_direction(ck, cforce, cnormal)
    task = None
    if "task" in arrays:
        if arrays["task"].shape != () or arrays["task"].dtype.kind != "U":
            ck.fail("task", f"expected a string, got {arrays['task']!r}")
        task = str(arrays["task"])
    known = set(_REQUIRED) | {"vertex_finger", "object_pose", "object_vertices", "object_faces", "task"}
    extras = {k: v for k, v in arrays.items() if k not in known}
    return Demo(
        fps=fps, hand_faces=faces, hand_vertices=verts, joints=joints, joint_parents=parents,
        joint_finger=jfinger, fingertip_joints=tips, wrist_pose=wrist, contact_frame=cframe,
        contact_point=cpoint, contact_force=cforce, vertex_finger=vfinger, object_pose=opose,
        object_vertices=overt, object_faces=oface, task=task, extras=extras,
    )


def _check_tree(ck: _Checker, parents: np.ndarray) -> None:
    """Fail unless ``parents`` is one tree: a single root (−1) and every joint's ancestors reach it."""
    roots = np.flatnonzero(parents < 0)
    if roots.size != 1:
        ck.fail("joint_parents", f"expected a tree with exactly one root (parent −1), got {roots.size} roots")
    ancestor = np.arange(parents.shape[0])
    for _ in range(parents.shape[0]):  # a tree's depth is < J
        ancestor = np.where(ancestor >= 0, parents[np.maximum(ancestor, 0)], -1)
    cyclic = np.flatnonzero(ancestor >= 0)
    if cyclic.size:
        ck.fail("joint_parents", f"joint {int(cyclic[0])} does not reach the root: the parents form a cycle (expected a tree)")


def _check_extent(ck: _Checker, key: str, positions: np.ndarray, what: str) -> None:
    """Fail unless every frame of ``positions (T, N, 3)`` spans a hand-sized box (:data:`HAND_EXTENT_RANGE`)."""
    lo, hi = HAND_EXTENT_RANGE
    side = np.ptp(positions, axis=1).max(axis=1)  # (T,) largest bounding-box side per frame, m
    t_big, t_small = int(np.argmax(side)), int(np.argmin(side))
    if side[t_big] > hi:
        ck.fail(key, f"{what} spans {side[t_big]:.3g} m in frame {t_big} (largest bounding-box side; a hand is "
                f"{lo:g}–{hi:g} m); positions must be in metres (mm given?)")
    if side[t_small] < lo:
        ck.fail(key, f"{what} spans only {side[t_small]:.3g} m in frame {t_small} (largest bounding-box side; a hand is "
                f"{lo:g}–{hi:g} m); positions must be in metres")


def _check_wrist_at_root(ck: _Checker, wrist: np.ndarray, joints: np.ndarray, parents: np.ndarray) -> None:
    """Fail if the wrist position is farther than :data:`WRIST_ROOT_DISTANCE_MAX` from the skeleton root in a frame."""
    root = int(np.flatnonzero(parents < 0)[0])
    dist = np.linalg.norm(wrist[:, :3] - joints[:, root], axis=1)  # (T,) m
    t = int(np.argmax(dist))
    if dist[t] > WRIST_ROOT_DISTANCE_MAX:
        ck.fail("wrist_pose", f"frame {t}: the wrist position is {dist[t]:.3g} m from the skeleton root (joint {root} "
                f"of 'joints', the one with parent −1); expected within {WRIST_ROOT_DISTANCE_MAX:g} m, positions in "
                "metres (mm given?)")


def _check_object_near_hand(ck: _Checker, opose: np.ndarray, overt: np.ndarray | None, verts: np.ndarray) -> None:
    """Fail if the object is farther than :data:`OBJECT_HAND_DISTANCE_MAX` from the hand's bounding box in a frame."""
    lo, hi = verts.min(axis=1), verts.max(axis=1)  # (T, 3) hand bounding box per frame, m
    gap = np.linalg.norm(np.maximum(0.0, np.maximum(lo - opose[:, :3], opose[:, :3] - hi)), axis=1)
    radius = float(np.linalg.norm(overt, axis=1).max()) if overt is not None and overt.size else 0.0
    gap = gap - radius
    t = int(np.argmax(gap))
    if gap[t] > OBJECT_HAND_DISTANCE_MAX:
        ck.fail("object_pose", f"frame {t}: the object (position {np.round(opose[t, :3], 4).tolist()}, mesh radius "
                f"{radius:.3g} m) is {gap[t]:.3g} m from the hand's bounding box; expected within "
                f"{OBJECT_HAND_DISTANCE_MAX:g} m, positions in metres (mm given?)")


def _check_force_direction(ck: _Checker, cforce: np.ndarray, cnormal: np.ndarray) -> None:
    """Fail if most contact forces point into the object (f·n < 0): forces must be those on the hand."""
    fn = np.einsum("ij,ij->i", cforce, cnormal)
    loaded = np.linalg.norm(cforce, axis=1) > 0
    if not loaded.any():
        return
    inward = int(np.sum(fn[loaded] < 0))
    if inward > 0.5 * loaded.sum():
        ck.fail("contact_force", f"{inward} of {int(loaded.sum())} non-zero contact force(s) point into the object "
                "(f·n < 0 with n = contact_normal, the object's outward normal); expected the force applied to the "
                "hand, which pushes it away from the object (f·n > 0): forces given on the object instead of on the hand?")


def _point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from each point ``p (Q, 3)`` to each triangle ``(a, b, c) (F, 3)``: ``(Q, F)``, m.

    Closest point by Voronoi regions of the triangle (Ericson, *Real-Time Collision Detection*
    §5.1.5), vectorised; degenerate triangles fall back to their nearest corner.
    """
    p = p[:, None, :]
    ab, ac = (b - a)[None], (c - a)[None]
    ap = p - a[None]
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b[None]
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c[None]
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        inside = a[None] + ab * v[..., None] + ac * w[..., None]
        t_ab = np.clip(d1 / (d1 - d3), 0, 1)
        t_ac = np.clip(d2 / (d2 - d6), 0, 1)
        t_bc = np.clip((d4 - d3) / ((d4 - d3) + (d5 - d6)), 0, 1)
    best = np.full(d1.shape, np.inf)
    cands = [
        a[None] + np.zeros_like(p), b[None] + np.zeros_like(p), c[None] + np.zeros_like(p),
        a[None] + ab * t_ab[..., None], a[None] + ac * t_ac[..., None], b[None] + (c - b)[None] * t_bc[..., None],
    ]
    face = (va >= 0) & (vb >= 0) & (vc >= 0) & (denom > 0)
    for q in cands:
        best = np.fmin(best, np.linalg.norm(q - p, axis=-1))  # fmin skips the NaN of degenerate edges
    return np.where(face, np.linalg.norm(inside - p, axis=-1), best)


def contact_surface_distance(hand_vertices: np.ndarray, hand_faces: np.ndarray, contact_frame: np.ndarray,
                             contact_point: np.ndarray) -> np.ndarray:
    """Distance of each contact point to the hand surface (triangles) of its frame, ``(K,)``, m.

    The nearest vertex bounds the distance from above; only contacts farther than
    :data:`CONTACT_DISTANCE_MAX` from their nearest vertex are measured against every triangle.
    """
    from softact.geometry.nearest import nearest_vertex_per_frame

    if contact_frame.size == 0:
        return np.zeros(0)
    idx = nearest_vertex_per_frame(hand_vertices, contact_frame, contact_point)
    dist = np.linalg.norm(hand_vertices[contact_frame, idx] - contact_point, axis=1)
    if hand_faces.shape[0] == 0:
        return dist
    for t in np.unique(contact_frame[dist > CONTACT_DISTANCE_MAX]):
        ks = np.flatnonzero((contact_frame == t) & (dist > CONTACT_DISTANCE_MAX))
        tri = hand_vertices[t][hand_faces]
        for start in range(0, ks.size, 16):
            k = ks[start:start + 16]
            dist[k] = _point_triangle_distance(contact_point[k], tri[:, 0], tri[:, 1], tri[:, 2]).min(axis=1)
    return dist


def _check_contacts_near_hand(ck: _Checker, verts: np.ndarray, faces: np.ndarray, cframe: np.ndarray, cpoint: np.ndarray) -> None:
    """Warn about contacts far from the hand surface (:data:`CONTACT_DISTANCE_MAX`); fail if none is near."""
    if cframe.size == 0:
        return
    dist = contact_surface_distance(verts, faces, cframe, cpoint)
    far = dist > CONTACT_DISTANCE_MAX
    if not far.any():
        return
    worst = int(np.argmax(dist))
    msg = (f"{int(far.sum())} of {dist.size} contact point(s) lie more than {CONTACT_DISTANCE_MAX * 100:g} cm from the "
           f"hand surface of their frame (farthest: contact {worst}, {dist[worst]:.3g} m)")
    if far.all():
        ck.fail("contact_point", msg + "; contacts must lie on the hand, positions in metres (mm given?)")
    log.warning("%s: key 'contact_point': %s", ck.source, msg)


def _check_quaternions(ck: _Checker, key: str, pose: np.ndarray) -> None:
    norm = np.linalg.norm(pose[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-3)
    if bad.size:
        ck.fail(key, f"frame {int(bad[0])}: quaternion (w, x, y, z) has norm {norm[bad[0]]:.4f}, expected 1")


def _describe_non_zip(path: Path) -> str:
    """What a file that is not a zip archive looks like, from its first bytes."""
    with open(path, "rb") as f:
        head = f.read(512)
    if not head:
        return "the file is empty"
    if head.startswith(b"\x93NUMPY"):
        return "it is a single-array .npy file"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        text = None
    if text is not None and all(c.isprintable() or c in "\r\n\t" for c in text):
        return f"it looks like a text file (starts {text.splitlines()[0][:40]!r})" if text.strip() else "it looks like a text file"
    return f"unrecognised binary content (first bytes {head[:8].hex(' ')})"


def load_demo(path: str | os.PathLike[str]) -> Demo:
    """Read and validate a ``softact-demo/1`` file.

    Raises:
        InputError: Unreadable file, or any key that fails its check (the message names both).
    """
    p = Path(path)
    if p.is_file() and not zipfile.is_zipfile(p):
        raise InputError(f"{p}: not an .npz (zip) archive: {_describe_non_zip(p)}; a {FORMAT} demo is a NumPy .npz "
                         "archive (see docs/demo-format.md)")
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError as exc:
        raise InputError(f"{p}: no such file") from exc
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{p}: cannot read as a softact-demo/1 .npz archive ({exc})") from exc
    return validate_arrays(arrays, source=str(p))


def save_demo(demo: Demo, path: str | os.PathLike[str]) -> Path:
    """Validate ``demo`` and write it atomically to ``path``."""
    arrays = demo.to_arrays()
    validate_arrays({k: np.asarray(v) for k, v in arrays.items()}, source=str(path))
    return save_npz_atomic(path, arrays)
