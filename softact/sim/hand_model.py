"""``SimSoftHand``: the :class:`~softact.hands.SoftHandModel` interface backed by the FEM simulator.

Fingertip positions are the quasi-static equilibria of the simulated hand (soft body, spine,
couplings; gravity as configured; no objects) for held actuations. Each query runs one batch of
independent worlds, one actuation per world, from the rest state until every fingertip moves
less than ``settle_tol`` over 20 ms.

Settling is accelerated without changing the equilibrium: the spine joints use
``settle_joint_damping`` instead of the physical 0.02 N·m·s/rad (damping does not enter a static
balance; with the physical value the spine is a first-order system with a 0.1 s time constant),
and kinetic damping (dynamic relaxation) removes the oscillation that the lower damping leaves.

The Jacobian is a forward finite difference across worlds: world 0 holds the actuation, world
``a + 1`` adds ``fd_step`` to actuation component ``a`` of *every* finger at once. This is exact
for the block-diagonal Jacobian the interface asks for (finger i's tip w.r.t. finger i's
actuation) as long as fingers do not touch each other, which holds in free space; it needs
``A + 1 = 15`` worlds instead of ``N_f A + 1``.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from softact.errors import InputError
from softact.sim.builder import finger_frames
from softact.sim.config import HandSimConfig

log = logging.getLogger(__name__)


class SimSoftHand:
    """Soft hand whose kinematics come from the Newton/VBD simulator.

    Args:
        config: Hand (objects are ignored, the ground is removed). Default ``HandSimConfig()``.
        device: Warp device ("cpu", "cuda:0"); default Warp's default.
        max_worlds: Largest number of worlds simulated at once (queries are chunked).
        settle_time: Longest simulated settling time per query, s.
        settle_tol: Fingertip motion over 20 ms below which a query has settled, m.
        settle_joint_damping: Spine joint damping used while settling, N·m·s/rad.
        fd_step: Finite-difference step of the Jacobian, N·m.
        warm_start: Start each query from the worlds' previous settled state (same batch size)
            instead of the rest state; sequential queries with nearby actuations (retargeting a
            trajectory) then settle in a few tens of ms. The equilibrium of the free finger is
            unique, so the answer agrees with a cold start within the settling tolerance.
    """

    def __init__(
        self,
        config: HandSimConfig | None = None,
        *,
        device: str | None = None,
        max_worlds: int = 64,
        settle_time: float = 1.0,
        settle_tol: float = 2.0e-6,
        settle_joint_damping: float = 0.002,
        fd_step: float = 2.0e-3,
        warm_start: bool = True,
    ) -> None:
        cfg = config or HandSimConfig()
        finger = dataclasses.replace(cfg.finger, joint_damping=settle_joint_damping)
        self.config = dataclasses.replace(cfg, finger=finger, objects=(), ground=False)
        if max_worlds < 1:
            raise InputError(f"max_worlds: expected >= 1, got {max_worlds}")
        if not 0 < fd_step < cfg.finger.torque_limit:
            raise InputError(f"fd_step: expected 0 < fd_step < torque_limit ({cfg.finger.torque_limit} N·m), got {fd_step}")
        self.device = device
        self.max_worlds = int(max_worlds)
        self.settle_time = float(settle_time)
        self.settle_tol = float(settle_tol)
        self.fd_step = float(fd_step)
        self.warm_start = bool(warm_start)
        self._sims: dict[int, object] = {}
        self._base, self._frames = finger_frames(cfg.num_fingers, cfg.base_radius)
        self.last_settle_times: list[float] = []

    # -- SoftHandModel -----------------------------------------------------------------------
    @property
    def num_fingers(self) -> int:
        """Number of robot fingers ``N_f``."""
        return self.config.num_fingers

    @property
    def actuation_dim(self) -> int:
        """Two bending torques per actuated spine joint."""
        return self.config.actuation_dim

    @property
    def base_positions(self) -> np.ndarray:
        """Finger base centres, ``(N_f, 3)``, m, EE frame."""
        return self._base.copy()

    @property
    def finger_frames(self) -> np.ndarray:
        """Rest orientation of each finger base, ``(N_f, 3, 3)``."""
        return self._frames.copy()

    def actuation_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)``, each ``(N_f, A)``, N·m."""
        hi = np.full((self.num_fingers, self.actuation_dim), self.config.finger.torque_limit)
        return -hi, hi

    def rest_actuation(self) -> np.ndarray:
        """Zero torque, ``(N_f, A)``."""
        return np.zeros((self.num_fingers, self.actuation_dim))

    def fingertip_positions(self, actuation: np.ndarray) -> np.ndarray:
        """Settled fingertips, ``(..., N_f, A)`` N·m → ``(..., N_f, 3)`` m, EE frame."""
        a = self._check(actuation)
        flat = a.reshape(-1, self.num_fingers, self.actuation_dim)
        out = np.concatenate([self._settle(flat[i:i + self.max_worlds]) for i in range(0, len(flat), self.max_worlds)])
        return out.reshape(*a.shape[:-2], self.num_fingers, 3)

    def fingertip_jacobian(self, actuation: np.ndarray) -> np.ndarray:
        """Forward-difference ``∂tip/∂τ`` across ``A + 1`` worlds, ``(N_f, A)`` → ``(N_f, 3, A)``, m/(N·m)."""
        return self.fingertip_positions_and_jacobian(actuation)[1]

    def fingertip_positions_and_jacobian(self, actuation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips ``(N_f, 3)`` and Jacobian ``(N_f, 3, A)`` from one batched run."""
        a = self._check(actuation)
        if a.shape != (self.num_fingers, self.actuation_dim):
            raise InputError(f"actuation: expected shape ({self.num_fingers}, {self.actuation_dim}) (N·m), got {a.shape}")
        lo, hi = self.actuation_limits()
        h = np.where(a + self.fd_step <= hi, self.fd_step, -self.fd_step)  # step inward at the upper limit
        batch = np.repeat(a[None], self.actuation_dim + 1, axis=0)
        for k in range(self.actuation_dim):
            batch[k + 1, :, k] += h[:, k]
        tips = self.fingertip_positions(batch)  # (A+1, N_f, 3)
        jac = (tips[1:] - tips[0]).transpose(1, 2, 0) / h[:, None, :]
        return tips[0], jac

    def sample_workspace(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Settled fingertips for ``n`` uniform random actuations, ``(N_f, n, 3)``, m."""
        lo, hi = self.actuation_limits()
        tau = rng.uniform(lo, hi, size=(n, *lo.shape))
        return np.swapaxes(self.fingertip_positions(tau), 0, 1)

    @classmethod
    def from_yaml(cls, path: str | None = None, overrides: tuple[str, ...] = (), **kwargs: object) -> "SimSoftHand":
        """Build from a :class:`HandSimConfig` YAML (e.g. ``configs/sim.yaml``) plus ``key=value`` overrides.

        Keyword arguments go to the constructor (``device``, ``max_worlds``, ...).
        """
        from softact.config import load_config

        return cls(load_config(HandSimConfig, path, overrides), **kwargs)  # type: ignore[arg-type]

    # -- internals ---------------------------------------------------------------------------
    def _check(self, actuation: np.ndarray) -> np.ndarray:
        a = np.asarray(actuation, dtype=float)
        if a.ndim < 2 or a.shape[-2:] != (self.num_fingers, self.actuation_dim):
            raise InputError(f"actuation: expected shape (..., {self.num_fingers}, {self.actuation_dim}) (N·m), got {a.shape}")
        return a

    def simulator(self, num_worlds: int):  # -> HandSim
        """The cached simulator with ``num_worlds`` worlds (built on first use)."""
        if num_worlds not in self._sims:
            from softact.sim.simulator import HandSimBuilder

            self._sims[num_worlds] = HandSimBuilder(self.config, num_worlds).finalize(device=self.device)
        return self._sims[num_worlds]

    def _settle(self, tau: np.ndarray) -> np.ndarray:
        fresh = len(tau) not in self._sims
        sim = self.simulator(len(tau))
        if self.warm_start and not fresh:
            sim.zero_velocities()
        else:
            sim.reset()
        sim.set_actuation(tau)
        t = sim.settle(max_time=self.settle_time, tol=self.settle_tol, window=0.02, kinetic_damping=True)
        self.last_settle_times.append(t)
        if t >= self.settle_time - 1e-9:
            log.warning("SimSoftHand: not settled to %.1e m within %.2f s", self.settle_tol, self.settle_time)
        if not sim.is_finite():
            raise RuntimeError("SimSoftHand: simulation produced NaN")
        return sim.fingertip_positions_ee()
