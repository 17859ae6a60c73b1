"""The ``softact-retarget/1`` output format (documented in ``docs/retarget-format.md``)."""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softact.demo import FINGER_NAMES
from softact.errors import InputError
from softact.fileio import save_npz_atomic

FORMAT = "softact-retarget/1"


@dataclass(kw_only=True, eq=False)
class RetargetResult:
    """Retargeted soft-hand trajectory. T frames, N_f robot fingers, A actuation values per finger."""

    fps: float
    """Frame rate, 1/s."""
    method: str
    """``softact`` or ``kinematic`` (the study's SoftAct variants are ``softact`` with other settings)."""
    task: str
    """Task name from the demo (empty when the demo names none)."""
    demo: str
    """Path of the source demo."""
    finger_loads: np.ndarray
    """``(5,)`` per-human-finger contact load F_r (Stage 1)."""
    finger_allocation: np.ndarray
    """``(5,)`` int: robot fingers allocated to each human finger."""
    finger_mapping: np.ndarray
    """``(N_f,)`` int: human finger π(i) tracked by robot finger i."""
    ee_pose: np.ndarray
    """``(T, 7)`` end-effector pose in the world: position (m) + quaternion (w, x, y, z)."""
    fingertip_reference: np.ndarray
    """``(T, N_f, 3)`` mapped skeleton fingertip before refinement, EE frame, m."""
    fingertip_target: np.ndarray
    """``(T, N_f, 3)`` refined target that was tracked, EE frame, m."""
    fingertip_actual: np.ndarray
    """``(T, N_f, 3)`` achieved fingertip, EE frame, m."""
    actuation: np.ndarray
    """``(T, N_f, A)`` actuation command per frame, N·m."""
    tracking_rmse: np.ndarray
    """``(N_f,)`` RMS of ‖target − actual‖ over frames, m."""
    refinement: np.ndarray
    """``(T, N_f, 3)`` the clamped contact adjustment δ in the EE frame, m."""
    alignment_scale: float
    """Scale s of the wrist → EE similarity."""
    alignment_rotation: np.ndarray
    """``(3, 3)`` rotation R of the wrist → EE similarity."""
    alignment_translation: np.ndarray
    """``(3,)`` translation t of the wrist → EE similarity, m."""
    workspace_overlap: np.ndarray
    """``(N_f, 5)`` bool: W_i ∩ W_r ≠ ∅."""
    hand: dict[str, Any]
    """Hand model description (its config fields plus ``model``)."""
    config: dict[str, Any]
    """The retarget config that produced this file."""
    object_pose: np.ndarray | None = None
    """``(T, 7)`` object pose in the world, copied from the demo, or None."""
    force_feedforward: np.ndarray | None = None
    """``(T, N_f, A)`` the part of ``actuation`` that is contact-force feed-forward (after clipping),
    N·m, or None (files written before it existed). ``actuation − force_feedforward`` is the tracked
    actuation that reaches ``fingertip_actual`` in free space."""

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.fingertip_actual.shape[0])

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write atomically as ``softact-retarget/1``."""
        arrays: dict[str, Any] = {"format": np.array(FORMAT)}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if f.name in ("hand", "config"):
                value = np.array(json.dumps(value, sort_keys=True))
            elif isinstance(value, str):
                value = np.array(value)
            arrays[f.name] = value
        return save_npz_atomic(path, arrays)


_ARRAY_SHAPES: dict[str, tuple[str | int, ...]] = {
    "finger_loads": (5,), "finger_allocation": (5,), "finger_mapping": ("N",), "ee_pose": ("T", 7),
    "fingertip_reference": ("T", "N", 3), "fingertip_target": ("T", "N", 3), "fingertip_actual": ("T", "N", 3),
    "actuation": ("T", "N", "A"), "tracking_rmse": ("N",), "refinement": ("T", "N", 3),
    "alignment_rotation": (3, 3), "alignment_translation": (3,), "workspace_overlap": ("N", 5),
}
_OPTIONAL_SHAPES: dict[str, tuple[str | int, ...]] = {"object_pose": ("T", 7), "force_feedforward": ("T", "N", "A")}


_FRAME_KEYS: tuple[str, ...] = (
    "ee_pose", "fingertip_reference", "fingertip_target", "fingertip_actual", "actuation", "refinement",
    "object_pose", "force_feedforward",
)
"""Keys whose first axis is the frame index T (they must all agree)."""


def check_frame_counts(arrays: dict[str, Any], keys: tuple[str, ...], source: str) -> None:
    """Raise if the per-frame ``keys`` present in ``arrays`` disagree on their frame count T.

    The message lists every key with its frame count and names the keys off the majority count
    (the likely broken ones) instead of blaming whichever key happened to be read second.

    Raises:
        InputError: Keys with different first-axis lengths (names ``source`` and the keys).
    """
    counts = {k: int(np.shape(arrays[k])[0]) for k in keys if k in arrays and np.ndim(arrays[k]) >= 1}
    if len(set(counts.values())) <= 1:
        return
    values = list(counts.values())
    majority = max(sorted(set(values)), key=values.count)
    odd = [k for k, n in counts.items() if n != majority]
    listing = ", ".join(f"{k} {n}" for k, n in counts.items())
    raise InputError(f"{source}: frame counts differ: {listing}; every per-frame key needs the same T "
                     f"(most keys have T={majority}; differing: {', '.join(odd)})")


def hand_sizes(hand: dict[str, Any], source: str) -> dict[str, int]:
    """``{"N": num_fingers, "A": actuation_dim}`` from a file's ``hand`` JSON (the fields it has).

    Raises:
        InputError: A ``num_fingers`` / ``actuation_dim`` that is not a positive integer.
    """
    sizes: dict[str, int] = {}
    for field, symbol in (("num_fingers", "N"), ("actuation_dim", "A")):
        if field in hand:
            value = hand[field]
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"{source}: key 'hand': field '{field}': expected a positive integer, got {value!r}")
            sizes[symbol] = value
    return sizes


def _parse_json(p: Path, name: str, v: np.ndarray) -> dict[str, Any]:
    if v.shape != () or v.dtype.kind != "U":
        raise InputError(f"{p}: key '{name}': expected a JSON object string, got {v.dtype} {list(v.shape)}")
    try:
        value = json.loads(str(v))
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: key '{name}': not valid JSON ({exc})") from exc
    if not isinstance(value, dict):
        raise InputError(f"{p}: key '{name}': expected a JSON object, got {type(value).__name__}")
    return value


def load_result(path: str | os.PathLike[str]) -> RetargetResult:
    """Read and check a ``softact-retarget/1`` file.

    Besides the format tag, keys and dtypes, the shapes are checked for consistency: every
    per-frame key has the same frame count T, and every per-finger key has ``N_f =
    hand["num_fingers"]`` fingers and (``actuation``, ``force_feedforward``) ``A =
    hand["actuation_dim"]`` values per finger, where the file's ``hand`` JSON records them.

    Raises:
        InputError: Unreadable file, wrong format tag, missing key, frame counts that differ
            between keys, or a shape that disagrees with the others or with the file's ``hand``
            (named).
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError as exc:
        raise InputError(f"{p}: no such file") from exc
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{p}: cannot read as a {FORMAT} .npz archive ({exc})") from exc
    if "format" not in arrays or str(arrays["format"]) != FORMAT:
        raise InputError(f"{p}: key 'format': expected '{FORMAT}', got '{arrays.get('format')}'")
    names = {f.name for f in dataclasses.fields(RetargetResult)}
    required = names - {"object_pose", "force_feedforward"}
    missing = sorted(required - set(arrays))
    if missing:
        raise InputError(f"{p}: missing key(s) {missing} (format {FORMAT})")
    parsed = {name: _parse_json(p, name, arrays[name]) for name in ("hand", "config")}
    check_frame_counts(arrays, _FRAME_KEYS, str(p))
    from_hand = hand_sizes(parsed["hand"], str(p))
    sizes: dict[str, int] = dict(from_hand)
    for key, shape in {**_ARRAY_SHAPES, **{k: v for k, v in _OPTIONAL_SHAPES.items() if k in arrays}}.items():
        a = arrays[key]
        ok = a.ndim == len(shape)
        for want, got in zip(shape, a.shape if ok else ()):
            if isinstance(want, int):
                ok &= want == got
            else:
                ok &= sizes.setdefault(want, got) == got
        if not ok:
            known = ", ".join(f"{k}={sizes[k]}" for k in shape if isinstance(k, str) and k in sizes)
            why = [f"{s} = the file's hand {f}" for s, f in (("N", "num_fingers"), ("A", "actuation_dim")) if s in from_hand and s in shape]
            raise InputError(f"{p}: key '{key}': expected shape [{','.join(map(str, shape))}] with {known}"
                             f"{' (' + '; '.join(why) + ')' if why else ''}, got {list(a.shape)}")
    for key in ("finger_allocation", "finger_mapping"):
        if arrays[key].dtype.kind not in "iu":
            raise InputError(f"{p}: key '{key}': expected an integer array, got dtype {arrays[key].dtype}")
    mapping = arrays["finger_mapping"]
    if mapping.size and (mapping.min() < 0 or mapping.max() >= len(FINGER_NAMES)):
        bad = int(mapping[(mapping < 0) | (mapping >= len(FINGER_NAMES))][0])
        raise InputError(f"{p}: key 'finger_mapping': index {bad} out of range: expected human finger labels in [0, {len(FINGER_NAMES) - 1}]")
    if np.any(arrays["finger_allocation"] < 0):
        raise InputError(f"{p}: key 'finger_allocation': expected counts >= 0, got {arrays['finger_allocation'].tolist()}")
    for key in (*_ARRAY_SHAPES, *_OPTIONAL_SHAPES):
        a = arrays.get(key)
        if a is None or key in ("finger_allocation", "finger_mapping", "workspace_overlap"):
            continue
        if a.dtype.kind not in "fiu":
            raise InputError(f"{p}: key '{key}': expected a float array, got dtype {a.dtype}")
        if not np.all(np.isfinite(a)):
            raise InputError(f"{p}: key '{key}': non-finite value (NaN or inf) at index {np.argwhere(~np.isfinite(a))[0].tolist()}")
    kwargs: dict[str, Any] = {}
    for name in names:
        if name not in arrays:
            continue
        v = arrays[name]
        if name in ("hand", "config"):
            kwargs[name] = parsed[name]
        elif name in ("method", "task", "demo"):
            kwargs[name] = str(v)
        elif name in ("fps", "alignment_scale"):
            value = float(v)
            if not (np.isfinite(value) and value > 0):
                unit = ", 1/s" if name == "fps" else " (dimensionless)"
                raise InputError(f"{p}: key '{name}': expected a finite value > 0{unit}, got {value}")
            kwargs[name] = value
        else:
            kwargs[name] = v
    return RetargetResult(**kwargs)
