"""Stage 2: contact pull δ and Jacobian tracking."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.demo import load_demo
from softact.errors import ConfigError
from softact.hands import QuasiStaticSpineHand
from softact.retarget import RetargetConfig, retarget
from softact.retarget.config import Stage2Config
from softact.retarget.pipeline import tracking_hand
from softact.retarget.stage2 import JacobianTracker, clamp_norm, contact_pull

ROOT = Path(__file__).resolve().parents[2]


def test_delta_zero_without_contacts() -> None:
    """No contacts, no adjustment."""
    tips = np.ones((3, 3))
    d = contact_pull(tips, np.zeros((3, 0)), np.zeros((0, 3)), np.zeros((0, 3)), decay=50, epsilon=1e-9)
    np.testing.assert_array_equal(d, 0.0)


def test_delta_points_toward_contacts_and_is_clamped(rng: np.random.Generator) -> None:
    """δ is a convex pull toward the force-weighted contacts; clamping bounds its norm."""
    tips = rng.normal(size=(4, 3)) * 0.02
    contacts = rng.normal(size=(3, 3)) * 0.02
    forces = rng.normal(size=(3, 3))
    dist = np.linalg.norm(tips[:, None] - contacts[None], axis=-1)
    d = contact_pull(tips, dist, contacts, forces, decay=50.0, epsilon=1e-9)
    w = np.linalg.norm(forces, axis=1)[None] * np.exp(-50.0 * dist)
    centre = (w @ contacts) / w.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(tips + d, centre, atol=1e-9)  # lands on the weighted centre
    assert np.all(np.einsum("nd,nd->n", d, centre - tips) > 0)
    c = clamp_norm(d, 0.005)
    assert np.all(np.linalg.norm(c, axis=1) <= 0.005 + 1e-15)
    small = np.linalg.norm(d, axis=1) <= 0.005
    np.testing.assert_allclose(c[small], d[small])
    np.testing.assert_allclose(np.cross(c, d), 0.0, atol=1e-15)


def test_single_contact_pull_is_the_offset() -> None:
    """With one contact the pull is (c − s)·w/(w + ε)."""
    d = contact_pull(np.zeros((1, 3)), np.array([[0.01]]), np.array([[0.0, 0.0, 0.01]]), np.array([[0.0, 0.0, 2.0]]), decay=50.0, epsilon=1e-9)
    np.testing.assert_allclose(d, [[0.0, 0.0, 0.01]], rtol=1e-8)


def test_default_epsilon_makes_the_pull_local() -> None:
    """With the default ε a 1 N contact 1 cm away pulls ~all the way, one 15 cm away (another finger) < 5 %, 6 cm half."""
    eps, lam = Stage2Config().epsilon, Stage2Config().contact_decay
    offset = np.array([[0.0, 0.0, 0.01]])
    fractions = []
    for dist in (0.01, np.log(1.0 / eps) / lam, 0.15):
        d = contact_pull(np.zeros((1, 3)), np.array([[dist]]), offset, np.array([[0.0, 0.0, 1.0]]), decay=lam, epsilon=eps)
        fractions.append(float(d[0, 2] / offset[0, 2]))
    assert fractions[0] > 0.85 and fractions[1] == pytest.approx(0.5) and fractions[2] < 0.05


def test_tracker_reaches_reachable_targets(rng: np.random.Generator) -> None:
    """Targets made by random actuation are reached to sub-0.1 mm within a few frames."""
    hand = QuasiStaticSpineHand()
    lo, hi = hand.actuation_limits()
    target = hand.fingertip_positions(rng.uniform(0.5 * lo, 0.5 * hi))
    tracker = JacobianTracker(hand, Stage2Config(tracking_iterations=3))
    for _ in range(5):
        tau, tip = tracker.step(target)
    assert np.max(np.linalg.norm(tip - target, axis=1)) < 1e-4
    assert np.all(tau >= lo) and np.all(tau <= hi)


def _track_updates(hand: QuasiStaticSpineHand, target: np.ndarray, updates: int, stall_fallback: str = "gradient") -> tuple[np.ndarray, np.ndarray]:
    """One tracker update per frame toward a fixed target: final actuation and the error after each update ``(U, N_f)``."""
    tracker = JacobianTracker(hand, Stage2Config(tracking_iterations=1, stall_fallback=stall_fallback))
    errors = []
    for _ in range(updates):
        tau, tip = tracker.step(target)
        errors.append(np.linalg.norm(tip - target, axis=1))
    return tau, np.array(errors)


def _sampled_best(hand: QuasiStaticSpineHand, target: np.ndarray, rng: np.random.Generator, extra: np.ndarray) -> np.ndarray:
    """Brute force: the smallest fingertip error per finger over 20000 uniform feasible actuations (plus ``extra``)."""
    lo, hi = hand.actuation_limits()
    acts = np.concatenate([rng.uniform(lo, hi, size=(20000, *lo.shape)), extra[None]])
    return np.linalg.norm(hand.fingertip_positions(acts) - target, axis=-1).min(axis=0)


def test_tracker_saturates_at_limits(rng: np.random.Generator) -> None:
    """A target reachable only with every torque at its upper limit: the error never grows, the torques saturate, and the result matches the brute-force best."""
    hand = QuasiStaticSpineHand()
    lo, hi = hand.actuation_limits()
    target = hand.fingertip_positions(hi)  # full inward curl
    tau, errors = _track_updates(hand, target, 200)
    assert np.all(np.diff(errors, axis=0) <= 1e-12)  # non-increasing per update
    assert errors[0].min() > 0.03 and errors[-1].max() < 5e-4
    assert np.all(tau >= lo) and np.all(tau <= hi)
    assert np.all(np.isclose(tau, hi, rtol=0, atol=1e-12).sum(axis=1) >= hand.actuation_dim // 2)
    best = _sampled_best(hand, target, rng, hi)
    np.testing.assert_array_less(errors[-1], best + 5e-4)


def _outside_target(hand: QuasiStaticSpineHand) -> np.ndarray:
    """A target 12 cm radially outside each finger's base and 3 cm up (unreachable), ``(N_f, 3)`` m."""
    radial = hand.base_positions / np.linalg.norm(hand.base_positions, axis=1, keepdims=True)
    return hand.base_positions + 0.12 * radial + np.array([0.0, 0.0, 0.03])


