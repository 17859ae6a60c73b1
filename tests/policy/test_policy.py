"""Normaliser round trip, checkpoint save/load, action queue, config errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from softact.config import load_config
from softact.errors import ConfigError, InputError
from softact.policy import DiffusionPolicy, DiffusionPolicyConfig, DiffusionTrainConfig, MinMaxNormalizer
from softact.policy.train import build_policy

from .helpers import TINY_POLICY, episodes, tiny_run


def test_normalizer_round_trip_and_range(rng: np.random.Generator) -> None:
    """Fitted data maps into [-1, 1] with the bounds hit; a constant dim maps to 0; inverse is exact."""
    obs = rng.normal(size=(50, 4)) * [1.0, 10.0, 1e-3, 0.0] + [0, 5, 0, 2.5]
    act = rng.uniform(-0.05, 0.05, size=(50, 3))
    norm = MinMaxNormalizer.fit(obs, act)
    o = torch.as_tensor(obs, dtype=torch.float32)
    n = norm.normalize_obs(o)
    assert float(n[:, :3].min()) == pytest.approx(-1, abs=1e-6) and float(n[:, :3].max()) == pytest.approx(1, abs=1e-6)
    assert torch.all(n[:, 3] == 0)
    torch.testing.assert_close(norm.unnormalize_obs(n), o, rtol=1e-5, atol=1e-6)
    a = torch.as_tensor(act, dtype=torch.float32)
    torch.testing.assert_close(norm.unnormalize_action(norm.normalize_action(a)), a, rtol=1e-5, atol=1e-7)


def test_normalizer_save_load(tmp_path: Path, rng: np.random.Generator) -> None:
    """Stats written to normalizer.safetensors reload to identical buffers."""
    norm = MinMaxNormalizer.fit(rng.normal(size=(9, 3)), rng.normal(size=(9, 2)))
    norm.save(tmp_path)
    back = MinMaxNormalizer.load(tmp_path)
    for k, v in norm.state_dict().items():
        assert torch.equal(v, back.state_dict()[k])


def test_checkpoint_reproduces_outputs_exactly(tmp_path: Path) -> None:
    """save_pretrained → from_pretrained gives bit-identical samples for the same noise seed."""
    torch.manual_seed(0)
    policy, ds = build_policy(tiny_run(), episodes(2), {"note": "test"})
    obs, _ = ds.window(np.arange(3))
    obs_t = torch.as_tensor(obs)
    out1 = policy.predict_action_chunk(obs_t, generator=torch.Generator().manual_seed(5))
    policy.save_pretrained(tmp_path / "ckpt")
    assert {p.name for p in (tmp_path / "ckpt").iterdir()} == {"config.json", "model.safetensors", "normalizer.safetensors"}
    back = DiffusionPolicy.from_pretrained(tmp_path / "ckpt")
    out2 = back.predict_action_chunk(obs_t, generator=torch.Generator().manual_seed(5))
    assert out1.shape == (3, TINY_POLICY.n_action_steps, 8)
    assert torch.equal(out1, out2)
    assert back.metadata == {"note": "test"} and back.obs_layout == policy.obs_layout


def test_from_pretrained_errors(tmp_path: Path) -> None:
    """Missing checkpoint folder, or weights of another shape, are clear errors."""
    with pytest.raises(InputError, match="not a policy checkpoint"):
        DiffusionPolicy.from_pretrained(tmp_path)
    policy, _ = build_policy(tiny_run(), episodes(1), {})
    policy.save_pretrained(tmp_path / "a")
    import json

    cfg = json.loads((tmp_path / "a" / "config.json").read_text())
    cfg["policy"]["down_dims"] = [8, 16]
    (tmp_path / "a" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(InputError, match="weights do not match"):
        DiffusionPolicy.from_pretrained(tmp_path / "a")


def test_select_action_queue_replans_every_ta_steps() -> None:
    """select_action predicts once per Ta calls and returns the chunk in order."""
    policy, ds = build_policy(tiny_run(), episodes(1), {})
    calls = []
    orig = policy.predict_action_chunk

    def spy(obs: torch.Tensor, **kw: object) -> torch.Tensor:
        calls.append(obs.clone())
        return orig(obs, **kw)

    policy.predict_action_chunk = spy  # type: ignore[method-assign]
    policy.reset()
    o = torch.as_tensor(ds.obs[:10])
    acts = [policy.select_action(o[i : i + 1]) for i in range(9)]
    assert len(calls) == 3 and acts[0].shape == (1, 8)
    torch.testing.assert_close(calls[0][0, 0], calls[0][0, 1])  # first window repeats the first obs
    torch.testing.assert_close(calls[1][0], o[3:5])  # after Ta=4 steps: obs of steps 3, 4


def test_select_action_executes_horizon_steps_from_to_minus_one() -> None:
    """With a stub horizon whose action value is its index (+100 per plan), select_action yields To−1 … To+Ta−2, then replans."""
    policy, ds = build_policy(tiny_run(), episodes(1), {})
    to, ta, h = TINY_POLICY.n_obs_steps, TINY_POLICY.n_action_steps, TINY_POLICY.horizon
    plans: list[int] = []

    def stub(obs: torch.Tensor, **kw: object) -> torch.Tensor:
        plans.append(obs.shape[0])
        value = torch.arange(h, dtype=torch.float32) + 100 * (len(plans) - 1)
        return value[None, :, None].expand(obs.shape[0], h, policy.action_dim).clone()

    policy.predict_action_sequence = stub  # type: ignore[method-assign]
    policy.reset()
    o = torch.as_tensor(ds.obs[: 2 * ta + 1])
    got = [policy.select_action(o[i : i + 1]) for i in range(2 * ta + 1)]
    assert all(torch.all(a == a[0, 0]) for a in got)  # every action dimension carries the index
    first = list(range(to - 1, to - 1 + ta))
    assert [int(a[0, 0]) for a in got] == first + [100 + i for i in first] + [200 + to - 1]
    assert plans == [1, 1, 1]


def test_layout_mismatch_is_an_error() -> None:
    """An observation of the wrong width names the expected layout."""
    policy, _ = build_policy(tiny_run(), episodes(1), {})
    with pytest.raises(InputError, match="obs: expected shape"):
        policy.select_action(torch.zeros(1, 3))


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("policy.horizon=10", "horizon"),
        ("policy.n_action_steps=20", "n_action_steps"),
        ("policy.obs_features=[joint_angles]", "obs_features"),
        ("train.lr=-1", "lr"),
        ("policy.unknown=1", "unknown field"),
        ("train.device=tpu", "device"),
    ],
)
def test_bad_config_names_field(override: str, match: str) -> None:
    """Invalid config values raise ConfigError naming the field."""
    with pytest.raises(ConfigError, match=match):
        load_config(DiffusionTrainConfig, None, [override])


def test_shipped_presets_load() -> None:
    """configs/diffusion*.yaml load and validate."""
    paths = sorted(Path(__file__).resolve().parents[2].joinpath("configs").glob("diffusion*.yaml"))
    assert paths
    for p in paths:
        cfg = load_config(DiffusionTrainConfig, p)
        assert isinstance(cfg.policy, DiffusionPolicyConfig)
