"""Hold trial: does a simulator's friction keep a squeezed object in the hand under its weight?

The simulator runs with gravity off. The hand closes on the object by position control (the
controller of Eq. 9 with λ = 0, toward fingertip targets ``squeeze`` inside the object) with no
load. Then the object's weight ``m g`` (downward, along −z of the palm frame) and a side-to-side
sweep force along y are applied to the object for ``hold`` seconds, as external forces through
:class:`TeacherInput`, so the load starts from a settled grasp on every
:class:`~softact.rigid.grasp.sim.GraspSimulator`.
With μ = 1 the fingertip friction (capacity μ Σ f_n ≈ 2.5 N for the small can) far exceeds the
weight (0.39 N), so a simulator with static friction must keep the object where it was; with
μ ≈ 0 nothing but the grip geometry holds it and it must slide out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softact.errors import InputError
from softact.rigid.grasp.controller import BlendedController, ControllerGains
from softact.rigid.grasp.hand import force_motor_map
from softact.rigid.grasp.objects import GraspObject
from softact.rigid.grasp.scene import nominal_pose, object_start
from softact.rigid.grasp.sensing import contact_signature
from softact.rigid.grasp.sim import GraspSimulator, TeacherInput

GRAVITY = 9.81
"""Gravitational acceleration used for the applied weight, m/s²."""


@dataclass(frozen=True)
class HoldResult:
    """Outcome of :func:`hold_trial` (positions in m, forces in sensor units)."""

    sag: float
    """Downward displacement of the object centre during the loaded phase, m (positive: slid down)."""
    drift: float
    """Largest distance of the object centre from where it was when the load came on, m."""
    creep_rate: float
    """Downward speed over the last half of the loaded phase, m/s (a sticking grasp gives ≈ 0)."""
    s_loaded: tuple[float, float, float]
    """Mean fingertip pressures s over the loaded phase, sensor units."""
    dropped: bool
    """Whether the simulator reported the object as dropped."""
    held: bool
    """``sag`` below ``tolerance`` and the object not dropped."""


HOLD_TOLERANCE = 0.005
"""Default largest sag of a held object, m (:func:`hold_trial`'s ``tolerance``)."""


def hold_trial(
    sim: GraspSimulator, obj: GraspObject, *, squeeze: float = 0.010, settle: float = 1.0, hold: float = 1.5,
    sweep_force: float = 0.3, sweep_hz: float = 1.0, tolerance: float = HOLD_TOLERANCE, seed: int = 0,
) -> HoldResult:
    """Squeeze ``obj``, then load it with its weight and a sweep; report how far it moved.

    Args:
        sim: The simulator (its ``config.friction`` is the pads' μ).
        obj: Object to hold.
        squeeze: Depth of the fingertip targets inside the object, m.
        settle: Unloaded squeeze before the load comes on, s.
        hold: Loaded phase, s.
        sweep_force: Amplitude of the sinusoidal force along y during the loaded phase, N.
        sweep_hz: Frequency of the sweep, Hz.
        tolerance: Largest sag that still counts as held, m.
        seed: Seed of the sensor noise.

    Returns:
        The :class:`HoldResult`.

    Raises:
        InputError: The simulator has gravity on (the trial applies the weight itself).
    """
    gravity = np.asarray(sim.config.gravity, dtype=float)  # type: ignore[attr-defined]
    if np.any(gravity != 0.0):
        raise InputError(f"hold_trial: build the simulator with SimConfig(gravity=(0, 0, 0)); got gravity={tuple(gravity)} m/s² (the trial applies the weight itself)")
    hand = sim.hand  # type: ignore[attr-defined]
    theta_sq, theta_touch = nominal_pose(hand, obj, squeeze)
    obs = sim.reset(obj, theta_touch, object_start(obj), np.random.default_rng(seed))
    ctl = BlendedController(ControllerGains(), force_motor_map(), sim.control_dt)
    n_settle = round(settle / sim.control_dt)
    n_hold = round(hold / sim.control_dt)
    for _ in range(n_settle):
        obs = sim.step(ctl(theta_sq, np.zeros(3), obs.theta, np.zeros(3), 0.0))
    x_load = obs.object_pos.copy()
    weight = np.array([0.0, 0.0, -obj.mass * GRAVITY])
    z, s_sum, drift = [], np.zeros(3), 0.0
    for k in range(n_hold):
        side = sweep_force * np.sin(2 * np.pi * sweep_hz * k * sim.control_dt)
        load = TeacherInput(object_force=weight + np.array([0.0, side, 0.0]))
        obs = sim.step(ctl(theta_sq, np.zeros(3), obs.theta, np.zeros(3), 0.0), load)
        z.append(obs.object_pos[2])
        s_sum += contact_signature(obs.taxels, sim.normals)[0]  # type: ignore[attr-defined]
        if np.all(np.isfinite(obs.object_pos)):
            drift = max(drift, float(np.linalg.norm(obs.object_pos - x_load)))
        else:
            drift = float("inf")
    z_arr = np.asarray(z)
    sag = float(x_load[2] - z_arr[-1]) if np.isfinite(z_arr[-1]) else float("inf")
    half = len(z_arr) // 2
    creep = float((z_arr[half] - z_arr[-1]) / ((len(z_arr) - 1 - half) * sim.control_dt)) if half > 0 else float("nan")
    dropped = bool(obs.dropped)
    return HoldResult(
        sag=sag, drift=drift, creep_rate=creep, s_loaded=tuple(float(v) for v in s_sum / max(n_hold, 1)),  # type: ignore[arg-type]
        dropped=dropped, held=bool(sag < tolerance and not dropped),
    )
