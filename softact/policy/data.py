"""Episodes from ``softact-retarget/1`` files, observation/action features and training windows.

Per frame ``t`` of an episode (``T`` frames, ``N_f`` fingers, ``A`` actuation values per finger):

- **action** ``a_t`` = the actuation command of frame ``t``, flattened: ``(N_f · A,)``, N·m.
- **observation** ``o_t`` = the concatenation, in ``obs_features`` order, of
  ``actuation`` (the hand's actuation state before acting, i.e. the previous command ``a_{t−1}``;
  ``a_0`` at ``t = 0``), ``fingertip_actual`` (the fingertips reached by that state, EE frame, m,
  ``(N_f · 3,)``), ``ee_pose`` (the wrist/EE pose of frame ``t``, externally commanded) and
  ``object_pose`` (frame ``t``, when the episodes have one). A pose feature is the position (m)
  followed by the first two columns of the rotation matrix (9 values, :func:`pose_features`): the
  continuous 6-D rotation representation. The stored quaternion is not used as an input: its
  sign is canonical (w ≥ 0), so a rotation near 180° (w ≈ 0, e.g. a palm-down EE) flips all four
  components from one frame to the next although the pose barely moves.

Windows follow Diffusion Policy's sequence sampler: horizon ``H`` frames starting at
``s ∈ [−(To−1), T − H + Ta − 1]``, out-of-range frames replaced by the nearest edge frame; a
sample is the observations of frames ``s .. s+To−1`` and the actions of ``s .. s+H−1``. The first
executed action is that of frame ``s + To − 1`` (the current frame).
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softact.errors import InputError
from softact.retarget.result import check_frame_counts, hand_sizes

RETARGET_FORMAT = "softact-retarget/1"
POSE_FEATURE_DIM = 9
"""Values of a pose observation: position (3) and the first two rotation-matrix columns (6)."""


@dataclass(kw_only=True, eq=False)
class Episode:
    """One retargeted trajectory, the arrays a policy trains and is evaluated on."""

    name: str
    """Where it came from (file path, or a label for an in-memory/augmented episode)."""
    task: str
    """Task name of the source demo."""
    fps: float
    """Frame rate, 1/s."""
    actuation: np.ndarray
    """``(T, N_f, A)`` actuation command per frame, N·m."""
    fingertip_actual: np.ndarray
    """``(T, N_f, 3)`` fingertips reached, EE frame, m."""
    fingertip_reference: np.ndarray
    """``(T, N_f, 3)`` mapped skeleton fingertips before refinement, EE frame, m."""
    fingertip_target: np.ndarray
    """``(T, N_f, 3)`` refined targets that were tracked, EE frame, m."""
    ee_pose: np.ndarray
    """``(T, 7)`` EE pose in the world: position m + unit quaternion (w, x, y, z)."""
    object_pose: np.ndarray | None = None
    """``(T, 7)`` object pose in the world, or None."""
    hand: dict[str, Any] | None = None
    """Hand configuration the episode was retargeted for (e.g. ``SpineHandConfig`` fields)."""
    finger_mapping: np.ndarray | None = None
    """``(N_f,)`` human finger (0 thumb .. 4 little) tracked by each robot finger."""
    finger_loads: np.ndarray | None = None
    """``(5,)`` load of each human finger from the demo's contacts (Stage 1), N."""
    demo: str = ""
    """Path of the source demo as recorded (may be empty; often relative to the repository, see :func:`resolve_demo`)."""
    source_file: str = ""
    """Absolute path of the ``softact-retarget/1`` file the episode was read from ("" for an in-memory episode)."""
    retarget_config: dict[str, Any] | None = None
    """The retarget config that produced the episode (``config`` key), if recorded."""

    @property
    def num_frames(self) -> int:
        """Frames ``T``."""
        return int(self.actuation.shape[0])

    @property
    def num_fingers(self) -> int:
        """Robot fingers ``N_f``."""
        return int(self.actuation.shape[1])

    @property
    def actuation_dim(self) -> int:
        """Actuation values per finger ``A``."""
        return int(self.actuation.shape[2])


def _fail(source: str, key: str, message: str) -> None:
    raise InputError(f"{source}: key '{key}': {message}")


_FRAME_KEYS = ("actuation", "fingertip_actual", "fingertip_reference", "fingertip_target", "ee_pose", "object_pose")
"""Per-frame keys an episode reads (first axis T)."""


