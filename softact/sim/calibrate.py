"""Calibrate the quasi-static spine model's joint stiffness to the FEM finger.

Every retargeter plans on :class:`~softact.hands.spine.QuasiStaticSpineHand`, the bare spine with
joint angle = torque / stiffness. The FEM finger's soft body adds its own bending stiffness, so the
simulated finger bends less than the bare spine under the same torques (``bend ratio`` ≈ 0.8 for
the built-in finger, :mod:`softact.sim.finger_check`); trajectories planned on the bare spine then
undershoot on the FEM hand. This module fits the one joint stiffness ``k_eff`` for which the
quasi-static spine's fingertips best match the settled FEM fingertips over a set of torque patterns:

- patterns: every actuated joint driven with the same torque of magnitude ``m`` for each ``m`` of
  ``torques``, about the flexion axis (τx), the side axis (τy) and both at once (τx = τy = m / √2);
- FEM side: one finger settled in free space with gravity off (:class:`SimSoftHand`, all patterns
  as parallel worlds), fingertips in the EE frame;
- fit: ``k_eff = argmin_k Σ ‖tip_qs(τ; k) − tip_fem(τ)‖²`` (bounded scalar minimisation).

The result's ``secant_stiffness`` gives, per torque magnitude, the stiffness that alone would
match that magnitude's patterns: equal values mean the stiffening is linear and one ``k_eff``
suffices; values that change with the torque show how far a single number is from the FEM finger.
Plan with the fitted value via ``softact retarget … --set hand.joint_stiffness=K`` (the FEM hand
keeps its physical joints).
"""

from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from softact.errors import InputError
from softact.fileio import atomic_path, write_json_atomic
from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
from softact.sim.config import FingerConfig, HandSimConfig, SolverConfig

log = logging.getLogger(__name__)

AXES = ("x", "y", "xy")
"""Torque patterns per magnitude: flexion axis only, side axis only, both (each m / √2)."""


@dataclass(frozen=True)
class StiffnessFit:
    """Outcome of :func:`fit_joint_stiffness` (SI units)."""

    joint_stiffness: float
    """The FEM finger's joint stiffness (the spine's springs), N·m/rad."""
    effective_stiffness: float
    """Fitted quasi-static joint stiffness ``k_eff``, N·m/rad."""
    torques: tuple[float, ...]
    """Torque magnitudes of the patterns, N·m."""
    secant_stiffness: tuple[float, ...]
    """Per torque magnitude, the stiffness fitted to that magnitude's patterns alone, N·m/rad."""
    rms_error_physical: float
    """RMS fingertip distance quasi-static (physical stiffness) vs FEM over all patterns, m."""
    rms_error_fitted: float
    """The same with ``k_eff``, m."""
    bend_fem: tuple[float, ...]
    """Per pattern (magnitude-major, axes in :data:`AXES` order), settled FEM fingertip displacement, m."""
    bend_quasi_static: tuple[float, ...]
    """Per pattern, the quasi-static spine's displacement at the physical stiffness, m."""

    def to_dict(self) -> dict:
        """JSON-serialisable dict."""
        return asdict(self)


def torque_patterns(torques: tuple[float, ...], num_joints: int) -> np.ndarray:
    """The calibration torques ``(len(torques) · 3, 1, 2 · num_joints)`` N·m (see the module docstring)."""
    rows = []
    for m in torques:
        for axis in AXES:
            tau = np.zeros(2 * num_joints)
            if axis == "x":
                tau[0::2] = m
            elif axis == "y":
                tau[1::2] = m
            else:
                tau[0::2] = tau[1::2] = m / np.sqrt(2.0)
            rows.append(tau)
    return np.asarray(rows)[:, None, :]


