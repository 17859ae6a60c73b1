"""Evaluation metrics of Sauser et al. (2012) §4.4 over a recorded perturbation trial.

All take samples at a fixed period (20 ms in the paper). Range and contact error take the samples
already filtered to those "within the model" (Eq. 8, see :func:`within_model`); shakiness takes the
whole trace and the filter as a mask, since its speeds must come from consecutive samples.
"""

from __future__ import annotations

import numpy as np

from softact.errors import InputError
from softact.rigid.grasp.hand import FLEX_JOINTS

GROUPS = ("thumb_opposition", "thumb", "index", "middle")
"""Range-of-motion groups: the opposition joint, then each digit's two flexion joints summed."""


def within_model(lam: np.ndarray, beta: float = 2.0) -> np.ndarray:
    """Samples whose blend factor λ (Eq. 8) is at least ``exp(-½ β²)``: the pose is within β
    standard deviations of the model's prediction."""
    return np.asarray(lam, dtype=float) >= np.exp(-0.5 * beta**2)


def range_of_motion(theta: np.ndarray) -> np.ndarray:
    """Range of motion per group, degrees.

    Args:
        theta: ``(N, 7)`` joint angles, rad.

    Returns:
        ``(4,)``: thumb opposition range, then for thumb, index, middle the sum of the ranges
        (max − min) of the digit's two flexion joints. Zeros when ``N = 0``: a trial with no
        sample within the model made no usable motion, the worst outcome, and it must count as
        such in the study's means and tests instead of dropping out of them as a NaN would.
    """
    th = np.asarray(theta, dtype=float)
    if th.ndim != 2 or th.shape[1] != 7:
        raise InputError(f"range_of_motion: theta must be (N, 7) rad, got {th.shape}")
    if th.shape[0] == 0:
        return np.zeros(4)
    rng = np.rad2deg(th.max(axis=0) - th.min(axis=0))
    return np.array([rng[0]] + [rng[a] + rng[b] for a, b in FLEX_JOINTS])


def time_in_force_closure(in_contact: np.ndarray, closed: np.ndarray) -> float:
    """Percentage of samples with all fingertips in contact and the grasp in force closure.

    Args:
        in_contact: ``(N, N_f)`` booleans (``s_j > 0`` in the paper: above the no-contact level).
        closed: ``(N,)`` booleans from a force-closure test.
    """
    c = np.asarray(in_contact, dtype=bool)
    f = np.asarray(closed, dtype=bool)
    if c.ndim != 2 or f.shape != (c.shape[0],):
        raise InputError(f"time_in_force_closure: in_contact (N, N_f) and closed (N,) expected, got {c.shape}, {f.shape}")
    if c.shape[0] == 0:
        return float("nan")
    return 100.0 * float(np.mean(c.all(axis=1) & f))


def contact_error(s: np.ndarray, s_hat: np.ndarray) -> float:
    """Mean L1 distance between measured and predicted fingertip pressures, sensor units.

    NaN when ``N = 0`` (no sample within the model): the error has no value then, and the study
    reports such trials as failures of this metric (``Study.collect``'s ``missing``) rather than
    giving them a number.
    """
    s, s_hat = np.asarray(s, dtype=float), np.asarray(s_hat, dtype=float)
    if s.shape != s_hat.shape or s.ndim != 2:
        raise InputError(f"contact_error: s and s_hat must both be (N, N_s), got {s.shape}, {s_hat.shape}")
    if s.shape[0] == 0:
        return float("nan")
    return float(np.abs(s - s_hat).sum(axis=1).mean())


def shakiness(theta: np.ndarray, dt: float, window: float = 0.4, keep: np.ndarray | None = None) -> float:
    """Mean of ``|θ̇| − |θ̇_smooth|`` over samples and joints, deg/s (§4.4).

    ``θ̇`` is the finite-difference joint speed of consecutive samples of the whole (contiguous)
    trace; ``θ̇_smooth`` its centred moving average over ``window`` seconds of that trace (edges use
    the samples available). Only the average is restricted to ``keep``: a speed sample (the step
    from sample ``i`` to ``i + 1``) counts when both of its samples are kept. Differencing the
    kept samples alone would turn every gap between kept runs into one step over ``dt`` and count
    the motion made during the gap as a jerk.

    Args:
        theta: ``(N, n)`` joint angles, rad, sampled every ``dt``.
        dt: Sample period, s.
        window: Smoothing window, s.
        keep: ``(N,)`` booleans, the samples the average is taken over (the samples "within
            the model", Eq. 8, in the paper's metric); ``None`` keeps all.

    Returns:
        The shakiness, deg/s; NaN when fewer than two speed samples are kept.
    """
    th = np.rad2deg(np.asarray(theta, dtype=float))
    if th.ndim != 2 or dt <= 0:
        raise InputError(f"shakiness: theta must be (N, n) and dt > 0 s, got {th.shape}, dt={dt}")
    if keep is None:
        k = np.ones(th.shape[0], dtype=bool)
    else:
        k = np.asarray(keep, dtype=bool)
        if k.shape != (th.shape[0],):
            raise InputError(f"shakiness: keep must be ({th.shape[0]},) booleans like theta's rows, got {k.shape}")
    if th.shape[0] < 3:
        return float("nan")
    vel = np.diff(th, axis=0) / dt
    w = max(1, int(round(window / dt)))
    n = vel.shape[0]
    csum = np.vstack([np.zeros((1, vel.shape[1])), np.cumsum(vel, axis=0)])
    lo = np.clip(np.arange(n) - (w - 1) // 2, 0, n)
    hi = np.clip(np.arange(n) + w // 2 + 1, 0, n)
    smooth = (csum[hi] - csum[lo]) / (hi - lo)[:, None]
    step_kept = k[:-1] & k[1:]
    if step_kept.sum() < 2:
        return float("nan")
    return float(np.mean((np.abs(vel) - np.abs(smooth))[step_kept]))
