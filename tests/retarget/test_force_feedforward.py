"""Stage 2 pad-centre refinement and contact-force feed-forward (τ += J_θᵀ F)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from softact.errors import ConfigError
from softact.demo import load_demo
from softact.geometry import quat_to_matrix
from softact.hands import QuasiStaticSpineHand
from softact.hands.spine import SpineHandConfig
from softact.retarget import RetargetConfig, Stage2Config, retarget
from softact.retarget.finger_forces import demo_finger_forces
from softact.retarget.pipeline import pad_contact_targets, tracking_hand
from softact.retarget.stage2 import contact_pull, feasible_force, force_feedforward, force_moments, saturation_scale
from softact.synth.tasks import task_spec

DEMOS = Path(__file__).resolve().parents[2] / "demos"


def test_feedforward_equals_finite_difference_jacobian_transpose(rng: np.random.Generator) -> None:
    """τ_ff = J_θᵀ F with J_θ = ∂c/∂θ from central differences of the pad centre in θ = τ/k."""
    hand = QuasiStaticSpineHand()
    pad = tracking_hand(hand, 0.008)
    k = hand.config.joint_stiffness
    act = rng.uniform(-0.03, 0.03, size=(2, 3, hand.actuation_dim))
    forces = rng.normal(size=(2, 3, 3))
    tau = force_feedforward(pad, act, forces, k)
    h = 1e-6  # rad
    fd = np.zeros_like(tau)
    for a in range(hand.actuation_dim):
        e = np.zeros(hand.actuation_dim)
        e[a] = h * k
        dc = (pad.fingertip_positions(act + e) - pad.fingertip_positions(act - e)) / (2 * h)  # ∂c/∂θ_a
        fd[..., a] = np.einsum("tfi,tfi->tf", dc, forces)
    np.testing.assert_allclose(tau, fd, rtol=1e-6, atol=1e-9)


def test_feedforward_of_a_straight_single_joint_finger_is_the_moment_of_the_force() -> None:
    """One joint, straight finger: τ about the joint's x and y axes = axis · (r × F), r from joint to pad centre."""
    cfg = SpineHandConfig(num_fingers=1, num_capsules=2, capsule_length=0.02, tip_offset=0.01, base_radius=0.0)
    pad = tracking_hand(QuasiStaticSpineHand(cfg), 0.004)
    force = np.array([0.3, -0.7, 0.2])
    tau = force_feedforward(pad, np.zeros((1, 1, 2)), force[None, None], cfg.joint_stiffness)[0, 0]
    frame = pad.finger_frames[0]
    r = (0.02 + 0.01 - 0.004) * frame[:, 2]  # joint → pad centre along the straight finger
    moment = np.cross(r, force)
    np.testing.assert_allclose(tau, [frame[:, 0] @ moment, frame[:, 1] @ moment], atol=1e-12)


def test_saturation_scale_keeps_direction_and_reaches_the_limit(rng: np.random.Generator) -> None:
    """The scaled feed-forward stays within the limits, one torque touches a limit unless α = 1."""
    lo, hi = -np.full((50, 6), 0.05), np.full((50, 6), 0.05)
    base = rng.uniform(-0.04, 0.04, size=(50, 6))
    extra = rng.normal(size=(50, 6)) * rng.choice([0.001, 0.1], size=(50, 1))
    alpha = saturation_scale(base, extra, lo, hi)
    out = base + alpha[:, None] * extra
    assert np.all(out <= hi + 1e-15) and np.all(out >= lo - 1e-15)
    partial = alpha < 1
    assert partial.any() and (~partial).any()
    at_limit = np.isclose(np.abs(out[partial]), 0.05, rtol=0, atol=1e-12).any(axis=1)
    assert at_limit.all()


def test_feasible_force_is_the_projection_onto_the_allowed_forces(rng: np.random.Generator) -> None:
    """One torque at its limit: the delivered force is F projected onto that joint's half-space, not 0; a fitting F is kept."""
    moment = rng.normal(size=(1, 4, 3)) * 0.01
    force = rng.normal(size=(1, 3))
    lo, hi = -np.full((1, 4), 0.05), np.full((1, 4), 0.05)
    np.testing.assert_allclose(feasible_force(np.zeros((1, 4)), moment, force, lo, hi), force)  # fits: unchanged
    m0 = moment[0, 0]
    base = np.zeros((1, 4))
    base[0, 0] = 0.05 if m0 @ force[0] > 0 else -0.05  # joint 0 at the limit the force pushes it to
    projected = force[0] - (m0 @ force[0]) / (m0 @ m0) * m0
    assert saturation_scale(base, np.einsum("kaj,kj->ka", moment, force), lo, hi)[0] == 0.0  # scaling gives nothing
    out = feasible_force(base, moment, force, lo, hi)[0]
    tau = base[0] + moment[0] @ out
    assert np.all(np.abs(tau) <= 0.05 + 1e-9)
    if np.all(np.abs(base[0] + moment[0] @ projected) <= 0.05):  # the only active constraint is joint 0's
        np.testing.assert_allclose(out, projected, atol=1e-7)