def fit_stiffness_to_tips(spine: SpineHandConfig, tau: np.ndarray, tips: np.ndarray, *,
                          bounds: tuple[float, float] | None = None) -> float:
    """The joint stiffness whose quasi-static fingertips best match ``tips`` in least squares.

    Args:
        spine: Geometry of the quasi-static spine (its ``joint_stiffness`` sets the default bounds).
        tau: ``(P, N_f, A)`` torques, N·m.
        tips: ``(P, N_f, 3)`` measured fingertips for those torques (EE frame), m.
        bounds: Search interval, N·m/rad (default 0.2× to 10× ``spine.joint_stiffness``).

    Raises:
        InputError: Shapes that do not match the spine, or non-finite tips.
    """
    a_dim = 2 * (spine.num_capsules - 1)
    if tau.ndim != 3 or tau.shape[1:] != (spine.num_fingers, a_dim):
        raise InputError(f"tau: expected shape (P, {spine.num_fingers}, {a_dim}) N·m, got {tau.shape}")
    if tips.shape != (*tau.shape[:2], 3):
        raise InputError(f"tips: expected shape {(*tau.shape[:2], 3)} m, got {tips.shape}")
    if not np.isfinite(tips).all():
        raise InputError("tips: non-finite fingertip positions (a diverged simulation?)")
    k0 = spine.joint_stiffness
    lo, hi = bounds or (0.2 * k0, 10.0 * k0)
    # θ = τ / k: the spine at stiffness k and torque τ is the spine at k0 and torque τ · k0 / k.
    hand = QuasiStaticSpineHand(dataclasses.replace(spine, torque_limit=float(np.abs(tau).max() * hi / k0 + 1.0)))

    def cost(k: float) -> float:
        return float(((hand.fingertip_positions(tau * (k0 / k)) - tips) ** 2).sum())

    res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * k0})
    return float(res.x)


def fit_joint_stiffness(
    finger: FingerConfig | None = None,
    solver: SolverConfig | None = None,
    *,
    torques: tuple[float, ...] = (0.02, 0.04, 0.06, 0.08),
    settle_time: float = 1.5,
    settle_tol: float = 1.0e-6,
    device: str | None = None,
) -> StiffnessFit:
    """Settle one FEM finger under the calibration torques and fit the quasi-static stiffness.

    Args:
        finger: Finger geometry, spine and mesh; default :class:`FingerConfig()`. Its torque limit is
            raised to the largest calibration torque if below it.
        solver: dt, substeps, iterations; default :class:`SolverConfig()`.
        torques: Torque magnitudes per joint, N·m (each > 0); three patterns per magnitude. The bare
            spine's total curl ``J · m / k`` must stay within half a turn (π), past which the
            fingertip's displacement no longer grows with the bend and the fit is ill-posed; the
            default reaches 2.8 rad, about the largest curl of a demonstrated human finger in contact.
        settle_time: Longest simulated settling time, s.
        settle_tol: Fingertip motion over 20 ms below which the worlds have settled, m.
        device: Warp device ("cpu", "cuda:0"); default Warp's default.

    Raises:
        InputError: An empty or non-positive ``torques``.
    """
    from softact.sim.hand_model import SimSoftHand

    if not torques or any(not m > 0 for m in torques):
        raise InputError(f"torques: expected one or more magnitudes > 0 N·m, got {torques}")
    finger = finger or FingerConfig()
    curl = (finger.num_capsules - 1) * max(torques) / finger.joint_stiffness
    if curl > np.pi:
        raise InputError(f"torques: {max(torques)} N·m on each of {finger.num_capsules - 1} joints of "
                         f"{finger.joint_stiffness} N·m/rad curls the bare spine by {curl:.2f} rad, past half a turn "
                         "(pi), where the fingertip's displacement stops growing with the bend; use smaller torques")
    if finger.torque_limit < max(torques):
        finger = dataclasses.replace(finger, torque_limit=float(max(torques)))
    solver = solver or SolverConfig()
    cfg = HandSimConfig(num_fingers=1, base_radius=0.0, finger=finger, solver=solver, ground=False,
                        gravity=(0.0, 0.0, 0.0), ee_position=(0.0, 0.0, 0.0))
    tau = torque_patterns(tuple(float(m) for m in torques), finger.num_capsules - 1)
    batch = np.concatenate([np.zeros_like(tau[:1]), tau])  # world 0: the relaxed finger
    sim = SimSoftHand(cfg, device=device, max_worlds=len(batch), settle_time=settle_time, settle_tol=settle_tol,
                      warm_start=False)
    tips = sim.fingertip_positions(batch)
    rest_fem, tips_fem = tips[0], tips[1:]
    spine = SpineHandConfig(num_fingers=1, base_radius=0.0, num_capsules=finger.num_capsules,
                            capsule_length=finger.capsule_length, tip_offset=finger.tip_offset,
                            joint_stiffness=finger.joint_stiffness, torque_limit=finger.torque_limit)
    qs = QuasiStaticSpineHand(spine)
    # The FEM finger's rest tip sits a little off the spine model's (the soft cap); compare displacements.
    tips_fem = tips_fem - rest_fem + qs.fingertip_positions(np.zeros_like(tau[0]))
    k_eff = fit_stiffness_to_tips(spine, tau, tips_fem)
    n_axes = len(AXES)
    secant = tuple(fit_stiffness_to_tips(spine, tau[i * n_axes:(i + 1) * n_axes], tips_fem[i * n_axes:(i + 1) * n_axes])
                   for i in range(len(torques)))
    tips_qs = qs.fingertip_positions(tau)
    fitted = QuasiStaticSpineHand(dataclasses.replace(spine, joint_stiffness=k_eff))
    rest_qs = qs.fingertip_positions(np.zeros_like(tau[0]))
    result = StiffnessFit(
        joint_stiffness=finger.joint_stiffness, effective_stiffness=k_eff, torques=tuple(float(m) for m in torques),
        secant_stiffness=secant,
        rms_error_physical=float(np.sqrt(((tips_qs - tips_fem) ** 2).sum(-1).mean())),
        rms_error_fitted=float(np.sqrt(((fitted.fingertip_positions(tau) - tips_fem) ** 2).sum(-1).mean())),
        bend_fem=tuple(float(d) for d in np.linalg.norm(tips_fem - rest_qs, axis=-1)[:, 0]),
        bend_quasi_static=tuple(float(d) for d in np.linalg.norm(tips_qs - rest_qs, axis=-1)[:, 0]),
    )
    log.info("joint stiffness %.3f N·m/rad -> effective %.4f (secant %s); RMS tip error %.2f -> %.2f mm",
             result.joint_stiffness, k_eff, ", ".join(f"{s:.4f}" for s in secant),
             1e3 * result.rms_error_physical, 1e3 * result.rms_error_fitted)
    return result