def test_tracker_error_never_grows_on_an_unreachable_target(rng: np.random.Generator) -> None:
    """A target 12 cm outside the hand: the error is non-increasing per update and the torques saturate within the limits."""
    hand = QuasiStaticSpineHand()
    lo, hi = hand.actuation_limits()
    target = _outside_target(hand)
    tau, errors = _track_updates(hand, target, 100)
    assert np.all(np.diff(errors, axis=0) <= 1e-12)
    assert errors[-1].max() < errors[0].min() - 0.02
    assert np.all(tau >= lo) and np.all(tau <= hi)
    assert np.all(np.isclose(np.abs(tau), hi, rtol=0, atol=1e-12).any(axis=1))


def test_tracker_reaches_the_sampled_best_on_an_unreachable_target(rng: np.random.Generator) -> None:
    """On an unreachable target the tracker ends within 2 mm of the brute-force best over sampled feasible actuations."""
    hand = QuasiStaticSpineHand()
    lo, hi = hand.actuation_limits()
    target = _outside_target(hand)
    _, errors = _track_updates(hand, target, 100)
    corners = np.where(np.arange(hand.actuation_dim) % 2 == 0, lo, 0.0)  # every joint curled outward
    np.testing.assert_array_less(errors[-1], _sampled_best(hand, target, rng, corners) + 2e-3)


