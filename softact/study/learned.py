"""Learning-based retargeting baseline: an inverse model from fingertip keypoints to actuation.

The model is learned from simulated data only: random actuations of one robot finger and the
fingertip positions the hand model gives for them. At retargeting time it maps each aligned human
fingertip (the same reference the kinematic baseline tracks) straight to an actuation, open loop,
with no Jacobian feedback and no force information — the usual shape of learned retargeters.

Training actuations are *smooth spine profiles* rather than independent per-joint torques: per
bending axis, a torque that varies linearly from the first to the last joint
(``τ_j = a + b (j / (J − 1) − ½)``) plus small per-joint noise, over the whole actuation range.

The inverse is instance-based (a nearest-neighbour lookup in the simulated fingertips, as in
learned inverse kinematics from data): over the torque range the study's tasks need the map is
many-to-one — a finger of J joints of stiffness k curls J τ / k, 15 rad at the study's 0.55 N·m
limits, so fingers wound round reach the same tip as others — and a regression network averages
the branches. An MLP fitted over the whole range was no better than predicting the mean fingertip
on its own held-out data (47 mm against a 37 mm spread; sessions 9–10), and one fitted on the
one-to-one posture range (2.5 rad of curl, 2.9 mm held out) could not reach the tasks' targets,
which the kinematic tracker reaches with 0.27 N·m at the 95th percentile (~7 rad of curl; it
missed them by 54–63 mm, session 10). The lookup instead picks one branch: along a trajectory it
takes, among the ``neighbours`` simulated fingertips nearest the target, the one minimising

    ‖tip − target‖² + smoothness · ‖τ − τ_prev‖²

(the previous frame's actuation; the rest actuation before the first frame), so consecutive frames
stay on one branch and the actuation does not jump between windings. On the study's hand
(0.2523 N·m/rad, 0.55 N·m limits) 200 000 samples reach the kinematic references of the power
grasp and the box reorientation to 0.9–2.5 mm RMS per finger (the Jacobian tracker: 6.7–9.4 mm;
the plain nearest neighbour 0.4–1.3 mm); the 99th percentile of the largest frame-to-frame torque
change is 0.33–0.41 N·m, against 1.08–1.10 N·m for the plain nearest neighbour (measured
2026-12-24): the lookup's actuation is jittery where the kinematic tracker's is smooth, the usual
failing of per-frame learned retargeters.

All fingers of the hand are identical up to a rotation about the EE z axis, so one model serves
every finger: inputs are fingertips in the finger's own base frame.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from softact.errors import InputError
from softact.hands.base import SoftHandModel


class KeypointRegressor:
    """Fingertip position → actuation inverse model learned from simulation (scikit-learn style).

    Args:
        samples: Simulated (actuation, fingertip) pairs per finger; a tenth are held out to measure
            :attr:`train_error_`.
        neighbours: Candidates per query: the simulated fingertips nearest the target among which
            the continuity prior chooses.
        smoothness: Weight of the continuity prior, m² per (N·m)² (1e-3: a torque change of 0.1 N·m
            costs as much as 3.2 mm of fingertip distance); 0 gives the plain nearest neighbour.
        profile_noise: Per-joint torque noise around the linear profile, as a fraction of the range.
        max_curl: Largest total bend of a finger about one axis the training profiles aim at, rad
            (a torque span ``k · max_curl / J`` on hands with a ``config.joint_stiffness``, within the
            limits). None (default): the whole actuation range.
        random_state: Seed of the simulated data.

    Attributes:
        tree_: KD-tree over the kept training fingertips ``(n, 3)`` in the finger frame, m.
        actuations_: Their actuations ``(n, A)``, N·m.
        num_joints_: Actuated joints per finger.
        lower_, upper_: Actuation limits ``(A,)`` of one finger, N·m.
        rest_: Rest actuation ``(A,)`` of one finger (the prior before a trajectory's first frame), N·m.
        sample_lower_, sample_upper_: Torque range ``(A,)`` the training profiles span, N·m.
        tip_spread_: RMS distance of the training fingertips from their mean, m (what predicting the mean
            fingertip would miss by; ``train_error_`` should be far below it).
        train_error_: RMS fingertip error of the model's own predictions on held-out samples, m.
    """

    def __init__(
        self,
        *,
        samples: int = 200000,
        neighbours: int = 32,
        smoothness: float = 1e-3,
        profile_noise: float = 0.05,
        max_curl: float | None = None,
        random_state: int = 0,
    ) -> None:
        if samples < 20:
            raise InputError(f"learned baseline: samples must be >= 20, got {samples}")
        if neighbours < 1:
            raise InputError(f"learned baseline: neighbours must be >= 1, got {neighbours}")
        if not smoothness >= 0:
            raise InputError(f"learned baseline: smoothness must be >= 0 m²/(N·m)², got {smoothness}")
        if max_curl is not None and not max_curl > 0:
            raise InputError(f"learned baseline: max_curl must be > 0 rad or None, got {max_curl}")
        self.samples = samples
        self.neighbours = neighbours
        self.smoothness = smoothness
        self.profile_noise = profile_noise
        self.max_curl = max_curl
        self.random_state = random_state

    def sample_actuations(self, lower: np.ndarray, upper: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
        """Smooth random spine profiles within ``[lower, upper]`` ``(A,)``, shape ``(n, A)``."""
        joints = lower.shape[0] // 2
        span = (upper - lower).reshape(joints, 2)[0] / 2.0
        mid = (upper + lower).reshape(joints, 2)[0] / 2.0
        a = rng.uniform(-1.0, 1.0, size=(n, 1, 2))
        b = rng.uniform(-1.0, 1.0, size=(n, 1, 2))
        pos = (np.arange(joints) / max(joints - 1, 1) - 0.5)[None, :, None]
        prof = a + b * pos + rng.normal(0.0, self.profile_noise, size=(n, joints, 2))
        tau = mid + span * prof
        return np.clip(tau.reshape(n, -1), lower, upper)

    def fit(self, hand: SoftHandModel) -> KeypointRegressor:
        """Simulate training pairs on ``hand`` and build the lookup."""
        rng = np.random.default_rng(self.random_state)
        lo, hi = hand.actuation_limits()
        self.lower_, self.upper_ = lo[0].copy(), hi[0].copy()
        self.num_joints_ = lo.shape[1] // 2
        self.rest_ = np.clip(np.asarray(hand.rest_actuation(), dtype=float)[0], self.lower_, self.upper_)
        nf = hand.num_fingers
        self.sample_lower_, self.sample_upper_ = self._sample_range(hand)
        tau = self.sample_actuations(self.sample_lower_, self.sample_upper_, self.samples, rng)  # (n, A)
        # Every finger gets the same actuation; one call returns all fingers' tips.
        tips = hand.fingertip_positions(np.repeat(tau[:, None, :], nf, axis=1))  # (n, N_f, 3)
        self._hand_frames = self._frames(hand)
        self._hand_base = hand.base_positions
        local = self._to_finger_frame(self._hand_frames, self._hand_base, tips)  # (n, N_f, 3)
        # One model serves every finger: the fingers must be identical up to their base rotation.
        spread = float(np.abs(local - local[:, :1]).max())
        if spread > 1e-6 or not (np.array_equal(lo, np.broadcast_to(lo[0], lo.shape))
                                 and np.array_equal(hi, np.broadcast_to(hi[0], hi.shape))):
            raise InputError(f"learned baseline: one keypoint model serves every finger, so the hand's fingers must be "
                             f"identical up to rotation; the same actuation gives fingertips {1e3 * spread:.3f} mm apart "
                             "in the finger frames, or the fingers' torque limits differ")
        x = local[:, 0]
        n_val = max(1, self.samples // 10)
        self.tree_ = cKDTree(x[n_val:])
        self.actuations_ = tau[n_val:]
        pred = self.predict_finger_frame(x[:n_val])
        pred_tips = hand.fingertip_positions(np.repeat(pred[:, None, :], nf, axis=1))[:, 0]
        true_tips = tips[:n_val, 0]
        self.train_error_ = float(np.sqrt(np.mean(np.sum((pred_tips - true_tips) ** 2, axis=-1))))
        self.tip_spread_ = float(np.sqrt(np.mean(np.sum((tips[:, 0] - tips[:, 0].mean(axis=0)) ** 2, axis=-1))))
        return self

    def _sample_range(self, hand: SoftHandModel) -> tuple[np.ndarray, np.ndarray]:
        """The torque range ``(A,), (A,)`` of the training profiles, N·m: the limits, or the ``max_curl`` span within them."""
        config = getattr(hand, "config", None)
        k = getattr(config, "joint_stiffness", None)
        if self.max_curl is None or k is None:
            return self.lower_.copy(), self.upper_.copy()
        span = float(k) * self.max_curl / self.num_joints_
        mid = (self.upper_ + self.lower_) / 2.0
        return np.maximum(self.lower_, mid - span), np.minimum(self.upper_, mid + span)

    @staticmethod
    def _frames(hand: SoftHandModel) -> np.ndarray:
        frames = getattr(hand, "finger_frames", None)
        if frames is None:
            raise ValueError("hand: the learned baseline needs a hand model with finger_frames (N_f, 3, 3)")
        return np.asarray(frames)

    @staticmethod
    def _to_finger_frame(frames: np.ndarray, base: np.ndarray, tips: np.ndarray) -> np.ndarray:
        """EE-frame fingertips ``(..., N_f, 3)`` in each finger's base frame."""
        return np.einsum("fji,...fj->...fi", frames, tips - base)

    def predict_finger_frame(self, x: np.ndarray) -> np.ndarray:
        """Actuation ``(n, A)`` of the nearest simulated fingertip to each target ``(n, 3)`` in a finger's base frame."""
        _, idx = self.tree_.query(np.asarray(x, dtype=float).reshape(-1, 3), k=1)
        return self.actuations_[idx].copy()

    def predict(self, tips: np.ndarray) -> np.ndarray:
        """Actuation ``(..., N_f, A)`` for independent EE-frame fingertip targets ``(..., N_f, 3)`` (nearest neighbour)."""
        t = np.asarray(tips, dtype=float)
        local = self._to_finger_frame(self._hand_frames, self._hand_base, t)
        out = self.predict_finger_frame(local.reshape(-1, 3))
        return out.reshape(*t.shape[:-1], -1)

    def predict_trajectory(self, tips: np.ndarray) -> np.ndarray:
        """Actuation ``(T, N_f, A)`` for a trajectory of EE-frame fingertip targets ``(T, N_f, 3)``, frames in order.

        Each frame takes, among the ``neighbours`` nearest simulated fingertips, the one minimising the
        squared fingertip distance plus ``smoothness`` times the squared torque change from the previous
        frame's choice (from :attr:`rest_` before the first frame).
        """
        t = np.asarray(tips, dtype=float)
        if t.ndim != 3 or t.shape[1:] != (self._hand_frames.shape[0], 3):
            raise InputError(f"tips: expected shape (T, {self._hand_frames.shape[0]}, 3), got {t.shape}")
        local = self._to_finger_frame(self._hand_frames, self._hand_base, t)  # (T, N_f, 3)
        k = min(self.neighbours, self.actuations_.shape[0])
        frames, fingers = t.shape[:2]
        out = np.empty((frames, fingers, self.actuations_.shape[1]))
        for f in range(fingers):
            dist, idx = self.tree_.query(local[:, f], k=k)
            dist, idx = dist.reshape(frames, k), idx.reshape(frames, k)
            prev = self.rest_
            for i in range(frames):
                cand = self.actuations_[idx[i]]  # (k, A)
                cost = dist[i] ** 2 + self.smoothness * np.sum((cand - prev) ** 2, axis=1)
                prev = cand[int(np.argmin(cost))]
                out[i, f] = prev
        return out