def test_feasible_force_beats_every_sampled_feasible_force(rng: np.random.Generator) -> None:
    """Against brute force: no feasible force among 20 000 samples is closer to the demanded one."""
    a = 6
    moment = rng.normal(size=(5, a, 3)) * 0.02
    base = rng.uniform(-0.05, 0.05, size=(5, a))
    force = rng.normal(size=(5, 3)) * 2.0
    lo, hi = -np.full((5, a), 0.05), np.full((5, a), 0.05)
    out = feasible_force(base, moment, force, lo, hi)
    for k in range(5):
        cand = rng.uniform(-3, 3, size=(20000, 3)) * np.abs(force[k]).max()
        tau = base[k] + cand @ moment[k].T
        ok = np.all((tau <= 0.05) & (tau >= -0.05), axis=1)
        best = np.min(np.linalg.norm(cand[ok] - force[k], axis=1)) if ok.any() else np.inf
        assert np.all(np.abs(base[k] + moment[k] @ out[k]) <= 0.05 + 1e-9)
        assert np.linalg.norm(out[k] - force[k]) <= best + 1e-9


def test_refinement_lands_the_pad_on_a_single_sphere_contact() -> None:
    """One contact on a sphere: the refined pad-centre target touches the sphere there (c + r n)."""
    c = np.array([[0.02, 0.0, 0.0]])  # on a 2 cm sphere at the origin
    n = c / 0.02
    target = np.array([[0.0, 0.05, 0.03]])
    demo = type("D", (), {"contact_point": c, "contact_force": 2.0 * n, "extras": {"contact_normal": n}})()
    pad_c = pad_contact_targets(demo, 0.008)
    delta = contact_pull(target, np.array([[0.01]]), pad_c, demo.contact_force, decay=50.0, epsilon=1e-12)
    refined = target + delta
    np.testing.assert_allclose(refined, c + 0.008 * n, atol=1e-10)
    assert np.linalg.norm(refined) - 0.02 == pytest.approx(0.008, abs=1e-10)
    # Without contact normals the force on the hand gives the same outward direction here.
    bare = type("D", (), {"contact_point": c, "contact_force": 2.0 * n, "extras": {}})()
    np.testing.assert_allclose(pad_contact_targets(bare, 0.008), c + 0.008 * n, atol=1e-12)


def test_refined_targets_touch_the_object_in_the_shipped_pinch() -> None:
    """On the tripod pinch the refined pad centres lie a pad radius from the sphere (median within 2 mm); kinematic ones do not."""
    demo = load_demo(DEMOS / "tripod_pinch_sphere.npz")
    radius = task_spec("tripod_pinch_sphere").obj.params["radius"]
    frames = np.unique(demo.contact_frame)
    gaps = {}
    for method in ("softact", "kinematic"):
        res = retarget(demo, None, RetargetConfig(method=method))
        rot = quat_to_matrix(res.ee_pose[:, 3:])
        world = np.einsum("tij,tfj->tfi", rot, res.fingertip_target) + res.ee_pose[:, None, :3]
        dist = np.linalg.norm(world - demo.object_pose[:, None, :3], axis=-1) - radius
        gaps[method] = float(np.median(np.abs(dist[frames] - 0.008)))
    assert gaps["softact"] < 0.002
    assert gaps["kinematic"] > 3 * gaps["softact"]


