"""FEM replay (`--replay fem`): hand mapping and input checks (fast), a tiny CPU replay against the quasi-static hand (slow)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from softact.errors import InputError
from softact.hands import QuasiStaticSpineHand
from softact.hands.spine import SpineHandConfig
from softact.retarget.pipeline import hand_description
from softact.study.fem import FemReplayConfig, fem_hand_config, replay_fem


def test_fem_hand_mirrors_the_spine_hand() -> None:
    """The FEM hand takes the spine's geometry, stiffness and limits; gravity, cell and a physical stiffness follow the replay config."""
    spine = SpineHandConfig(num_fingers=4, base_radius=0.025, capsule_length=0.011, joint_stiffness=0.25, torque_limit=0.04)
    desc = hand_description(QuasiStaticSpineHand(spine))
    h = fem_hand_config(desc, FemReplayConfig(gravity=False, cell=0.008, substeps=3))
    assert (h.num_fingers, h.base_radius) == (4, 0.025)
    assert (h.finger.capsule_length, h.finger.joint_stiffness, h.finger.torque_limit, h.finger.cell) == (0.011, 0.25, 0.04, 0.008)
    assert h.gravity == (0.0, 0.0, 0.0) and h.solver.substeps == 3 and h.ground is False and h.objects == ()
    assert fem_hand_config(desc, FemReplayConfig()).gravity == (0.0, 0.0, -9.81)
    physical = fem_hand_config(desc, FemReplayConfig(joint_stiffness=0.2))  # planned on a calibrated surrogate
    assert (physical.finger.joint_stiffness, physical.finger.capsule_length, physical.finger.torque_limit) == (0.2, 0.011, 0.04)
    with pytest.raises(ValueError, match="fem.joint_stiffness"):
        FemReplayConfig(joint_stiffness=0.0)
    with pytest.raises(InputError, match="spine"):
        fem_hand_config({**desc, "model": "SimSoftHand"}, FemReplayConfig())
    with pytest.raises(InputError, match="trajectory 0"):
        replay_fem([np.zeros((3, 3, 10))], [np.zeros((3, 7))], 60.0, hand_description(QuasiStaticSpineHand()), FemReplayConfig())
    with pytest.raises(ValueError, match="fem.device"):
        FemReplayConfig(device="tpu")
    with pytest.raises(ValueError, match="fem.workers"):
        FemReplayConfig(device="cuda:0", workers=2)
    with pytest.raises(ValueError, match="fem.workers"):
        FemReplayConfig(workers=0)


@pytest.mark.slow
def test_tiny_fem_replay_agrees_with_the_quasi_static_hand() -> None:
    """On the CPU (coarse mesh, no gravity): rest tips stay, a flexion bends like the spine model, and 2 workers match 1 process."""
    hand = QuasiStaticSpineHand()
    t = 3
    rest = np.zeros((t, 3, 14))
    bent = np.zeros((t, 3, 14))
    bent[:, :, 0::2] = 0.01
    ee = np.tile([0.0, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0], (t, 1))
    cfg = FemReplayConfig(device="cpu", cell=0.008, settle_time=0.3, gravity=False)
    tips, info = replay_fem([rest, bent], [ee, ee], 60.0, hand_description(hand), cfg)
    assert info["device"] == "cpu" and info["worlds"] == 2 and tips[0].shape == (t, 3, 3)
    np.testing.assert_allclose(tips[0][-1], hand.fingertip_positions(rest[0]), atol=5e-4)
    d_fem = tips[1][-1] - tips[0][-1]
    d_qs = hand.fingertip_positions(bent[0]) - hand.fingertip_positions(rest[0])
    cos = np.sum(d_fem * d_qs, axis=1) / (np.linalg.norm(d_fem, axis=1) * np.linalg.norm(d_qs, axis=1))
    ratio = np.linalg.norm(d_fem, axis=1) / np.linalg.norm(d_qs, axis=1)
    assert np.all(cos > 0.95) and np.all((ratio > 0.3) & (ratio < 1.05))
    split, info2 = replay_fem([rest, bent], [ee, ee], 60.0, hand_description(hand), dataclasses.replace(cfg, workers=2))
    assert info2["worlds"] == 2 and len(info2["workers"]) == 2 and info2["diverged"] == []
    for a, b in zip(tips, split):  # independent worlds: one process's fingertips to float32 rounding (0.15 µm seen)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-6)


@pytest.mark.slow
def test_world_non_finite_after_settling_is_reported_at_frame_zero(monkeypatch: pytest.MonkeyPatch) -> None:
    """A world that is non-finite right after the first frame's settling is listed as diverged at frame 0, the others kept."""
    from softact.sim.simulator import HandSim

    monkeypatch.setattr(HandSim, "finite_worlds", lambda self: np.array([True, False]))
    hand = QuasiStaticSpineHand()
    ee = np.tile([0.0, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0], (3, 1))
    cfg = FemReplayConfig(device="cpu", cell=0.008, settle_time=0.01, gravity=False, max_frames=3)
    tips, info = replay_fem([np.zeros((3, 3, 14))] * 2, [ee, ee], 60.0, hand_description(hand), cfg)
    assert info["diverged"] == [1] and info["diverged_at_frame"] == {1: 0} and info["checked_after_settle"]
    assert np.all(np.isfinite(tips[0])) and np.all(np.isnan(tips[1]))
