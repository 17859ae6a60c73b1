"""Tests of the extrinsic contact estimator on synthetic, exactly balanced pen loads."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from softact.rigid.writing.estimator import EstimatorConfig, ExtrinsicEstimator
from softact.rigid.writing.hand import HandConfig, cross, finger_axes, forward_kinematics
from softact.rigid.writing.sim import GRAVITY
from softact.rigid.writing.tactile import TactileConfig, TactileFrame


def _balanced_scene(tip_friction: np.ndarray, f_tip: float, rng: np.random.Generator) -> tuple:
    """A vertical pen held by three pads with tip force ``f_tip`` and tip friction ``(E, 2)``: inputs of a quasi-static balance.

    Pad forces are the least-norm correction of a 2 N grip that satisfies the pen's force and moment
    balance (nominal mass, lever points at the pads' inner points); joint targets are set so the PD
    torques equal the contact torques; the tactile frame reports each pad's normal component.
    """
    hand, tac, est_cfg = HandConfig(), TactileConfig(), EstimatorConfig()
    E = tip_friction.shape[0]
    u, w = finger_axes()
    q = np.tile(np.array([0.25, -0.35]), (E, 3, 1)) + rng.uniform(-0.03, 0.03, (E, 3, 2))
    pose = forward_kinematics(hand, np.zeros((E, 3)), q, tac.pad_radius)
    point = pose.pad_centre - tac.pad_radius * u                       # (E, 3, 3) inner point of each pad
    offset = est_cfg.pen_radius + tac.taxel_radius
    axis_xy = (point + offset * (-u))[..., :2].mean(1)                 # estimator's axis point (xy)
    a = np.concatenate([axis_xy, point[..., 2].mean(1, keepdims=True)], -1)
    p = np.array([0.0, 0.0, -1.0])
    x_tip = a + est_cfg.tip_length * p
    centre = a + (est_cfg.tip_length - est_cfg.pen_length / 2) * p
    weight = est_cfg.pen_mass * GRAVITY
    tip = np.concatenate([tip_friction, np.full((E, 1), f_tip)], -1)
    F = np.zeros((E, 3, 3))
    for e in range(E):
        base = -2.0 * u + rng.normal(0.0, 0.05, (3, 3))                 # grip, inward (force on the pen)
        # Balance rows: Σ F + tip = (0, 0, weight); Σ (point − x_tip) × F + (centre − x_tip) × (0, 0, −weight) = 0.
        A = np.zeros((6, 9))
        for i in range(3):
            A[:3, 3 * i:3 * i + 3] = np.eye(3)
            r = point[e, i] - x_tip[e]
            A[3:, 3 * i:3 * i + 3] = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        target = np.concatenate([np.array([0.0, 0.0, weight]) - tip[e], -np.cross(centre[e] - x_tip[e], [0.0, 0.0, -weight])])
        f0 = base.reshape(9)
        F[e] = (f0 + np.linalg.lstsq(A, target - A @ f0, rcond=None)[0]).reshape(3, 3)
    tau = np.stack([np.stack([(cross(np.broadcast_to(w[i], (E, 3)), point[:, i] - j[:, i]) * F[:, i]).sum(-1) for j in (pose.mpp, pose.dip)], -1)
                    for i in range(3)], 1)
    kp = np.asarray(hand.kp, float).reshape(3, 2)
    q_target = q + tau / kp
    normal = -u                                                         # pen surface normal at the pads, pointing into the pen
    fn = (F * normal).sum(-1)
    frame = TactileFrame(position=point, force=fn[..., None] * normal, magnitude=fn, in_contact=np.ones((E, 3), bool), valid=np.ones((E, 3), bool),
                         active=np.ones((E, 3, tac.num_taxels), bool), pressure_centre=point)
    return hand, tac, frame, pose, q, q_target, x_tip


@pytest.mark.parametrize("mu", [0.0, 0.15, 0.3])
def test_estimator_recovers_tip_force_with_tip_friction(mu: float) -> None:
    """With exact inputs the tip force is recovered to 0.05 N while the paper drags the tip (friction up to 0.3 f_ext); a strong zero-friction prior under-read it."""
    rng = np.random.default_rng(0)
    E, f_tip = 6, 1.0
    ang = rng.uniform(0, 2 * np.pi, E)
    friction = mu * f_tip * np.stack([np.cos(ang), np.sin(ang)], -1)
    hand, tac, frame, pose, q, q_target, x_tip = _balanced_scene(friction, f_tip, rng)
    est = ExtrinsicEstimator(EstimatorConfig(), hand, E, tac.taxel_radius, plane_height=float(x_tip[0, 2]))
    out = est.update(frame, pose, q, np.zeros_like(q), q_target)
    np.testing.assert_allclose(out.f_ext, f_tip, atol=0.05)
    np.testing.assert_allclose(out.x_ext[:, :2], x_tip[:, :2], atol=1e-4)


def test_tip_estimate_is_held_while_no_pad_touches() -> None:
    """With every pad out of contact the tip estimate holds its last value (flagged invalid) instead of jumping to the world origin."""
    rng = np.random.default_rng(1)
    E = 4
    hand, tac, frame, pose, q, q_target, x_tip = _balanced_scene(np.zeros((E, 2)), 0.5, rng)
    est = ExtrinsicEstimator(EstimatorConfig(), hand, E, tac.taxel_radius, plane_height=float(x_tip[0, 2]))
    # Before any contact: a finite guess between the fingers, not the origin.
    lost = dataclasses.replace(frame, in_contact=np.zeros((E, 3), bool), valid=np.zeros((E, 3), bool), magnitude=np.zeros((E, 3)),
                               force=np.zeros((E, 3, 3)), active=np.zeros_like(frame.active))
    first = est.update(lost, pose, q, np.zeros_like(q), q_target)
    assert not first.x_valid.any()
    np.testing.assert_allclose(first.x_ext[:, :2], x_tip[:, :2], atol=2e-3)
    seen = est.update(frame, pose, q, np.zeros_like(q), q_target)
    assert seen.x_valid.all()
    np.testing.assert_allclose(seen.x_ext[:, :2], x_tip[:, :2], atol=1e-4)
    for _ in range(3):
        held = est.update(lost, pose, q, np.zeros_like(q), q_target)
        assert not held.x_valid.any()
        np.testing.assert_array_equal(held.x_ext, seen.x_ext)
    # One environment regains contact; only it updates. A reset forgets the held tip.
    one = dataclasses.replace(lost, in_contact=frame.in_contact & (np.arange(E) == 0)[:, None], valid=frame.valid,
                              magnitude=np.where(np.arange(E)[:, None] == 0, frame.magnitude, 0.0),
                              force=np.where((np.arange(E) == 0)[:, None, None], frame.force, 0.0))
    out = est.update(one, pose, q, np.zeros_like(q), q_target)
    assert out.x_valid.tolist() == [True, False, False, False]
    est.reset(np.arange(E) == 3)
    assert np.isnan(est.x_prev[3]).all() and np.isfinite(est.x_prev[:3]).all()


@pytest.mark.parametrize(("field", "value"), [("prior_weight", -0.05), ("normal_weight", 0.0), ("tactile_weight", -1.0),
                                              ("tip_friction_weight", float("nan")), ("spread_weight", -1.0), ("contact_force", -0.1)])
def test_estimator_config_rejects_bad_weights(field: str, value: float) -> None:
    """Negative, zero (normal weight) or NaN estimator weights are rejected with the field named."""
    from softact.errors import ConfigError

    with pytest.raises(ConfigError, match=f"^{field}: "):
        EstimatorConfig(**{field: value})