def test_feedforward_is_the_demo_force_through_the_jacobian_and_off_for_kinematic() -> None:
    """softact with gain g adds J_θᵀ F' for F' the force closest to g·(−F_demo, normal part) that fits the limits; kinematic and gain 0 add nothing."""
    demo = load_demo(DEMOS / "bulb_twist.npz")
    base = RetargetConfig()
    on = dataclasses.replace(base, stage2=dataclasses.replace(base.stage2, force_feedforward=0.5))
    res = retarget(demo, None, on)
    off = retarget(demo, None, base)
    np.testing.assert_allclose(res.actuation - res.force_feedforward, off.actuation, atol=1e-12)  # same tracking
    np.testing.assert_array_equal(off.force_feedforward, 0.0)
    np.testing.assert_array_equal(retarget(demo, None, dataclasses.replace(on, method="kinematic")).force_feedforward, 0.0)
    hand = QuasiStaticSpineHand()
    rot_ee = quat_to_matrix(res.ee_pose[:, 3:])
    push = 0.5 * np.einsum("tni,tij->tnj", -demo_finger_forces(demo, res.finger_mapping, normal_only=True), rot_ee)
    moments = force_moments(tracking_hand(hand, 0.008), off.actuation, hand.config.joint_stiffness)
    lo, hi = hand.actuation_limits()
    full = np.einsum("tfai,tfi->tfa", moments, push)
    fits = np.all((off.actuation + full <= hi) & (off.actuation + full >= lo), axis=-1)
    np.testing.assert_allclose(res.force_feedforward[fits], full[fits], atol=1e-12)  # F' = F wherever F fits
    # Elsewhere the feed-forward is J_θᵀ F' (least squares recovers F'), and F' is closer to F than scaling α F.
    got = np.stack([np.linalg.lstsq(moments[t, f], res.force_feedforward[t, f], rcond=None)[0] for t, f in zip(*np.nonzero(~fits))])
    np.testing.assert_allclose(np.einsum("kai,ki->ka", moments[~fits], got), res.force_feedforward[~fits], atol=1e-12)
    gap_new = np.linalg.norm(got - push[~fits], axis=-1)
    gap_old = (1 - saturation_scale(off.actuation, full, lo, hi)[~fits]) * np.linalg.norm(push[~fits], axis=-1)
    assert (~fits).any() and np.all(gap_new <= gap_old + 1e-9) and np.mean(gap_new) < 0.9 * np.mean(gap_old)
    assert np.abs(res.force_feedforward).max() > 1e-3
    assert np.all(res.actuation <= hi + 1e-15) and np.all(res.actuation >= lo - 1e-15)


def test_stage2_force_fields_are_validated() -> None:
    """A negative feed-forward gain or a pad larger than the tip offset is rejected."""
    with pytest.raises(ConfigError, match="force_feedforward"):
        Stage2Config(force_feedforward=-1.0)
    with pytest.raises(ConfigError, match="pad_radius"):
        Stage2Config(pad_radius=-0.001)
    with pytest.raises(ConfigError, match="pad_radius"):
        RetargetConfig(stage2=Stage2Config(pad_radius=0.02))


def test_normal_part_of_the_demo_forces_is_the_squeeze() -> None:
    """normal_only keeps Σ (f·n) n per finger: no tangential part for one contact, the full force's normal projection in sum."""
    demo = load_demo(DEMOS / "tripod_pinch_sphere.npz")
    mapping = np.array([0, 1, 2])
    full = demo_finger_forces(demo, mapping)
    squeeze = demo_finger_forces(demo, mapping, normal_only=True)
    n = np.asarray(demo.extras["contact_normal"], dtype=float)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    f = np.asarray(demo.contact_force, dtype=float)
    # The friction part left over is tangential: the squeeze of each finger and frame is the sum of the normal projections.
    loaded = np.linalg.norm(full, axis=-1) > 0
    friction = np.linalg.norm(f - np.einsum("ki,ki->k", f, n)[:, None] * n, axis=1)
    assert friction.max() > 0.05  # the lift needs friction: the two differ
    assert np.mean(np.linalg.norm(squeeze, axis=-1)[loaded]) < np.mean(np.linalg.norm(full, axis=-1)[loaded])
    np.testing.assert_array_equal(squeeze[~loaded], 0.0)
    t = int(demo.contact_frame[np.argmax(friction)])
    labels = np.asarray(demo.vertex_finger)[np.asarray(demo.extras["contact_vertex"])]
    for i, r in enumerate(mapping):
        sel = (demo.contact_frame == t) & (labels == r)
        expected = np.einsum("ki,ki->k", f[sel], n[sel]) @ n[sel]
        np.testing.assert_allclose(squeeze[t, i], expected, atol=1e-5)


