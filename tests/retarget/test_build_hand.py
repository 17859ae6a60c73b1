"""The hand models `softact retarget --hand` builds."""

from __future__ import annotations

import dataclasses

import pytest

from softact.errors import ConfigError, InputError
from softact.hands import QuasiStaticSpineHand
from softact.retarget import RetargetConfig
from softact.retarget.cli import build_hand


def test_sim_hand_takes_the_spine_and_the_sim_settings() -> None:
    """--hand sim: the FEM hand has the config's spine, --sim-set's FEM settings and --sim-device's device (nothing built yet)."""
    from softact.sim.hand_model import SimSoftHand

    base = RetargetConfig()
    cfg = dataclasses.replace(base, hand=dataclasses.replace(base.hand, capsule_length=0.011, joint_stiffness=0.25))
    hand = build_hand("sim", cfg, sim_overrides=["finger.cell=0.008", "solver.substeps=3"], sim_device="cpu")
    assert isinstance(hand, SimSoftHand) and hand.device == "cpu"
    f = hand.config.finger
    assert (f.cell, f.capsule_length, f.joint_stiffness, hand.config.solver.substeps) == (0.008, 0.011, 0.25, 3)
    assert f.length == pytest.approx(8 * 0.011 + base.hand.tip_offset)
    assert build_hand("sim", cfg).config.finger.cell != 0.008  # the simulator's default without --sim-set


def test_sim_settings_are_checked() -> None:
    """Unknown FEM keys name --sim-set; FEM settings without --hand sim and unknown hands are input errors."""
    with pytest.raises(ConfigError, match="--sim-set.*bogus"):
        build_hand("sim", RetargetConfig(), sim_overrides=["finger.bogus=1"])
    with pytest.raises(InputError, match="--hand sim"):
        build_hand("quasi-static", RetargetConfig(), sim_overrides=["finger.cell=0.008"])
    with pytest.raises(InputError, match="--hand"):
        build_hand("rigid", RetargetConfig())
    assert isinstance(build_hand("quasi-static", RetargetConfig()), QuasiStaticSpineHand)
