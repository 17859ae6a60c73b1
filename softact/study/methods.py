"""The retargeting methods of the study, by name."""

from __future__ import annotations

import dataclasses

import numpy as np

from softact.demo import Demo
from softact.hands.base import SoftHandModel
from softact.retarget import RetargetConfig, RetargetResult, retarget
from softact.retarget.pipeline import tracking_hand
from softact.study.learned import KeypointRegressor

METHODS: dict[str, str] = {
    "softact": "SoftAct: force-balanced allocation + Stage 2 contact refinement (pad centres pulled onto the demo's contacts)",
    "softact_force": "SoftAct + contact-force feed-forward τ += J_θᵀ F (the demo's squeeze on each finger; where the torque limits bind, the closest force they allow)",
    "softact_no_refine": "SoftAct without Stage 2 refinement",
    "softact_uniform": "SoftAct without force-balanced allocation (uniform loads)",
    "kinematic": "kinematic retargeting (fingertip positions, Jacobian tracking)",
    "learned": "learned keypoint→actuation inverse (nearest-neighbour lookup in simulated fingertips over the whole torque range, with a torque-continuity prior; open loop)",
}
"""Method name → one-line description."""


def method_config(name: str, base: RetargetConfig) -> RetargetConfig:
    """The :class:`RetargetConfig` that implements method ``name`` on top of ``base``."""
    if name == "softact":
        return dataclasses.replace(base, method="softact")
    if name == "softact_force":
        gain = base.stage2.force_feedforward if base.stage2.force_feedforward > 0 else 1.0
        return dataclasses.replace(base, method="softact", stage2=dataclasses.replace(base.stage2, force_feedforward=gain))
    if name == "softact_no_refine":
        return dataclasses.replace(base, method="softact", stage2=dataclasses.replace(base.stage2, refine=False))
    if name == "softact_uniform":
        return dataclasses.replace(base, method="softact", stage1=dataclasses.replace(base.stage1, allocation="uniform"))
    if name in ("kinematic", "learned"):
        return dataclasses.replace(base, method="kinematic")
    raise ValueError(f"method: expected one of {sorted(METHODS)}, got {name!r}")


def run_method(
    name: str, demo: Demo, hand: SoftHandModel, base: RetargetConfig, *, regressor: KeypointRegressor | None = None,
    demo_path: str = "",
) -> RetargetResult:
    """Retarget ``demo`` with method ``name``.

    ``learned`` takes the kinematic baseline's mapping and references and replaces tracking by
    the learned inverse's open-loop actuation along the reference (``regressor`` must be fitted on the point Stage 2 tracks,
    ``tracking_hand(hand, base.stage2.pad_radius)``).
    """
    result = retarget(demo, hand, method_config(name, base), demo_path=demo_path)
    result.method = name
    if name != "learned":
        return result
    if regressor is None:
        raise ValueError("run_method('learned'): pass a KeypointRegressor fitted on this hand's tracked point")
    actuation = regressor.predict_trajectory(result.fingertip_reference)
    actual = tracking_hand(hand, base.stage2.pad_radius).fingertip_positions(actuation)
    err = result.fingertip_reference - actual
    result.actuation = actuation
    result.fingertip_actual = actual
    result.fingertip_target = result.fingertip_reference.copy()
    result.tracking_rmse = np.sqrt(np.mean(np.sum(err**2, axis=-1), axis=0))
    return result
