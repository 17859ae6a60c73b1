"""The shipped policy (policies/spine3-small): consistent with its config and data, and it works."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from softact.config import config_to_dict, load_config
from softact.policy.config import DiffusionTrainConfig

ROOT = Path(__file__).resolve().parents[2]
POLICY = ROOT / "policies" / "spine3-small"
CONFIG = ROOT / "configs" / "diffusion_small.yaml"


def test_shipped_policy_matches_its_config_and_episodes() -> None:
    """config.json and train_config.json equal configs/diffusion_small.yaml; the layout fits the shipped episodes."""
    from softact.policy.cli import load_episodes
    from softact.policy.data import resolve_features
    from softact.policy.policy import DiffusionPolicy

    cfg = config_to_dict(load_config(DiffusionTrainConfig, str(CONFIG), []))
    policy = DiffusionPolicy.from_pretrained(POLICY)
    assert config_to_dict(policy.config) == cfg["policy"]
    recorded = json.loads((POLICY / "train_config.json").read_text(encoding="utf-8"))
    assert recorded["config"] == cfg
    files, eps = load_episodes([POLICY / "episodes"])
    assert sorted(Path(f).name for f in recorded["data_files"]) == sorted(f.name for f in files)
    assert [list(x) for x in resolve_features(policy.config.obs_features, eps)] == [list(x) for x in policy.obs_layout]
    metrics = json.loads((POLICY / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["epochs_completed"] == cfg["train"]["epochs"]


@pytest.mark.slow
def test_shipped_policy_tracks_the_shipped_demos() -> None:
    """Sixteen DDIM-10 rollouts (four per demo) on the quasi-static hand: at least 10 succeed, RMSE near replay's.

    Measured for the shipped policy (retrained 2026-12-22) at this seed: 10 of 16, RMSE 13.7 mm against replay's 11.7
    (12 of 16 at seed 0, docs/policy.md; the policy before the ε change: 12 of 16 here); four rollouts
    were too few for a stable bound (1 to 4 of 4 succeed depending on the seed, with hold-phase on-target
    fractions of 0.89 against the 0.9 a success needs).
    """
    from softact.policy.cli import hand_from_description, load_episodes
    from softact.policy.evaluate import EvalConfig, PolicyController, QuasiStaticPlant, ReplayController, evaluate
    from softact.policy.policy import DiffusionPolicy

    policy = DiffusionPolicy.from_pretrained(POLICY)
    policy.set_sampler("ddim", 10)
    _, eps = load_episodes([POLICY / "episodes"])
    plant = QuasiStaticPlant(hand_from_description(policy.metadata["hand"]))
    cfg = EvalConfig(episodes=16, seed=100)
    _, ours = evaluate(PolicyController(policy), plant, eps, policy.obs_layout, cfg)
    _, replay = evaluate(ReplayController(), plant, eps, policy.obs_layout, cfg)
    assert sum(m["success"] for m in ours["per_episode"]) >= 10
    assert ours["summary"]["rmse_reference_mean"] < replay["summary"]["rmse_reference_mean"] + 0.003
    assert np.isfinite(ours["summary"]["rmse_target_mean"])
