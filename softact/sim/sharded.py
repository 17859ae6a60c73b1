"""Worlds of one scene sharded across several devices (multi-GPU batched simulation).

Worlds are independent, so ``W`` worlds split into contiguous blocks, one :class:`HandSim` per
device, each built from the same config. ``step`` queues every shard's step before waiting for
any: Warp launches (and captured graphs) are asynchronous per CUDA device, so the shards run
concurrently and the host only synchronises at the end. Inputs are split and observations
gathered in world order. A :class:`ShardedHandSim` offers :class:`HandSim`'s per-world interface
for ``W`` worlds — ``set_actuation``, ``set_ee_pose``, ``step``, ``reset``, ``settle``,
``zero_velocities``, ``time``, ``ee_pose``, ``fingertip_positions``, ``fingertip_positions_ee``,
``observe``, ``contact_forces``, ``kinetic_energy``, ``is_finite``, ``finite_worlds`` — but not
its model-level attributes (``model``, ``state_0``, ``layout``, ``device``: those are per shard,
in ``shards``).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence

import numpy as np

from softact.errors import InputError
from softact.sim.config import HandSimConfig
from softact.sim.simulator import HandSim, HandSimBuilder, Observation, settle_worlds

log = logging.getLogger(__name__)


def split_worlds(num_worlds: int, num_shards: int) -> list[tuple[int, int]]:
    """Contiguous ``[start, stop)`` world ranges, sizes differing by at most one (larger first).

    Args:
        num_worlds: Total worlds ``W`` ≥ 1.
        num_shards: Number of devices, 1 ≤ shards ≤ W.
    """
    if num_worlds < 1:
        raise InputError(f"num_worlds: must be >= 1, got {num_worlds}")
    if not 1 <= num_shards <= num_worlds:
        raise InputError(f"devices: need between 1 and num_worlds={num_worlds} devices, got {num_shards}")
    base, extra = divmod(num_worlds, num_shards)
    bounds, start = [], 0
    for k in range(num_shards):
        stop = start + base + (1 if k < extra else 0)
        bounds.append((start, stop))
        start = stop
    return bounds


class ShardedHandSim:
    """``num_worlds`` worlds of ``config`` spread over ``devices`` (e.g. ``["cuda:0", "cuda:1"]``).

    Args:
        config: The scene, identical in every world.
        num_worlds: Total number of worlds ``W``.
        devices: Warp device names, one shard each (the same name may repeat, e.g. for tests).
    """

    def __init__(self, config: HandSimConfig, num_worlds: int, devices: Sequence[str]) -> None:
        self.config = config
        self.num_worlds = int(num_worlds)
        self.devices = list(devices)
        self.bounds = split_worlds(self.num_worlds, len(self.devices))
        self.shards: list[HandSim] = []
        for device, (a, b) in zip(self.devices, self.bounds):
            log.info("building %d worlds on %s", b - a, device)
            self.shards.append(HandSimBuilder(config, num_worlds=b - a).finalize(device=device))

    # -- inputs ----------------------------------------------------------------------------
    def _split(self, name: str, value: np.ndarray, tail: tuple[int, ...]) -> list[np.ndarray]:
        """Broadcast ``value`` to ``(W, *tail)`` and cut it into the shards' blocks."""
        arr = np.asarray(value, dtype=float)
        if arr.shape not in (tail, (self.num_worlds, *tail)):
            raise InputError(f"{name}: expected shape {tail} or ({self.num_worlds}, {', '.join(map(str, tail))}), got {arr.shape}")
        arr = np.broadcast_to(arr, (self.num_worlds, *tail))
        return [arr[a:b] for a, b in self.bounds]

    def set_actuation(self, actuation: np.ndarray) -> None:
        """Bending torques ``(N_f, A)`` (all worlds) or ``(W, N_f, A)``, N·m (see :meth:`HandSim.set_actuation`)."""
        tail = (self.config.num_fingers, self.config.actuation_dim)
        for sim, part in zip(self.shards, self._split("actuation", actuation, tail)):
            sim.set_actuation(part)

    def set_ee_pose(self, position: np.ndarray, quaternion: np.ndarray, *, teleport: bool = False) -> None:
        """Kinematic base pose, position ``(3,)``/``(W, 3)`` m and quaternion (x, y, z, w) ``(4,)``/``(W, 4)``;
        ``teleport`` carries the whole hand (see :meth:`HandSim.set_ee_pose`)."""
        for sim, p, q in zip(self.shards, self._split("position", position, (3,)), self._split("quaternion", quaternion, (4,))):
            sim.set_ee_pose(p, q, teleport=teleport)

    # -- stepping --------------------------------------------------------------------------
    def step(self, num_steps: int = 1) -> None:
        """Advance every world by ``num_steps × dt``: all shards are queued, then synchronised."""
        for _ in range(int(num_steps)):
            for sim in self.shards:
                sim.step(1)
        self.synchronize()

    def synchronize(self) -> None:
        """Wait for every shard's device."""
        import warp as wp

        for sim in self.shards:
            wp.synchronize_device(sim.device)

    def reset(self) -> None:
        """Reset every shard (see :meth:`HandSim.reset`)."""
        for sim in self.shards:
            sim.reset()

    def settle(self, max_time: float = 1.0, tol: float = 1.0e-5, window: float = 0.02,
               kinetic_damping: bool = True) -> float:
        """Step every world until every fingertip moves less than ``tol`` (m) over ``window`` (s); returns the
        simulated time, s (see :func:`~softact.sim.simulator.settle_worlds`: the kinetic-damping test sums
        all shards' worlds, as one model of ``W`` worlds does)."""
        return settle_worlds(self, max_time=max_time, tol=tol, window=window, kinetic_damping=kinetic_damping)

    def zero_velocities(self) -> None:
        """Zero every particle and body velocity on every shard (see :meth:`HandSim.zero_velocities`)."""
        for sim in self.shards:
            sim.zero_velocities()

    # -- observations ----------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time since the last reset, s (equal on every shard)."""
        return self.shards[0].time

    @property
    def ee_pose(self) -> np.ndarray:
        """Kinematic base poses ``(W, 7)``: position, m, and quaternion (x, y, z, w), in world order."""
        return np.concatenate([sim.ee_pose for sim in self.shards], axis=0)

    def _gather(self, method: str) -> np.ndarray:
        """Every shard's ``method()`` result joined along the world axis."""
        return np.concatenate([getattr(sim, method)() for sim in self.shards], axis=0)

    def fingertip_positions(self) -> np.ndarray:
        """Fingertips ``(W, N_f, 3)``, m, world frame, in world order."""
        return self._gather("fingertip_positions")

    def fingertip_positions_ee(self) -> np.ndarray:
        """Fingertips ``(W, N_f, 3)``, m, in each world's EE frame, in world order."""
        return self._gather("fingertip_positions_ee")

    def contact_forces(self) -> np.ndarray:
        """Contact force on each finger ``(W, N_f, 3)``, N, world frame (see :meth:`HandSim.contact_forces`)."""
        return self._gather("contact_forces")

    def kinetic_energy(self) -> np.ndarray:
        """Kinetic energy per world ``(W,)``, J (see :meth:`HandSim.kinetic_energy`)."""
        return self._gather("kinetic_energy")

    def finite_worlds(self) -> np.ndarray:
        """``(W,)`` True for the worlds whose coordinates are all finite."""
        return self._gather("finite_worlds")

    def observe(self) -> Observation:
        """Every shard's :class:`Observation` joined along the world axis."""
        parts = [sim.observe() for sim in self.shards]
        joined = {
            f.name: np.concatenate([getattr(p, f.name) for p in parts], axis=0)
            for f in dataclasses.fields(Observation)
            if f.name != "time"
        }
        return Observation(time=parts[0].time, **joined)

    def is_finite(self) -> bool:
        """True when every shard's coordinates are finite."""
        return all(sim.is_finite() for sim in self.shards)
