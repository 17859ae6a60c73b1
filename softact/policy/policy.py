"""The policy wrapper: normalisation, observation/action queues, checkpoints.

:class:`DiffusionPolicy` takes observations in physical units, one frame at a time
(:meth:`~DiffusionPolicy.select_action`, receding horizon with an action queue) or as windows
(:meth:`~DiffusionPolicy.predict_action_chunk`), and returns actuation commands in N·m.

A checkpoint is a directory (``save_pretrained`` / ``from_pretrained``)::

    config.json               policy config + feature layout + hand (format softact-diffusion-policy/1)
    model.safetensors         denoiser weights (the EMA weights for a trained policy)
    normalizer.safetensors    min/max of every observation and action dimension
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from softact.config import config_from_dict, config_to_dict
from softact.errors import InputError
from softact.policy.config import DiffusionPolicyConfig
from softact.policy.data import POSE_FEATURE_DIM
from softact.policy.model import DiffusionModel
from softact.policy.normalize import MinMaxNormalizer
from softact.policy.sampling import Generators

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "softact-diffusion-policy/1"
CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"


class DiffusionPolicy(nn.Module):
    """Diffusion policy over low-dimensional observations ``(B, To, Do)`` → actions ``(B, Ta, Da)``.

    Args:
        config: Policy config.
        normalizer: Fitted min–max normaliser (defines ``Do`` and ``Da``).
        obs_layout: ``[(feature, dim), ...]`` of the observation vector.
        action_shape: ``(N_f, A)``: how the flat action splits into fingers.
        metadata: Extra JSON-serialisable facts stored in ``config.json`` (hand config, fps, data).
    """

    def __init__(
        self, config: DiffusionPolicyConfig, normalizer: MinMaxNormalizer, obs_layout: Sequence[tuple[str, int]],
        action_shape: tuple[int, int], metadata: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.config = config
        self.normalizer = normalizer
        self.obs_layout = [(str(n), int(d)) for n, d in obs_layout]
        self.action_shape = (int(action_shape[0]), int(action_shape[1]))
        self.metadata = dict(metadata or {})
        if sum(d for _, d in self.obs_layout) != normalizer.obs_dim:
            raise InputError(f"obs_layout: dims sum to {sum(d for _, d in self.obs_layout)}, normaliser has {normalizer.obs_dim}")
        for name, dim in self.obs_layout:
            if name in ("ee_pose", "object_pose") and dim != POSE_FEATURE_DIM:
                raise InputError(
                    f"obs_layout: '{name}' has {dim} values, this version observes {POSE_FEATURE_DIM} (position + 6-D "
                    "rotation; a 7-value quaternion layout comes from an older checkpoint): retrain the policy")
        if self.action_shape[0] * self.action_shape[1] != normalizer.action_dim:
            raise InputError(f"action_shape: {self.action_shape} does not match the normaliser's {normalizer.action_dim} actions")
        self.model = DiffusionModel(config, normalizer.obs_dim, normalizer.action_dim)
        self._obs_queue: deque[torch.Tensor] = deque(maxlen=config.n_obs_steps)
        self._action_queue: deque[torch.Tensor] = deque()

    @property
    def obs_dim(self) -> int:
        """Observation dimension ``Do``."""
        return self.normalizer.obs_dim

    @property
    def action_dim(self) -> int:
        """Action dimension ``Da = N_f · A``."""
        return self.normalizer.action_dim

    @property
    def device(self) -> torch.device:
        """Device of the weights."""
        return next(self.parameters()).device

    # -- training -------------------------------------------------------------------------
    def compute_loss(self, obs: torch.Tensor, action: torch.Tensor, **kwargs: Any) -> torch.Tensor:
        """Diffusion loss of physical-unit windows ``obs (B, To, Do)`` and ``action (B, H, Da)``."""
        return self.model.compute_loss(self.normalizer.normalize_obs(obs), self.normalizer.normalize_action(action), **kwargs)

    def forward(self, obs: torch.Tensor, action: torch.Tensor, **kwargs: Any) -> torch.Tensor:
        """Same as :meth:`compute_loss` (so DistributedDataParallel can wrap the policy)."""
        return self.compute_loss(obs, action, **kwargs)

    # -- inference ------------------------------------------------------------------------
    def set_sampler(self, kind: str, steps: int | None = None, **fast: Any) -> None:
        """Use 'ddpm' or 'ddim' with ``steps`` denoising steps for inference.

        Keyword arguments (``fast``, ``dtype``, ``cuda_graph``) go to :meth:`DiffusionModel.set_sampler`.
        """
        self.model.set_sampler(kind, steps, **fast)

    def reset(self) -> None:
        """Forget queued observations and actions (call at the start of every episode)."""
        self._obs_queue.clear()
        self._action_queue.clear()

    @torch.no_grad()
    def predict_action_sequence(self, obs: torch.Tensor, *, generator: Generators = None) -> torch.Tensor:
        """The full predicted horizon ``(B, H, Da)`` (N·m) for an observation window ``(B, To, Do)``.

        ``generator``: one for the batch, or one per row (see :meth:`DiffusionModel.conditional_sample`).
        """
        obs_n = self.normalizer.normalize_obs(obs.to(self.device, torch.float32))
        return self.normalizer.unnormalize_action(self.model.conditional_sample(obs_n, generator=generator))

    @torch.no_grad()
    def predict_action_chunk(self, obs: torch.Tensor, *, generator: Generators = None) -> torch.Tensor:
        """Actions to execute ``(B, Ta, Da)`` (N·m): horizon steps ``To−1 .. To−1+Ta−1``."""
        seq = self.predict_action_sequence(obs, generator=generator)
        start = self.config.n_obs_steps - 1
        return seq[:, start : start + self.config.n_action_steps]

    @torch.no_grad()
    def select_action(self, obs: torch.Tensor | np.ndarray, *, generator: Generators = None) -> torch.Tensor:
        """One action ``(B, Da)`` for the current observation ``(B, Do)`` (receding horizon).

        The last ``To`` observations are queued (the first one repeated at an episode start);
        when the action queue is empty the policy predicts ``H`` steps and queues ``Ta`` of them.
        """
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32) if isinstance(obs, np.ndarray) else obs, device=self.device, dtype=torch.float32)
        if o.ndim == 1:
            o = o[None]
        if o.ndim != 2 or o.shape[1] != self.obs_dim:
            raise InputError(f"obs: expected shape (B, {self.obs_dim}) with layout {self.obs_layout}, got {tuple(o.shape)}")
        if not self._obs_queue:
            self._obs_queue.extend([o] * self.config.n_obs_steps)
        else:
            self._obs_queue.append(o)
        if not self._action_queue:
            chunk = self.predict_action_chunk(torch.stack(list(self._obs_queue), dim=1), generator=generator)
            self._action_queue.extend(chunk.unbind(dim=1))
        return self._action_queue.popleft()

    # -- checkpoints ----------------------------------------------------------------------
    def config_json(self) -> dict[str, Any]:
        """The ``config.json`` contents."""
        return {
            "format": CHECKPOINT_FORMAT, "policy": config_to_dict(self.config), "obs_layout": [list(x) for x in self.obs_layout],
            "obs_dim": self.obs_dim, "action_dim": self.action_dim, "action_shape": list(self.action_shape),
            "metadata": self.metadata,
        }

    def save_pretrained(self, directory: str | os.PathLike[str], state_dict: dict[str, torch.Tensor] | None = None) -> Path:
        """Write ``config.json``, ``model.safetensors`` and ``normalizer.safetensors`` into ``directory``.

        Each file is written atomically (other files in the folder are kept); ``config.json`` is
        written last, so a folder with a config always has complete weights beside it.

        Args:
            directory: Target folder (created).
            state_dict: Weights of :attr:`model` to save instead of the current ones (e.g. EMA).
        """
        from safetensors.torch import save_file

        from softact.fileio import atomic_path, write_json_atomic

        target = Path(directory)
        weights = {k: v.detach().cpu().contiguous() for k, v in (state_dict or self.model.state_dict()).items()}
        with atomic_path(target / WEIGHTS_FILE) as tmp:
            save_file(weights, str(tmp), metadata={"format": CHECKPOINT_FORMAT})
        self.normalizer.save(target)
        write_json_atomic(target / CONFIG_FILE, self.config_json())
        return target

    @classmethod
    def from_pretrained(cls, directory: str | os.PathLike[str], *, device: str | torch.device = "cpu") -> "DiffusionPolicy":
        """Load a checkpoint directory written by :meth:`save_pretrained`.

        Raises:
            InputError: Missing folder/file, wrong format, or weights that do not fit the config.
        """
        from safetensors.torch import load_file

        d = Path(directory)
        cfg_path = d / CONFIG_FILE
        if not cfg_path.is_file():
            raise InputError(f"{d}: not a policy checkpoint (no {CONFIG_FILE})")
        try:
            data = json.loads(cfg_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise InputError(f"{cfg_path}: not valid JSON ({exc})") from exc
        if data.get("format") != CHECKPOINT_FORMAT:
            raise InputError(f"{cfg_path}: key 'format': expected '{CHECKPOINT_FORMAT}', got {data.get('format')!r}")
        for key in ("policy", "obs_layout", "action_shape"):
            if key not in data:
                raise InputError(f"{cfg_path}: missing key '{key}'")
        config = config_from_dict(DiffusionPolicyConfig, data["policy"], source=str(cfg_path))
        policy = cls(config, MinMaxNormalizer.load(d), [tuple(x) for x in data["obs_layout"]], tuple(data["action_shape"]), data.get("metadata"))
        wpath = d / WEIGHTS_FILE
        if not wpath.is_file():
            raise InputError(f"{wpath}: weights not found")
        try:
            policy.model.load_state_dict(load_file(str(wpath)), strict=True)
        except RuntimeError as exc:
            raise InputError(f"{wpath}: weights do not match {cfg_path} ({exc})") from exc
        return policy.to(device).eval()


def recover_staged(target: str | os.PathLike[str]) -> Path | None:
    """Repair what an interrupted :class:`staged_directory` swap of ``target`` left behind.

    The swap moves ``target`` to a sibling ``.<name>.*.old``, moves the new build into place and
    removes the ``.old``. A crash between the two moves leaves no ``target``: the newest ``.old``
    (the complete previous directory) is moved back. A crash after them leaves a stale ``.old``
    beside ``target``: it is removed. Temporary ``.tmp`` builds are left alone.

    Returns:
        The restored ``target``, or None when nothing was restored.
    """
    target = Path(target)
    olds = sorted(target.parent.glob(f".{target.name}.*.old"), key=lambda p: p.stat().st_mtime) if target.parent.is_dir() else []
    olds = [p for p in olds if p.is_dir()]
    restored = None
    if olds and not target.exists():
        newest = olds.pop()
        os.replace(newest, target)
        log.warning("%s was missing after an interrupted swap; restored the previous version from %s", target, newest.name)
        restored = target
    for p in olds:
        log.warning("removing %s, left over from an interrupted swap of %s", p, target)
        shutil.rmtree(p, ignore_errors=True)
    return restored


def _sync_tree(root: Path) -> None:
    """fsync every file under ``root``, then every folder (deepest first), so the tree is on disk before it is renamed."""
    from softact.fileio import _fsync_path

    folders = []
    for folder, _, files in os.walk(root):
        folders.append(Path(folder))
        for name in files:
            _fsync_path(Path(folder) / name)
    for folder in reversed(folders):
        _fsync_path(folder, directory=True)


class staged_directory:  # noqa: N801 - used like a function
    """Context manager: build a directory in a temporary sibling, then swap it into place.

    On success every file of the new directory is flushed to disk (``fsync``), the directory gets
    the permissions of a newly created one (``0o777 & ~umask``, not :func:`tempfile.mkdtemp`'s
    owner-only ``0o700``), the old directory (if any) is replaced by it and the parent folder is
    synced; on error the temporary directory is removed and the old one is untouched. A crash in the middle of the swap leaves
    the previous directory as ``.<name>.*.old``; :func:`recover_staged` (called on entry, and by
    ``train --resume``) moves it back.
    """

    def __init__(self, target: Path) -> None:
        self.target = Path(target)

    def __enter__(self) -> Path:
        recover_staged(self.target)
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", suffix=".tmp", dir=self.target.parent))
        return self.tmp

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        from softact.fileio import _fsync_path, current_umask

        os.chmod(self.tmp, 0o777 & ~current_umask())
        _sync_tree(self.tmp)  # a crash after the swap must not leave a checkpoint of empty or truncated files
        old = None
        if self.target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", suffix=".old", dir=self.target.parent))
            old.rmdir()
            os.replace(self.target, old)
        os.replace(self.tmp, self.target)
        _fsync_path(self.target.parent, directory=True)
        if old is not None:
            shutil.rmtree(old)
