"""Learning-based retargeting baseline: a regressor from fingertip keypoints to actuation.

The regressor is trained on simulated data only: random actuations of one robot finger and the
fingertip positions the hand model gives for them. At retargeting time it maps each aligned human
fingertip (the same reference the kinematic baseline tracks) straight to an actuation, open loop,
with no Jacobian feedback and no force information — the usual shape of learned retargeters.

Training actuations are *smooth spine profiles* rather than independent per-joint torques: per
bending axis, a torque that varies linearly from the first to the last joint
(``τ_j = a + b (j / (J − 1) − ½)``) plus small per-joint noise. Uniform per-joint sampling makes
the inverse map hopelessly many-to-one (14 torques for a 3-D tip); the linear profile keeps it
nearly one-to-one while covering the reachable volume.

The profiles span the *posture* torques, not the actuation limits: a joint of stiffness k bends
τ / k, so a uniform torque τ curls a finger of J joints by J τ / k, and the limits a study sets for
contact forces (0.55 N·m, 7 × 2.75 rad of curl) would fill the training set with fingers wound
round several times, whose tips are a many-to-one tangle no regressor can invert (held-out
fingertip error 47 mm, worse than the 37 mm spread of the tips about their mean). Each bending
axis's mid-profile torque therefore spans at most ``k · max_curl / J`` (``max_curl`` = 2.5 rad; the
linear profile's ends reach 1.5× that, and the shipped demos' largest contact curl is 2.9 rad), within
the limits. With the study's 0.55 N·m limits, 20 000 samples and 500 epochs the held-out fingertip
error is 2.9 mm against a 60 mm spread (7.9 mm at π, 2.1 mm at 2 rad; measured 2026-12-22). But the
study's mapped targets need more: the kinematic tracker reaches them with torques of 0.27 N·m at the
95th percentile (about 7 rad of curl per finger on the quasi-static hand), outside this range, so on
the tasks this baseline misses by 54–63 mm (docs/results.md; the whole-range version, no better than
the mean on its own data, missed by 37–53 mm in session 9). A baseline that reaches them needs an inverse that stays
one-to-one over the whole torque range (e.g. nearest neighbours in a dense sample, or a mixture model).

All fingers of the hand are identical up to a rotation about the EE z axis, so one model serves
every finger: inputs are fingertips in the finger's own base frame.
"""

from __future__ import annotations

import numpy as np
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

from softact.errors import InputError
from softact.hands.base import SoftHandModel