class _PlainHand:
    """A hand exposing only the :class:`SoftHandModel` protocol (no pad model), delegating to a spine."""

    def __init__(self, inner: QuasiStaticSpineHand) -> None:
        self._inner = inner

    @property
    def num_fingers(self) -> int:
        return self._inner.num_fingers

    @property
    def actuation_dim(self) -> int:
        return self._inner.actuation_dim

    @property
    def base_positions(self) -> np.ndarray:
        return self._inner.base_positions

    def actuation_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self._inner.actuation_limits()

    def rest_actuation(self) -> np.ndarray:
        return self._inner.rest_actuation()

    def fingertip_positions(self, actuation: np.ndarray) -> np.ndarray:
        return self._inner.fingertip_positions(actuation)

    def fingertip_jacobian(self, actuation: np.ndarray) -> np.ndarray:
        return self._inner.fingertip_jacobian(actuation)

    def sample_workspace(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self._inner.sample_workspace(n, rng)


def test_hand_without_pad_model_is_pulled_to_the_contacts_themselves() -> None:
    """A protocol-only hand gets pad_radius 0 in the output and refines toward c_j, exactly as a spine hand with pad_radius=0."""
    from softact.hands.base import SoftHandModel

    demo = load_demo(DEMOS / "tripod_pinch_sphere.npz")
    cfg = RetargetConfig()
    plain = _PlainHand(QuasiStaticSpineHand(cfg.hand))
    assert isinstance(plain, SoftHandModel)
    res = retarget(demo, plain, cfg)
    no_pad = retarget(demo, None, dataclasses.replace(cfg, stage2=dataclasses.replace(cfg.stage2, pad_radius=0.0)))
    assert res.hand["pad_radius"] == 0.0
    assert np.abs(res.refinement).max() > 1e-3
    np.testing.assert_allclose(res.refinement, no_pad.refinement, atol=1e-12)
    np.testing.assert_allclose(res.fingertip_target, no_pad.fingertip_target, atol=1e-12)


def test_pad_radius_is_checked_against_the_hand_passed() -> None:
    """A spine hand whose tip_offset is shorter than stage2.pad_radius is rejected (not clamped)."""
    demo = load_demo(DEMOS / "tripod_pinch_sphere.npz")
    short = QuasiStaticSpineHand(SpineHandConfig(tip_offset=0.004))
    with pytest.raises(ConfigError, match=r"stage2\.pad_radius.*tip_offset = 0\.004"):
        retarget(demo, short, RetargetConfig())
    # A pad that fits the hand passed is accepted.
    ok = retarget(demo, short, RetargetConfig(stage2=Stage2Config(pad_radius=0.004)))
    assert ok.hand["pad_radius"] == 0.004 and ok.hand["tip_offset"] == pytest.approx(0.0)


def test_malformed_contact_extras_raise_instead_of_falling_back() -> None:
    """A contact_normal of the wrong shape or an out-of-range contact_vertex in an in-memory demo raises InputError naming the key."""
    from softact.errors import InputError

    demo = load_demo(DEMOS / "tripod_pinch_sphere.npz")
    k = demo.contact_frame.shape[0]
    bad_normal = dataclasses.replace(demo, extras={**demo.extras, "contact_normal": np.ones((k, 2))})
    with pytest.raises(InputError, match=r"key 'contact_normal': expected shape \[K,3\]"):
        retarget(bad_normal, None, RetargetConfig())
    bad_vertex = dataclasses.replace(demo, extras={**demo.extras, "contact_vertex": np.full(k, demo.num_vertices)})
    with pytest.raises(InputError, match=r"key 'contact_vertex': index \d+ out of range"):
        demo_finger_forces(bad_vertex, np.array([0, 1, 2]))


def test_normal_component_without_normals_warns_and_keeps_the_full_force(caplog: pytest.LogCaptureFixture) -> None:
    """force_component='normal' on a demo without contact_normal logs a warning and feeds forward the full force."""
    demo = load_demo(DEMOS / "tripod_pinch_sphere.npz")
    bare = dataclasses.replace(demo, extras={k: v for k, v in demo.extras.items() if k != "contact_normal"})
    mapping = np.array([0, 1, 2])
    with caplog.at_level("WARNING", logger="softact.retarget.finger_forces"):
        squeeze = demo_finger_forces(bare, mapping, normal_only=True)
    assert any("contact_normal" in r.getMessage() for r in caplog.records)
    np.testing.assert_allclose(squeeze, demo_finger_forces(bare, mapping), atol=0)


def test_feedforward_without_vertex_labels_uses_the_bone_fallback() -> None:
    """A demo without vertex_finger still gets the force feed-forward, attributed by the nearest-bone labels Stage 1 uses."""
    from softact.retarget.surface import HandSurface

    demo = load_demo(DEMOS / "bulb_twist.npz")
    unlabelled = dataclasses.replace(demo, vertex_finger=None)
    base = RetargetConfig()
    cfg = dataclasses.replace(base, stage2=dataclasses.replace(base.stage2, force_feedforward=0.5))
    res = retarget(unlabelled, None, cfg)
    off = retarget(unlabelled, None, base)
    assert np.abs(res.force_feedforward).max() > 1e-3
    labels = HandSurface.from_demo(unlabelled).vertex_finger
    push = -demo_finger_forces(unlabelled, res.finger_mapping, normal_only=True, vertex_finger=labels)
    push = 0.5 * np.einsum("tni,tij->tnj", push, quat_to_matrix(res.ee_pose[:, 3:]))
    hand = QuasiStaticSpineHand()
    moments = force_moments(tracking_hand(hand, 0.008), off.actuation, hand.config.joint_stiffness)
    delivered = feasible_force(off.actuation, moments, push, *hand.actuation_limits())
    np.testing.assert_allclose(res.force_feedforward, np.einsum("tfai,tfi->tfa", moments, delivered), atol=1e-12)