def _float_array(arrays: dict[str, np.ndarray], key: str, shape: tuple[int | str, ...], sizes: dict[str, int], source: str,
                 origin: dict[str, str] | None = None) -> np.ndarray:
    if key not in arrays:
        raise InputError(f"{source}: missing required key '{key}' (format {RETARGET_FORMAT})")
    a = np.asarray(arrays[key])
    spec = "[" + ",".join(str(s) for s in shape) + "]"
    if a.dtype.kind not in "fiu" or a.ndim != len(shape):
        _fail(source, key, f"expected float array {spec}, got dtype {a.dtype} shape {list(a.shape)}")
    for want, got in zip(shape, a.shape):
        if isinstance(want, int) and want != got:
            _fail(source, key, f"expected shape {spec}, got {list(a.shape)}")
        if isinstance(want, str):
            if sizes.setdefault(want, got) != got:
                why = f" ({origin[want]})" if origin and want in origin else ""
                _fail(source, key, f"expected shape {spec} with {want}={sizes[want]}{why}, got {list(a.shape)}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        _fail(source, key, f"non-finite value at index {np.argwhere(~np.isfinite(a))[0].tolist()}")
    return a


def _string(arrays: dict[str, np.ndarray], key: str, source: str, default: str | None = None) -> str:
    if key not in arrays:
        if default is None:
            raise InputError(f"{source}: missing required key '{key}' (format {RETARGET_FORMAT})")
        return default
    a = np.asarray(arrays[key])
    if a.shape != () or a.dtype.kind != "U":
        _fail(source, key, f"expected a string, got {a!r}")
    return str(a)


def episode_from_arrays(arrays: dict[str, Any], source: str) -> Episode:
    """Validate the keys a policy needs from a ``softact-retarget/1`` mapping and build an Episode.

    Raises:
        InputError: Wrong format string, missing key, wrong shape or non-finite value (the message
            names ``source`` and the key).
    """
    fmt = _string(arrays, "format", source)
    if fmt != RETARGET_FORMAT:
        _fail(source, "format", f"expected '{RETARGET_FORMAT}', got '{fmt}'")
    fps_arr = np.asarray(arrays.get("fps", np.nan))
    if "fps" not in arrays or fps_arr.shape != () or fps_arr.dtype.kind not in "fiu" or not (float(fps_arr) > 0 and np.isfinite(float(fps_arr))):
        _fail(source, "fps", f"expected a positive scalar frame rate (1/s), got {arrays.get('fps')!r}")
    hand = None
    if "hand" in arrays:
        text = _string(arrays, "hand", source)
        try:
            hand = json.loads(text)
        except json.JSONDecodeError as exc:
            _fail(source, "hand", f"expected a JSON string of the hand config ({exc})")
        if not isinstance(hand, dict):
            _fail(source, "hand", "expected a JSON object of hand config fields")
    check_frame_counts(arrays, _FRAME_KEYS, source)
    n: dict[str, int] = ({"N_f" if k == "N" else k: v for k, v in hand_sizes(hand, source).items()}
                         if hand is not None else {})
    origin = {k: v for k, v in (("N_f", "num_fingers of the file's hand"), ("A", "actuation_dim of the file's hand")) if k in n}
    act = _float_array(arrays, "actuation", ("T", "N_f", "A"), n, source, origin)
    if n["T"] < 1:
        _fail(source, "actuation", "expected at least one frame")
    tips = {k: _float_array(arrays, k, ("T", "N_f", 3), n, source, origin) for k in ("fingertip_actual", "fingertip_reference", "fingertip_target")}
    ee = _float_array(arrays, "ee_pose", ("T", 7), n, source)
    obj = _float_array(arrays, "object_pose", ("T", 7), n, source) if "object_pose" in arrays else None
    for key, pose in (("ee_pose", ee), ("object_pose", obj)):
        if pose is not None:
            norm = np.linalg.norm(pose[:, 3:], axis=1)
            bad = np.flatnonzero(np.abs(norm - 1) > 1e-3)
            if bad.size:
                _fail(source, key, f"frame {int(bad[0])}: quaternion (w, x, y, z) has norm {norm[bad[0]]:.4f}, expected 1")
    rcfg = None
    if "config" in arrays:
        try:
            rcfg = json.loads(_string(arrays, "config", source))
        except json.JSONDecodeError as exc:
            _fail(source, "config", f"expected a JSON string of the retarget config ({exc})")
    mapping = np.asarray(arrays["finger_mapping"]).astype(np.int64) if "finger_mapping" in arrays else None
    if mapping is not None and mapping.shape != (n["N_f"],):
        _fail(source, "finger_mapping", f"expected int array [{n['N_f']}], got shape {list(mapping.shape)}")
    loads = np.asarray(arrays["finger_loads"], dtype=np.float64) if "finger_loads" in arrays else None
    if loads is not None and loads.shape != (5,):
        _fail(source, "finger_loads", f"expected float array [5] (N), got shape {list(loads.shape)}")
    return Episode(
        name=source, task=_string(arrays, "task", source, default=""), fps=float(fps_arr), actuation=act,
        fingertip_actual=tips["fingertip_actual"], fingertip_reference=tips["fingertip_reference"],
        fingertip_target=tips["fingertip_target"], ee_pose=ee, object_pose=obj, hand=hand,
        finger_mapping=mapping, finger_loads=loads, demo=_string(arrays, "demo", source, default=""),
        retarget_config=rcfg if isinstance(rcfg, dict) else None,
    )


def load_episode(path: str | os.PathLike[str]) -> Episode:
    """Read one ``softact-retarget/1`` ``.npz`` file.

    Raises:
        InputError: Missing/unreadable file or a key that fails its check.
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError as exc:
        raise InputError(f"{p}: no such file") from exc
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{p}: cannot read as a {RETARGET_FORMAT} .npz archive ({exc})") from exc
    ep = episode_from_arrays(arrays, str(p))
    ep.source_file = os.path.abspath(p)
    return ep


def demo_candidates(ep: Episode) -> list[Path]:
    """Where :func:`resolve_demo` looks for ``ep.demo``, in order (empty when the episode names no demo).

    1. ``ep.demo`` as recorded: an absolute path, or relative to the current working directory;
    2. relative to the folder of the episode's file (``ep.source_file``), then to each of that
       folder's parents up to the filesystem root (a file under ``<repo>/policies/NAME/episodes``
       recording ``demos/x.npz`` finds ``<repo>/demos/x.npz`` from any working directory);
    3. relative to the root of the softact checkout this module belongs to.
    """
    if not ep.demo:
        return []
    raw = Path(ep.demo)
    if raw.is_absolute():
        return [raw]
    out = [raw]
    if ep.source_file:
        folder = Path(ep.source_file).parent
        out += [base / raw for base in (folder, *folder.parents)]
    out.append(Path(__file__).resolve().parents[2] / raw)
    return list(dict.fromkeys(out))


def resolve_demo(ep: Episode) -> Path | None:
    """The source demo file of ``ep`` (the first of :func:`demo_candidates` that is a file), None when it names none.

    Raises:
        InputError: The episode names a demo that none of the candidate paths holds (the message
            names the episode file, the key 'demo' and every path tried).
    """
    tried = demo_candidates(ep)
    for cand in tried:
        if cand.is_file():
            return cand
    if not tried:
        return None
    where = ep.source_file or ep.name
    raise InputError(f"{where}: key 'demo': source demo {ep.demo!r} not found; tried (cwd {os.getcwd()}): "
                     + ", ".join(str(c) for c in tried))


def episode_from_result(result: Any, name: str) -> Episode:
    """Build an Episode from an in-memory retarget result (attributes named like the file keys)."""
    arrays: dict[str, Any] = {"format": np.array(RETARGET_FORMAT)}
    for key in ("fps", "task", "demo", "hand", "config", "actuation", "fingertip_actual", "fingertip_reference",
                "fingertip_target", "ee_pose", "object_pose", "finger_mapping", "finger_loads"):
        value = getattr(result, key, None)
        if value is None:
            continue
        if key in ("hand", "config") and not isinstance(value, str):
            from softact.config import config_to_dict

            value = json.dumps(config_to_dict(value) if hasattr(value, "__dataclass_fields__") else value)
        arrays[key] = np.array(str(value)) if key in ("task", "demo", "hand", "config") else np.asarray(value)
    return episode_from_arrays(arrays, name)


def expand_data_paths(paths: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """Files named directly plus every ``*.npz`` inside named folders, sorted, without duplicates.

    Raises:
        InputError: A path that does not exist, or no file at all.
    """
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            out.extend(sorted(p.glob("*.npz")))
        elif p.is_file():
            out.append(p)
        else:
            raise InputError(f"{p}: no such file or folder (expected softact-retarget/1 .npz files)")
    unique = list(dict.fromkeys(out))
    if not unique:
        raise InputError(f"--data {[str(p) for p in paths]}: no .npz files found")
    return unique


def resolve_features(features: Sequence[str], episodes: Sequence[Episode]) -> list[tuple[str, int]]:
    """Observation layout ``[(feature, dim), ...]``; ``object_pose`` is dropped unless every episode has it.

    Raises:
        InputError: No episodes, or episodes of different hands (N_f, A).
    """
    if not episodes:
        raise InputError("dataset: no episodes")
    nf, a = episodes[0].num_fingers, episodes[0].actuation_dim
    for ep in episodes:
        if (ep.num_fingers, ep.actuation_dim) != (nf, a):
            raise InputError(
                f"{ep.name}: key 'actuation': hand has (N_f, A) = {(ep.num_fingers, ep.actuation_dim)}, "
                f"but {episodes[0].name} has {(nf, a)}; one policy needs one hand layout"
            )
    dims = {"actuation": nf * a, "fingertip_actual": nf * 3, "ee_pose": POSE_FEATURE_DIM, "object_pose": POSE_FEATURE_DIM}
    layout = []
    for f in features:
        if f == "object_pose" and any(ep.object_pose is None for ep in episodes):
            continue
        layout.append((f, dims[f]))
    if not layout:
        raise InputError("obs_features: nothing left after dropping object_pose (the episodes have none)")
    return layout


def check_training_episodes(episodes: Sequence[Episode]) -> None:
    """Refuse episodes that one policy cannot learn from together: another layout, frame rate or hand model kind than the first.

    Compared with the first episode: ``(N_f, A)`` (key 'actuation'), ``fps`` (a policy's actions
    are per frame, so mixing frame rates mixes speeds) and the hand's ``model`` (the kind of hand
    model, e.g. ``QuasiStaticSpineHand``; not compared where an episode records no hand). The rest
    of the hand description is deliberately not compared: augmented copies
    (:mod:`softact.policy.augment`, the study's datasets) are retargeted for perturbed hands of the
    same layout (capsule length, joint stiffness, base radius), and training on them is the point.

    Raises:
        InputError: No episodes, or an episode that differs (names its file, the key and both values).
    """
    if not episodes:
        raise InputError("dataset: no episodes")
    first = episodes[0]
    model0 = (first.hand or {}).get("model")
    for ep in episodes[1:]:
        where = ep.source_file or ep.name
        if (ep.num_fingers, ep.actuation_dim) != (first.num_fingers, first.actuation_dim):
            raise InputError(f"{where}: key 'actuation': hand has (N_f, A) = {(ep.num_fingers, ep.actuation_dim)}, but "
                             f"{first.source_file or first.name} has {(first.num_fingers, first.actuation_dim)}; one policy needs one hand layout")
        if not np.isclose(ep.fps, first.fps, rtol=1e-9, atol=0.0):
            raise InputError(f"{where}: key 'fps': {ep.fps:g} 1/s, but {first.source_file or first.name} has {first.fps:g} 1/s; "
                             "one policy is trained at one frame rate (resample the demos or train separate policies)")
        model = (ep.hand or {}).get("model")
        if model0 is not None and model is not None and model != model0:
            raise InputError(f"{where}: key 'hand': model {model!r}, but {first.source_file or first.name} has {model0!r}; "
                             "one policy is trained for one kind of hand model")


def pose_features(pose: np.ndarray) -> np.ndarray:
    """Continuous pose observation ``(..., 9)`` from poses ``(..., 7)`` (position m + quaternion w,x,y,z).

    The rotation is given by the first two columns of its matrix (Zhou et al., *On the Continuity
    of Rotation Representations in Neural Networks*, 2019): unique per rotation and continuous,
    unlike a quaternion, whose ``q`` / ``−q`` double cover makes any sign convention jump.
    """
    from softact.geometry import quat_to_matrix

    pose = np.asarray(pose, dtype=np.float64)
    r = quat_to_matrix(pose[..., 3:])
    return np.concatenate([pose[..., :3], r[..., :, 0], r[..., :, 1]], axis=-1)


def episode_observations(ep: Episode, layout: Sequence[tuple[str, int]]) -> np.ndarray:
    """Per-frame observations ``(T, Do)`` (see the module docstring for each feature)."""
    t = ep.num_frames
    prev = np.concatenate([[0], np.arange(t - 1)])  # state before acting at frame t = result of a_{t-1}
    parts = []
    for name, dim in layout:
        if name == "actuation":
            x = ep.actuation[prev].reshape(t, -1)
        elif name == "fingertip_actual":
            x = ep.fingertip_actual[prev].reshape(t, -1)
        elif name == "ee_pose":
            x = pose_features(ep.ee_pose)
        elif name == "object_pose":
            if ep.object_pose is None:
                raise InputError(f"{ep.name}: key 'object_pose': the policy observes it but the episode has none")
            x = pose_features(ep.object_pose)
        else:
            raise InputError(f"obs_features: unknown feature {name!r}")
        if x.shape != (t, dim):
            raise InputError(f"{ep.name}: feature '{name}' has {x.shape[1]} values per frame, the policy expects {dim}")
        parts.append(x)
    return np.concatenate(parts, axis=1)


def episode_actions(ep: Episode) -> np.ndarray:
    """Per-frame actions ``(T, N_f · A)``, N·m."""
    return ep.actuation.reshape(ep.num_frames, -1)


def window_starts(num_frames: int, horizon: int, n_obs_steps: int, n_action_steps: int) -> np.ndarray:
    """Start frames of every padded window of one episode (Diffusion Policy's sampler)."""
    return np.arange(-(n_obs_steps - 1), num_frames - horizon + n_action_steps)


class WindowDataset:
    """All padded training windows of a set of episodes, as index arrays into stacked frames.

    Args:
        episodes: Episodes sharing one hand layout.
        layout: Observation layout from :func:`resolve_features`.
        horizon, n_obs_steps, n_action_steps: Window sizes ``H``, ``To``, ``Ta``.

    Attributes:
        obs: ``(ΣT, Do)`` float32 observations of every frame.
        action: ``(ΣT, Da)`` float32 actions of every frame.
        index: ``(N, H)`` int64 frame indices of each window (edge-padded).
        episode_of_window: ``(N,)`` episode number of each window.
    """

    def __init__(self, episodes: Sequence[Episode], layout: Sequence[tuple[str, int]], *, horizon: int, n_obs_steps: int, n_action_steps: int) -> None:
        if not episodes:
            raise InputError("dataset: no episodes")
        self.horizon, self.n_obs_steps, self.n_action_steps = horizon, n_obs_steps, n_action_steps
        obs, act, index, owner = [], [], [], []
        offset = 0
        for i, ep in enumerate(episodes):
            t = ep.num_frames
            starts = window_starts(t, horizon, n_obs_steps, n_action_steps)
            if starts.size == 0:
                raise InputError(f"{ep.name}: {t} frames give no window of horizon {horizon} (need at least {horizon - n_action_steps - n_obs_steps + 2})")
            obs.append(episode_observations(ep, layout))
            act.append(episode_actions(ep))
            frames = np.clip(starts[:, None] + np.arange(horizon)[None, :], 0, t - 1)
            index.append(frames + offset)
            owner.append(np.full(len(starts), i))
            offset += t
        self.obs = np.concatenate(obs).astype(np.float32)
        self.action = np.concatenate(act).astype(np.float32)
        self.index = np.concatenate(index).astype(np.int64)
        self.episode_of_window = np.concatenate(owner)

    def __len__(self) -> int:
        return int(self.index.shape[0])

    @property
    def obs_dim(self) -> int:
        """Observation dimension ``Do``."""
        return int(self.obs.shape[1])

    @property
    def action_dim(self) -> int:
        """Action dimension ``Da``."""
        return int(self.action.shape[1])

    def window(self, i: int | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation ``(..., To, Do)`` and action ``(..., H, Da)`` windows of window number(s) ``i``."""
        idx = self.index[i]
        return self.obs[idx[..., : self.n_obs_steps]], self.action[idx]


def split_episodes(num_episodes: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Episode-level train/validation split (seeded); validation is empty for a single episode.

    Returns:
        ``(train_ids, val_ids)``, each sorted.
    """
    if num_episodes < 1:
        raise InputError("dataset: no episodes to split")
    if num_episodes == 1 or val_fraction <= 0:
        return [0] if num_episodes == 1 else list(range(num_episodes)), []
    n_val = min(max(1, int(round(val_fraction * num_episodes))), num_episodes - 1)
    perm = np.random.default_rng(seed).permutation(num_episodes)
    return sorted(perm[n_val:].tolist()), sorted(perm[:n_val].tolist())
