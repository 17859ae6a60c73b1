"""Per-dimension min–max normalisation to [−1, 1], stored with the checkpoint.

``x_n = 2 (x − min) / (max − min) − 1`` per feature dimension, fitted on the training windows.
A dimension whose range is below ``eps`` (a constant feature, e.g. an unused actuation channel)
is only centred: ``x_n = x − (min + max) / 2``, so it maps to 0 and the inverse stays exact.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from torch import nn

from softact.errors import InputError

STATS_FILE = "normalizer.safetensors"


class MinMaxNormalizer(nn.Module):
    """Maps observations and actions to [−1, 1] and back; stats are buffers saved with the model.

    Args:
        obs_min, obs_max: ``(Do,)`` per-dimension observation bounds.
        action_min, action_max: ``(Da,)`` per-dimension action bounds.
        eps: Ranges below this are treated as constant dimensions.
    """

    def __init__(
        self, obs_min: np.ndarray | torch.Tensor, obs_max: np.ndarray | torch.Tensor,
        action_min: np.ndarray | torch.Tensor, action_max: np.ndarray | torch.Tensor, *, eps: float = 1e-6,
    ) -> None:
        super().__init__()
        self.eps = eps
        for name, lo, hi in (("obs", obs_min, obs_max), ("action", action_min, action_max)):
            lo_t = torch.as_tensor(np.asarray(lo, dtype=np.float32))
            hi_t = torch.as_tensor(np.asarray(hi, dtype=np.float32))
            if lo_t.ndim != 1 or lo_t.shape != hi_t.shape:
                raise InputError(f"{name} stats: expected two 1-D arrays of equal length, got {tuple(lo_t.shape)} and {tuple(hi_t.shape)}")
            if not (torch.isfinite(lo_t).all() and torch.isfinite(hi_t).all()):
                raise InputError(f"{name} stats: non-finite min/max")
            if (hi_t < lo_t).any():
                raise InputError(f"{name} stats: max < min at dimension {int(torch.nonzero(hi_t < lo_t)[0])}")
            span = hi_t - lo_t
            const = span < eps
            scale = torch.where(const, torch.ones_like(span), 2.0 / torch.where(const, torch.ones_like(span), span))
            offset = torch.where(const, -(lo_t + hi_t) / 2, -1.0 - lo_t * scale)
            self.register_buffer(f"{name}_min", lo_t)
            self.register_buffer(f"{name}_max", hi_t)
            self.register_buffer(f"{name}_scale", scale)
            self.register_buffer(f"{name}_offset", offset)

    @classmethod
    def fit(cls, obs: np.ndarray, action: np.ndarray, *, eps: float = 1e-6) -> "MinMaxNormalizer":
        """Fit on arrays whose last axis is the feature dimension (``(..., Do)``, ``(..., Da)``)."""
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, np.shape(obs)[-1])
        action = np.asarray(action, dtype=np.float64).reshape(-1, np.shape(action)[-1])
        if obs.shape[0] == 0 or action.shape[0] == 0:
            raise InputError("normaliser: no data to fit")
        return cls(obs.min(0), obs.max(0), action.min(0), action.max(0), eps=eps)

    @property
    def obs_dim(self) -> int:
        """Observation dimension ``Do``."""
        return int(self.obs_min.shape[0])

    @property
    def action_dim(self) -> int:
        """Action dimension ``Da``."""
        return int(self.action_min.shape[0])

    def _check(self, x: torch.Tensor, dim: int, name: str) -> None:
        if x.shape[-1] != dim:
            raise InputError(f"{name}: expected last dimension {dim}, got shape {tuple(x.shape)}")

    def normalize_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """``(..., Do)`` physical units → normalised."""
        self._check(obs, self.obs_dim, "obs")
        return obs * self.obs_scale + self.obs_offset

    def unnormalize_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """``(..., Do)`` normalised → physical units."""
        self._check(obs, self.obs_dim, "obs")
        return (obs - self.obs_offset) / self.obs_scale

    def normalize_action(self, action: torch.Tensor) -> torch.Tensor:
        """``(..., Da)`` N·m → normalised."""
        self._check(action, self.action_dim, "action")
        return action * self.action_scale + self.action_offset

    def unnormalize_action(self, action: torch.Tensor) -> torch.Tensor:
        """``(..., Da)`` normalised → N·m."""
        self._check(action, self.action_dim, "action")
        return (action - self.action_offset) / self.action_scale

    def stats(self) -> dict[str, torch.Tensor]:
        """The fitted bounds (the only state needed to rebuild the normaliser)."""
        return {k: getattr(self, k).detach().cpu().contiguous() for k in ("obs_min", "obs_max", "action_min", "action_max")}

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write the bounds to ``directory/normalizer.safetensors`` atomically."""
        from safetensors.torch import save_file

        from softact.fileio import atomic_path

        target = Path(directory) / STATS_FILE
        with atomic_path(target) as tmp:
            save_file(self.stats(), str(tmp), metadata={"eps": repr(self.eps)})
        return target

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> "MinMaxNormalizer":
        """Read ``directory/normalizer.safetensors``.

        Raises:
            InputError: Missing file or key.
        """
        from safetensors import safe_open

        path = Path(directory) / STATS_FILE
        if not path.is_file():
            raise InputError(f"{path}: normaliser stats not found (expected a policy checkpoint directory)")
        with safe_open(str(path), framework="pt") as fh:
            keys = set(fh.keys())
            need = {"obs_min", "obs_max", "action_min", "action_max"}
            if not need <= keys:
                raise InputError(f"{path}: missing key(s) {sorted(need - keys)}")
            meta = fh.metadata() or {}
            data = {k: fh.get_tensor(k) for k in need}
        return cls(data["obs_min"], data["obs_max"], data["action_min"], data["action_max"], eps=float(meta.get("eps", 1e-6)))