def write_calibrated_hand(path: str | os.PathLike[str], fit: StiffnessFit, finger: FingerConfig, *, num_fingers: int,
                          base_radius: float, source: dict[str, Any] | None = None) -> SpineHandConfig:
    """Write the quasi-static hand with the fitted stiffness as a ``RetargetConfig`` YAML fragment.

    ``path`` gets ``hand:`` with every :class:`SpineHandConfig` field (``softact retarget DEMO
    --config path``); the fit and ``source`` (what produced it) go to ``path`` with suffix ``.json``.
    Both are written atomically.

    Returns:
        The calibrated hand config.
    """
    import yaml

    hand = SpineHandConfig(num_fingers=num_fingers, base_radius=base_radius, num_capsules=finger.num_capsules,
                           capsule_length=finger.capsule_length, tip_offset=finger.tip_offset,
                           joint_stiffness=round(fit.effective_stiffness, 6), torque_limit=finger.torque_limit)
    fit_path = Path(path).with_suffix(".json")
    header = (f"# Quasi-static spine hand calibrated to the FEM finger (softact validate-sim stiffness): joint stiffness\n"
              f"# {fit.joint_stiffness:g} N·m/rad of the FEM spine -> {hand.joint_stiffness:g} effective; the fit: {fit_path.name}\n")
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(header)
            yaml.safe_dump({"hand": asdict(hand)}, fh, sort_keys=False)
    write_json_atomic(fit_path, {"fit": fit.to_dict(), "hand": asdict(hand),
                                                                       "source": source or {}})
    return hand
