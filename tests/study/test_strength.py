"""The study's torque limit derived from the finger's own numbers (softact.study.strength)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from softact.config import load_config
from softact.demo import load_demo
from softact.errors import InputError
from softact.hands.spine import SpineHandConfig
from softact.study.pipeline import PipelineConfig
from softact.study.strength import contact_curl, contact_force_max, derive_torque_limit, torque_limit_formula

REPO = Path(__file__).resolve().parents[2]
DEMOS = sorted((REPO / "demos").glob("*.npz"))


def test_formula_matches_hand_computed_numbers() -> None:
    """k Θ / J + F L: 0.2 N·m/rad × 2.1 rad / 7 + 5 N × 0.08 m = 0.06 + 0.4 = 0.46 N·m."""
    tau = torque_limit_formula(joint_stiffness=0.2, curl=2.1, joints=7, contact_force=5.0, lever_arm=0.08)
    assert tau == pytest.approx(0.46, abs=1e-12)
    assert torque_limit_formula(joint_stiffness=0.2, curl=0.0, joints=7, contact_force=0.0, lever_arm=0.08) == 0.0
    with pytest.raises(InputError, match="lever_arm"):
        torque_limit_formula(joint_stiffness=0.2, curl=1.0, joints=7, contact_force=1.0, lever_arm=0.0)


def test_curl_of_a_planar_chain_with_known_bends() -> None:
    """A finger chain redrawn in a plane with bends 0.3, 0.5, 0.7 rad has curl 1.5 rad; straight fingers 0."""
    demo = load_demo(REPO / "demos" / "tripod_pinch_sphere.npz")
    joints = np.array(demo.joints, dtype=np.float64)
    chain = [0, 5, 6, 7, 8]  # wrist → index knuckle → … → index tip
    for k in range(5):  # every finger straight along +x from the wrist
        for j, idx in enumerate([0, 1 + 4 * k, 2 + 4 * k, 3 + 4 * k, 4 + 4 * k]):
            joints[:, idx] = joints[:, 0] + np.array([0.02 * j, 0.01 * k, 0.0])
    heading, p = 0.0, joints[:, 0].copy()
    for j, bend in zip(chain[1:], [0.0, 0.3, 0.5, 0.7]):
        heading += bend
        p = p + 0.02 * np.array([np.cos(heading), np.sin(heading), 0.0])
        joints[:, j] = p
    bent = dataclasses.replace(demo, joints=joints)
    index_touches = (demo.vertex_finger[demo.extras["contact_vertex"].astype(int)] == 1).any()
    assert index_touches
    assert contact_curl(bent) == pytest.approx(1.5, abs=1e-9)


def test_presets_use_the_derived_limit_of_the_shipped_demos() -> None:
    """The quick/full presets' torque_limit is the derivation on the shipped demos (rounded up by < 2 %) and reaches the hand."""
    demos = [load_demo(p) for p in DEMOS]
    d = derive_torque_limit(demos, SpineHandConfig())
    expected = 0.2 * d["curl"] / 7 + d["contact_force"] * 0.08
    assert d["torque_limit"] == pytest.approx(expected, rel=1e-12)
    assert d["lever_arm"] == pytest.approx(0.08) and d["joints"] == 7
    assert max(contact_force_max(x) for x in demos) == d["contact_force"] > 1.0
    for preset in ("quick", "full"):
        cfg = load_config(PipelineConfig, REPO / "configs" / f"pipeline_{preset}.yaml")
        assert d["torque_limit"] <= cfg.torque_limit <= 1.02 * d["torque_limit"]
        assert cfg.retarget.hand.torque_limit == cfg.torque_limit
    assert PipelineConfig().retarget.hand.torque_limit == SpineHandConfig().torque_limit  # the global default untouched
    with pytest.raises(ValueError, match="torque_limit"):
        PipelineConfig(torque_limit=-1.0)
