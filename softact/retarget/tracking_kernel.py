"""Compiled Stage 2 tracking of a whole trajectory on the quasi-static spine hand.

The same control law, line search and stopping rules as :class:`softact.retarget.stage2.JacobianTracker`
(which runs on any :class:`~softact.hands.SoftHandModel`), fused into one numba loop over fingers
and frames for the analytic spine model. Fingers are independent (a fingertip depends on its own
torques only), so each finger's trajectory is tracked on its own. ``tests/retarget`` checks that
both paths agree to round-off.
"""

from __future__ import annotations

import numba
import numpy as np

from softact.hands.spine_kernels import spine_tip, spine_tip_jacobian


@numba.njit(cache=True, inline="always")
def _solve_spd3(m: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """``x = m⁻¹ b`` for a symmetric positive-definite 3×3 ``m`` (Cholesky)."""
    l00 = np.sqrt(m[0, 0])
    l10 = m[1, 0] / l00
    l20 = m[2, 0] / l00
    l11 = np.sqrt(m[1, 1] - l10 * l10)
    l21 = (m[2, 1] - l20 * l10) / l11
    l22 = np.sqrt(m[2, 2] - l20 * l20 - l21 * l21)
    y0 = b[0] / l00
    y1 = (b[1] - l10 * y0) / l11
    y2 = (b[2] - l20 * y0 - l21 * y1) / l22
    x[2] = y2 / l22
    x[1] = (y1 - l21 * x[2]) / l11
    x[0] = (y0 - l10 * x[1] - l20 * x[2]) / l00


@numba.njit(cache=True)
def _dls(
    jac: np.ndarray, err: np.ndarray, tau: np.ndarray, rest: np.ndarray, mask: np.ndarray,
    gain: float, mu2: float, null_gain: float, out: np.ndarray,
) -> None:
    """``g Jᵀ(JJᵀ + μ²I)⁻¹ e + k_n (I − J⁺J)(τ_rest − τ)`` with the columns where ``mask`` is False zeroed."""
    a = tau.shape[0]
    jm = np.empty((3, a))
    for i in range(3):
        for c in range(a):
            jm[i, c] = jac[i, c] if mask[c] else 0.0
    jjt = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for c in range(a):
                s += jm[i, c] * jm[j, c]
            jjt[i, j] = s + (mu2 if i == j else 0.0)
    sol = np.empty(3)
    _solve_spd3(jjt, err, sol)
    for c in range(a):
        out[c] = gain * (jm[0, c] * sol[0] + jm[1, c] * sol[1] + jm[2, c] * sol[2])
    if null_gain > 0.0:
        v = rest - tau
        u = np.zeros(3)
        for i in range(3):
            for c in range(a):
                u[i] += jm[i, c] * v[c]
        w = np.empty(3)
        _solve_spd3(jjt, u, w)
        for c in range(a):
            out[c] += null_gain * (v[c] - (jm[0, c] * w[0] + jm[1, c] * w[1] + jm[2, c] * w[2]))


@numba.njit(cache=True)
def _gradient_step(jac: np.ndarray, err: np.ndarray, tau: np.ndarray, lower: np.ndarray, upper: np.ndarray, out: np.ndarray) -> bool:
    """``out = d / ‖J_P‖_F²``, ``d = P Jᵀ e`` (components pushing a torque at its limit further zeroed,
    ``J_P`` the other columns); False if d = 0 (see ``JacobianTracker._gradient_step``)."""
    a = tau.shape[0]
    fro = 0.0
    nonzero = False
    for c in range(a):
        s = jac[0, c] * err[0] + jac[1, c] * err[1] + jac[2, c] * err[2]
        if (tau[c] >= upper[c] and s > 0.0) or (tau[c] <= lower[c] and s < 0.0):
            s = 0.0
        else:
            fro += jac[0, c] * jac[0, c] + jac[1, c] * jac[1, c] + jac[2, c] * jac[2, c]
        out[c] = s
        nonzero = nonzero or s != 0.0
    if not nonzero:
        return False
    for c in range(a):
        out[c] /= fro
    return True


@numba.njit(cache=True)
def _search(
    tau: np.ndarray, dtau: np.ndarray, factors: np.ndarray, lower: np.ndarray, upper: np.ndarray, target: np.ndarray,
    old_err: float, strict: bool, frames: np.ndarray, joint1: np.ndarray, lengths: np.ndarray, stiffness: float,
    cand: np.ndarray, cand_tip: np.ndarray,
) -> float:
    """Put into ``cand`` the longest ``clip(τ + factor Δτ)`` whose error is at most ``old_err + 1e-12`` (below
    ``old_err − 1e-12`` if ``strict``) and return that error, m; ``inf`` if no factor qualifies."""
    a = tau.shape[0]
    for factor in factors:
        for c in range(a):
            cand[c] = min(max(tau[c] + factor * dtau[c], lower[c]), upper[c])
        spine_tip(cand, frames, joint1, lengths, stiffness, cand_tip)
        e2 = 0.0
        for d in range(3):
            e2 += (target[d] - cand_tip[d]) ** 2
        e = np.sqrt(e2)
        if (e < old_err - 1e-12) if strict else (e <= old_err + 1e-12):
            return e
    return np.inf


@numba.njit(cache=True)
def track_spine(
    target: np.ndarray,
    tau0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    rest: np.ndarray,
    frames: np.ndarray,
    joint1: np.ndarray,
    lengths: np.ndarray,
    stiffness: float,
    iterations: int,
    gain: float,
    mu2: float,
    max_step: float,
    factors: np.ndarray,
    tolerance: float,
    null_gain: float,
    gradient_fallback: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Track ``target (T, N_f, 3)`` (EE frame, m) from actuation ``tau0 (N_f, A)``.

    Per frame and finger, up to ``iterations`` damped-least-squares updates, each clamped to
    ``max_step`` of fingertip error, re-solved without the columns of torques saturated in the
    step's direction, clipped to the limits and accepted at the longest of ``factors`` that does
    not increase the error (else the finger holds for the rest of the frame). With
    ``gradient_fallback``, a finger whose DLS step does not lower its error by more than 1e-12 m
    tries the projected-gradient step of :func:`_gradient_step` at the same ``factors`` and takes
    the longest that lowers it by more than that.

    Returns:
        ``(actuation (T, N_f, A) N·m, achieved fingertips (T, N_f, 3) m)``.
    """
    n_t, nf = target.shape[0], target.shape[1]
    a = tau0.shape[1]
    act = np.empty((n_t, nf, a))
    tips = np.empty((n_t, nf, 3))
    tip = np.empty(3)
    jac = np.empty((3, a))
    cand_tip = np.empty(3)
    err = np.empty(3)
    dtau = np.empty(a)
    cand = np.empty(a)
    gstep = np.empty(a)
    gcand = np.empty(a)
    full = np.ones(a, dtype=np.bool_)
    free = np.empty(a, dtype=np.bool_)
    for f in range(nf):
        tau = tau0[f].copy()
        spine_tip_jacobian(tau, frames[f], joint1[f], lengths, stiffness, tip, jac)
        for t in range(n_t):
            for _ in range(iterations):
                e2 = 0.0
                for d in range(3):
                    err[d] = target[t, f, d] - tip[d]
                    e2 += err[d] * err[d]
                old_err = np.sqrt(e2)
                if old_err <= tolerance:
                    break
                if old_err > max_step:
                    for d in range(3):
                        err[d] *= max_step / old_err
                _dls(jac, err, tau, rest[f], full, gain, mu2, null_gain, dtau)
                any_blocked = False
                for c in range(a):
                    blocked = (tau[c] >= upper[f, c] and dtau[c] > 0.0) or (tau[c] <= lower[f, c] and dtau[c] < 0.0)
                    free[c] = not blocked
                    any_blocked = any_blocked or blocked
                if any_blocked:
                    _dls(jac, err, tau, rest[f], free, gain, mu2, null_gain, dtau)
                    for c in range(a):
                        if not free[c]:
                            dtau[c] = 0.0
                new_err = _search(tau, dtau, factors, lower[f], upper[f], target[t, f], old_err, False,
                                  frames[f], joint1[f], lengths, stiffness, cand, cand_tip)
                accepted = new_err < np.inf
                if gradient_fallback and new_err >= old_err - 1e-12 and _gradient_step(jac, err, tau, lower[f], upper[f], gstep):
                    # The DLS step does not lower the error: try the projected-gradient step instead.
                    if _search(tau, gstep, factors, lower[f], upper[f], target[t, f], old_err, True,
                               frames[f], joint1[f], lengths, stiffness, gcand, cand_tip) < np.inf:
                        cand[:] = gcand
                        accepted = True
                if not accepted:
                    break  # no step helps (a local minimum, typically at the limits): hold
                tau[:] = cand
                spine_tip_jacobian(tau, frames[f], joint1[f], lengths, stiffness, tip, jac)
            act[t, f] = tau
            tips[t, f] = tip
    return act, tips