def test_holding_instead_of_the_gradient_fallback_stalls_on_an_unreachable_target() -> None:
    """With ``stall_fallback="hold"`` (no projected-gradient step) the same target stalls > 10 mm farther than with the fallback."""
    hand = QuasiStaticSpineHand()
    target = _outside_target(hand)
    _, gradient = _track_updates(hand, target, 100)
    _, hold = _track_updates(hand, target, 100, stall_fallback="hold")
    assert np.all(np.diff(hold, axis=0) <= 1e-12)
    assert np.all(hold[-1] > gradient[-1] + 0.01)
    np.testing.assert_array_equal(hold[-1], hold[-20])  # held: no update helps any more


def test_gradient_fallback_leaves_reachable_tracking_unchanged(rng: np.random.Generator) -> None:
    """Where every DLS step lowers the error (reachable targets, a smooth walk), the fallback changes nothing: identical actuation with and without it, on both paths."""
    hand = QuasiStaticSpineHand()
    lo, hi = hand.actuation_limits()
    walk = np.cumsum(rng.normal(scale=0.002, size=(60, *lo.shape)), axis=0)
    targets = hand.fingertip_positions(np.clip(walk, 0.8 * lo, 0.8 * hi))
    results = {}
    for mode in ("gradient", "hold"):
        # Within ~20 µm of a target the null-space pull can outweigh the remaining error, so a DLS
        # step may stop lowering it (a stall, where the fallback does act); a 0.1 mm tolerance
        # stops the updates before that.
        cfg = Stage2Config(stall_fallback=mode, tolerance=1e-4)
        per_frame = JacobianTracker(hand, cfg)
        steps = np.stack([per_frame.step(t)[0] for t in targets])
        compiled = JacobianTracker(hand, cfg).track(targets)[0]
        results[mode] = (steps, compiled)
    np.testing.assert_array_equal(results["gradient"][0], results["hold"][0])
    np.testing.assert_array_equal(results["gradient"][1], results["hold"][1])
    assert np.abs(np.diff(results["gradient"][0], axis=0)).max() > 1e-3  # the fingers do move


def test_stall_fallback_is_validated() -> None:
    """An unknown ``stall_fallback`` is a configuration error naming the field."""
    with pytest.raises(ConfigError, match="stall_fallback"):
        Stage2Config(stall_fallback="trust-region")


@pytest.mark.parametrize("stall_fallback", ["gradient", "hold"])
def test_sequential_and_batched_line_search_agree(rng: np.random.Generator, stall_fallback: str) -> None:
    """A hand without batched Jacobians (e.g. the simulator) gets the same tracking result, with one Jacobian per update."""
    hand = QuasiStaticSpineHand()
    calls = {"jacobian": 0, "positions": 0}

    class Unbatched:
        """The spine hand behind the plain SoftHandModel surface only."""

        num_fingers, actuation_dim, base_positions = hand.num_fingers, hand.actuation_dim, hand.base_positions
        actuation_limits, rest_actuation = hand.actuation_limits, hand.rest_actuation
        def fingertip_positions(self, actuation: np.ndarray) -> np.ndarray:
            calls["positions"] += 1
            return hand.fingertip_positions(actuation)

        def fingertip_jacobian(self, actuation: np.ndarray) -> np.ndarray:
            calls["jacobian"] += 1
            return hand.fingertip_jacobian(actuation)

    lo, hi = hand.actuation_limits()
    targets = hand.fingertip_positions(rng.uniform(lo, hi, size=(6, *lo.shape)))
    targets[3] += 0.03  # an unreachable frame exercises backtracking and holding
    cfg = Stage2Config(stall_fallback=stall_fallback)
    fast, slow = JacobianTracker(hand, cfg), JacobianTracker(Unbatched(), cfg)
    assert fast._batched and not slow._batched
    for tgt in targets:
        ta, pa = fast.step(tgt)
        tb, pb = slow.step(tgt)
        np.testing.assert_allclose(ta, tb, atol=1e-12)
        np.testing.assert_allclose(pa, pb, atol=1e-12)
    # Candidates cost fingertips only: at most one Jacobian per line search (two with the gradient fallback) plus the
    # first frame's, and fewer Jacobians than fingertip reads (each Jacobian call also reads the fingertips).
    assert calls["jacobian"] <= 1 + len(targets) * cfg.tracking_iterations * (2 if stall_fallback == "gradient" else 1)
    assert calls["positions"] > calls["jacobian"]


