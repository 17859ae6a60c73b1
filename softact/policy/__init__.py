"""Diffusion policy for soft hands: dataset windows, ConditionalUnet1D DDPM, training, evaluation.

Layout follows LeRobot's split: :mod:`.config` (dataclasses), :mod:`.model` (``compute_loss`` /
``conditional_sample`` over normalised tensors), :mod:`.policy` (normalisation, action queue,
``select_action``, checkpoints), :mod:`.train` and :mod:`.evaluate`. Shapes: observations
``(B, To, Do)`` → actions ``(B, Ta, Da)``.
"""

from softact.policy.config import AugmentConfig, DiffusionPolicyConfig, DiffusionTrainConfig, TrainConfig
from softact.policy.data import Episode, WindowDataset, load_episode
from softact.policy.model import DiffusionModel
from softact.policy.normalize import MinMaxNormalizer
from softact.policy.policy import DiffusionPolicy
from softact.policy.unet import ConditionalUnet1D

__all__ = [
    "AugmentConfig",
    "ConditionalUnet1D",
    "DiffusionModel",
    "DiffusionPolicy",
    "DiffusionPolicyConfig",
    "DiffusionTrainConfig",
    "Episode",
    "MinMaxNormalizer",
    "TrainConfig",
    "WindowDataset",
    "load_episode",
]
