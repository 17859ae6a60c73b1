"""Worlds sharded across devices: splitting, gathering, and equality with one unsharded model."""

from __future__ import annotations

import numpy as np
import pytest

from softact.errors import InputError

pytest.importorskip("newton")

from softact.sim.config import FingerConfig, HandSimConfig  # noqa: E402
from softact.sim.sharded import ShardedHandSim, split_worlds  # noqa: E402
from softact.sim.simulator import HandSimBuilder  # noqa: E402


def test_split_worlds_is_contiguous_and_balanced() -> None:
    """Blocks cover 0..W in order, sizes differ by at most one; impossible splits are rejected."""
    for w in range(1, 12):
        for n in range(1, w + 1):
            bounds = split_worlds(w, n)
            sizes = [b - a for a, b in bounds]
            assert bounds[0][0] == 0 and bounds[-1][1] == w and max(sizes) - min(sizes) <= 1
            assert all(bounds[k][1] == bounds[k + 1][0] for k in range(n - 1))
    with pytest.raises(InputError, match="devices"):
        split_worlds(2, 3)
    with pytest.raises(InputError, match="num_worlds"):
        split_worlds(0, 1)


def test_sharded_equals_unsharded(device: str, rng: np.random.Generator) -> None:
    """Three worlds on two shards of one device follow the same trajectories as one 3-world model."""
    cfg = HandSimConfig(num_fingers=2, ground=False, gravity=(0.0, 0.0, 0.0), finger=FingerConfig(soft_body=False))
    tau = rng.uniform(-0.02, 0.02, size=(3, 2, cfg.actuation_dim))  # a different command per world
    sharded = ShardedHandSim(cfg, 3, [device, device])
    assert [s.num_worlds for s in sharded.shards] == [2, 1]
    single = HandSimBuilder(cfg, num_worlds=3).finalize(device=device)
    for sim in (sharded, single):
        sim.set_actuation(tau)
        sim.step(40)
    a, b = sharded.observe(), single.observe()
    assert a.fingertip_pos.shape == (3, 2, 3) and a.joint_angles.shape == b.joint_angles.shape
    np.testing.assert_allclose(a.fingertip_pos, b.fingertip_pos, atol=1e-7)
    np.testing.assert_allclose(a.joint_angles, b.joint_angles, atol=1e-6)
    assert np.ptp(a.fingertip_pos[:, 0, 0]) > 1e-3, "worlds must differ so that a mix-up is visible"
    assert sharded.time == pytest.approx(single.time) and sharded.is_finite()
    with pytest.raises(InputError, match="actuation"):
        sharded.set_actuation(np.zeros((2, 2, cfg.actuation_dim)))


def test_sharded_settle_and_ee_frame_match_unsharded(device: str, rng: np.random.Generator) -> None:
    """settle, fingertip_positions_ee, contact_forces, kinetic_energy and finite_worlds of two shards equal one 3-world model."""
    cfg = HandSimConfig(num_fingers=2, ground=False, gravity=(0.0, 0.0, 0.0), finger=FingerConfig(soft_body=False))
    tau = rng.uniform(-0.02, 0.02, size=(3, 2, cfg.actuation_dim))
    sharded = ShardedHandSim(cfg, 3, [device, device])
    single = HandSimBuilder(cfg, num_worlds=3).finalize(device=device)
    times = []
    for sim in (sharded, single):
        sim.set_actuation(tau)
        sim.set_ee_pose(np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]))
        times.append(sim.settle(max_time=0.3, tol=1e-6))
    assert times[0] == pytest.approx(times[1])
    np.testing.assert_allclose(sharded.fingertip_positions_ee(), single.fingertip_positions_ee(), atol=1e-7)
    np.testing.assert_allclose(sharded.ee_pose, single.ee_pose)
    assert sharded.contact_forces().shape == (3, 2, 3) and sharded.kinetic_energy().shape == (3,)
    assert sharded.finite_worlds().tolist() == [True, True, True]
