"""Stage 2: contact pull δ and Jacobian tracking."""

from __future__ import annotations

import numpy as np

from softact.hands import QuasiStaticSpineHand
from softact.retarget.config import Stage2Config
from softact.retarget.stage2 import JacobianTracker, clamp_norm, contact_pull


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


def test_tracker_saturates_at_limits() -> None:
    """An unreachable target drives the torques to the limits and no further."""
    hand = QuasiStaticSpineHand()
    lo, hi = hand.actuation_limits()
    tracker = JacobianTracker(hand, Stage2Config())
    target = hand.base_positions * np.array([0.0, 0.0, 0.0]) + np.array([0.0, 0.0, 0.0])
    for _ in range(20):
        tau, _ = tracker.step(target)
    assert np.all(tau >= lo - 1e-15) and np.all(tau <= hi + 1e-15)
    assert np.isclose(np.abs(tau).max(), hi.max())


def test_sequential_and_batched_line_search_agree(rng: np.random.Generator) -> None:
    """A hand without batched Jacobians (e.g. the simulator) gets the same tracking result."""
    hand = QuasiStaticSpineHand()

    class Unbatched:
        """The spine hand behind the plain SoftHandModel surface only."""

        num_fingers, actuation_dim, base_positions = hand.num_fingers, hand.actuation_dim, hand.base_positions
        actuation_limits, rest_actuation = hand.actuation_limits, hand.rest_actuation
        fingertip_positions, fingertip_jacobian = hand.fingertip_positions, hand.fingertip_jacobian

    lo, hi = hand.actuation_limits()
    targets = hand.fingertip_positions(rng.uniform(lo, hi, size=(6, *lo.shape)))
    targets[3] += 0.03  # an unreachable frame exercises backtracking and holding
    fast, slow = JacobianTracker(hand, Stage2Config()), JacobianTracker(Unbatched(), Stage2Config())
    assert fast._batched and not slow._batched
    for tgt in targets:
        ta, pa = fast.step(tgt)
        tb, pb = slow.step(tgt)
        np.testing.assert_allclose(ta, tb, atol=1e-12)
        np.testing.assert_allclose(pa, pb, atol=1e-12)


def test_compiled_trajectory_tracking_matches_per_frame_steps(rng: np.random.Generator) -> None:
    """`track` on the spine hand (compiled path) equals frame-by-frame `step`, limits and holds included."""
    hand = QuasiStaticSpineHand()
    lo, hi = hand.actuation_limits()
    # A smooth random walk of reachable targets, plus frames far out of reach (saturation, holds).
    walk = np.cumsum(rng.normal(scale=0.004, size=(40, *lo.shape)), axis=0)
    targets = hand.fingertip_positions(np.clip(walk, 1.5 * lo, 1.5 * hi))
    targets[25:30] += np.array([0.0, 0.0, -0.05])
    cfg = Stage2Config()
    tracker = JacobianTracker(hand, cfg)
    tau_c, tip_c = tracker.track(targets)
    reference = JacobianTracker(hand, cfg)
    steps = [reference.step(t) for t in targets]
    tau_r, tip_r = np.stack([s[0] for s in steps]), np.stack([s[1] for s in steps])
    assert np.any(np.isclose(np.abs(tau_r), hi[0, 0])), "the case must exercise the torque limits"
    np.testing.assert_allclose(tau_c, tau_r, atol=1e-9)
    np.testing.assert_allclose(tip_c, tip_r, atol=1e-9)
    # The tracker continues from where the trajectory ended, like repeated `step` calls.
    np.testing.assert_allclose(tracker.track(targets[:3])[0], [reference.step(t)[0] for t in targets[:3]], atol=1e-9)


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