class KeypointRegressor:
    """Fingertip position → actuation regressor (scikit-learn style).

    Args:
        hidden_layer_sizes: Hidden units of the MLP.
        samples: Simulated training pairs per finger.
        profile_noise: Per-joint torque noise around the linear profile, as a fraction of the limit.
        max_curl: Largest total bend of a finger about one axis that the training profiles aim at, rad
            (sets the sampled torque span ``k · max_curl / J`` on hands with a ``config.joint_stiffness``;
            hands without one are sampled over their actuation limits). None: the actuation limits.
        alpha: L2 penalty of the MLP.
        max_iter: Training epochs (Adam).
        random_state: Seed of the data and the MLP.

    Attributes:
        model_: The fitted :class:`sklearn.neural_network.MLPRegressor`.
        x_scaler_: Input standardisation. num_joints_: Actuated joints per finger.
        lower_, upper_: Actuation limits ``(A,)`` of one finger, N·m.
        sample_lower_, sample_upper_: Torque range ``(A,)`` the training profiles span, N·m.
        tip_spread_: RMS distance of the training fingertips from their mean, m (what predicting the mean
            fingertip would miss by; ``train_error_`` should be far below it).
        train_error_: RMS fingertip error of the regressor's own predictions on held-out samples, m.
    """

    def __init__(
        self,
        *,
        hidden_layer_sizes: tuple[int, ...] = (128, 128),
        samples: int = 20000,
        profile_noise: float = 0.05,
        max_curl: float | None = 2.5,
        alpha: float = 1e-4,
        max_iter: int = 500,
        random_state: int = 0,
    ) -> None:
        self.hidden_layer_sizes = hidden_layer_sizes
        self.samples = samples
        self.profile_noise = profile_noise
        if max_curl is not None and not max_curl > 0:
            raise InputError(f"learned baseline: max_curl must be > 0 rad or None, got {max_curl}")
        self.max_curl = max_curl
        self.alpha = alpha
        self.max_iter = max_iter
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
        """Simulate training pairs on ``hand`` and fit the MLP."""
        rng = np.random.default_rng(self.random_state)
        lo, hi = hand.actuation_limits()
        self.lower_, self.upper_ = lo[0].copy(), hi[0].copy()
        self.num_joints_ = lo.shape[1] // 2
        nf = hand.num_fingers
        self.sample_lower_, self.sample_upper_ = self._sample_range(hand)
        tau = self.sample_actuations(self.sample_lower_, self.sample_upper_, self.samples, rng)  # (n, A)
        # Every finger gets the same actuation; one call returns all fingers' tips.
        tips = hand.fingertip_positions(np.repeat(tau[:, None, :], nf, axis=1))  # (n, N_f, 3)
        self._hand_frames = self._frames(hand)
        self._hand_base = hand.base_positions
        local = self._to_finger_frame(self._hand_frames, self._hand_base, tips)  # (n, N_f, 3)
        # One regressor serves every finger: the fingers must be identical up to their base rotation.
        spread = float(np.abs(local - local[:, :1]).max())
        if spread > 1e-6 or not (np.array_equal(lo, np.broadcast_to(lo[0], lo.shape))
                                 and np.array_equal(hi, np.broadcast_to(hi[0], hi.shape))):
            raise InputError(f"learned baseline: one keypoint regressor serves every finger, so the hand's fingers must be "
                             f"identical up to rotation; the same actuation gives fingertips {1e3 * spread:.3f} mm apart "
                             "in the finger frames, or the fingers' torque limits differ")
        x = local[:, 0]
        n_val = max(1, self.samples // 10)
        self.x_scaler_ = StandardScaler().fit(x[n_val:])
        self.model_ = MLPRegressor(
            hidden_layer_sizes=self.hidden_layer_sizes, alpha=self.alpha, max_iter=self.max_iter,
            random_state=self.random_state, early_stopping=False,
        )
        scale = (self.upper_ - self.lower_) / 2.0
        self._y_mid, self._y_scale = (self.upper_ + self.lower_) / 2.0, np.where(scale > 0, scale, 1.0)
        self.model_.fit(self.x_scaler_.transform(x[n_val:]), (tau[n_val:] - self._y_mid) / self._y_scale)
        pred = self.predict_finger_frame(x[:n_val])
        pred_tips = hand.fingertip_positions(np.repeat(pred[:, None, :], nf, axis=1))[:, 0]
        true_tips = tips[:n_val, 0]
        self.train_error_ = float(np.sqrt(np.mean(np.sum((pred_tips - true_tips) ** 2, axis=-1))))
        self.tip_spread_ = float(np.sqrt(np.mean(np.sum((tips[:, 0] - tips[:, 0].mean(axis=0)) ** 2, axis=-1))))
        return self

    def _sample_range(self, hand: SoftHandModel) -> tuple[np.ndarray, np.ndarray]:
        """The torque range ``(A,), (A,)`` of the training profiles: the posture span within the limits, N·m."""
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
        """Actuation ``(n, A)`` for fingertips ``(n, 3)`` in a finger's base frame."""
        y = self.model_.predict(self.x_scaler_.transform(np.asarray(x, dtype=float).reshape(-1, 3)))
        return np.clip(self._y_mid + self._y_scale * y.reshape(-1, self.lower_.shape[0]), self.lower_, self.upper_)

    def predict(self, tips: np.ndarray) -> np.ndarray:
        """Actuation ``(..., N_f, A)`` for EE-frame fingertip targets ``(..., N_f, 3)`` of the fitted hand."""
        t = np.asarray(tips, dtype=float)
        local = self._to_finger_frame(self._hand_frames, self._hand_base, t)
        out = self.predict_finger_frame(local.reshape(-1, 3))
        return out.reshape(*t.shape[:-1], -1)