@pytest.mark.parametrize("stall_fallback", ["gradient", "hold"])
def test_compiled_trajectory_tracking_matches_per_frame_steps(rng: np.random.Generator, stall_fallback: str) -> None:
    """`track` on the spine hand (compiled path) equals frame-by-frame `step`, limits, holds and the gradient fallback included."""
    hand = QuasiStaticSpineHand()
    lo, hi = hand.actuation_limits()
    # A smooth random walk of reachable targets, plus frames far out of reach (saturation, holds).
    walk = np.cumsum(rng.normal(scale=0.004, size=(40, *lo.shape)), axis=0)
    targets = hand.fingertip_positions(np.clip(walk, 1.5 * lo, 1.5 * hi))
    targets[25:30] += np.array([0.0, 0.0, -0.05])
    cfg = Stage2Config(stall_fallback=stall_fallback)
    tracker = JacobianTracker(hand, cfg)
    tau_c, tip_c = tracker.track(targets)
    other = JacobianTracker(hand, Stage2Config(stall_fallback="hold" if stall_fallback == "gradient" else "gradient"))
    assert np.abs(other.track(targets)[0] - tau_c).max() > 1e-4, "the case must exercise the gradient fallback"
    reference = JacobianTracker(hand, cfg)
    steps = [reference.step(t) for t in targets]
    tau_r, tip_r = np.stack([s[0] for s in steps]), np.stack([s[1] for s in steps])
    assert np.any(np.isclose(np.abs(tau_r), hi[0, 0])), "the case must exercise the torque limits"
    np.testing.assert_allclose(tau_c, tau_r, atol=1e-9)
    np.testing.assert_allclose(tip_c, tip_r, atol=1e-9)
    # The tracker continues from where the trajectory ended, like repeated `step` calls.
    np.testing.assert_allclose(tracker.track(targets[:3])[0], [reference.step(t)[0] for t in targets[:3]], atol=1e-9)


def test_compiled_and_per_frame_paths_agree_on_a_shipped_demo() -> None:
    """On the shipped tripod pinch's Stage 2 targets (partly unreachable: many fallback steps) both tracking paths agree to 1e-8 N·m (rounding)."""
    result = retarget(load_demo(ROOT / "demos" / "tripod_pinch_sphere.npz"))
    targets = result.fingertip_target
    cfg = RetargetConfig()
    hand = tracking_hand(QuasiStaticSpineHand(cfg.hand), cfg.stage2.pad_radius)
    reference = JacobianTracker(hand, cfg.stage2)
    steps = np.stack([reference.step(t)[0] for t in targets])
    tau_c, _ = JacobianTracker(hand, cfg.stage2).track(targets)
    np.testing.assert_allclose(tau_c, steps, rtol=0, atol=1e-8)
    np.testing.assert_allclose(tau_c, result.actuation, rtol=0, atol=0)  # what `retarget` ships is the compiled path


def test_contact_pull_over_frames_equals_per_frame(rng: np.random.Generator) -> None:
    """The all-frames form sums each frame's own contacts and gives zero on frames without any."""
    n_t, n, k = 7, 3, 25
    tips = rng.normal(size=(n_t, n, 3))
    frame = rng.choice([0, 2, 3, 6], size=k)
    pts, frc, dist = rng.normal(size=(k, 3)), rng.normal(size=(k, 3)), rng.uniform(0, 0.05, size=(n, k))
    both = contact_pull(tips, dist, pts, frc, decay=50.0, epsilon=1e-9, contact_frame=frame)
    for t in range(n_t):
        m = frame == t
        one = contact_pull(tips[t], dist[:, m], pts[m], frc[m], decay=50.0, epsilon=1e-9)
        np.testing.assert_allclose(both[t], one, rtol=1e-12, atol=1e-15)
    assert np.all(both[[1, 4, 5]] == 0.0)
