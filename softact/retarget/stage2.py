"""Stage 2: online contact-informed fingertip refinement and Jacobian torque tracking (Appendix D).

Per frame t and robot finger i tracking human finger π(i):
``w_ij = ‖f_j‖ exp(−λ d_geo(s_i, c_j))`` and ``δ_i = Σ_j w_ij (c'_j − s_i) / (Σ_j w_ij + ε)``, where
``s_i`` is robot finger i's fingertip target in world coordinates (the mapped skeleton fingertip
carried through the EE pose; its geodesic position on the human hand is the fingertip vertex of
π(i)), ``c_j`` the frame's contacts (``d_geo`` runs on the human hand to c_j's vertex) and
``c'_j = c_j + r n_j`` where a pad of radius ``r`` touching the object at c_j has its centre
(``n_j`` the object normal; ``c'_j = c_j`` for a hand without a pad model, r = 0;
:func:`softact.retarget.pipeline.pad_contact_targets`). δ is rotated into the robot EE frame (not scaled: the
object has the same size for both hands) and clamped to ``‖δ_i‖ ≤ δ_max``; the corrected target
is tracked by damped-least-squares Jacobian torque control, and the demonstrated contact force is
added as a feed-forward torque ``J_θᵀ F`` (:func:`force_feedforward`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from softact.hands.base import SoftHandModel
from softact.retarget.config import Stage2Config


def contact_pull(
    tip_points: np.ndarray,
    tip_to_contact_distance: np.ndarray,
    contact_points: np.ndarray,
    contact_forces: np.ndarray,
    *,
    decay: float,
    epsilon: float,
    contact_frame: np.ndarray | None = None,
) -> np.ndarray:
    """Unclamped adjustment δ_i toward the contacts (world frame), for one frame or many.

    Args:
        tip_points: ``(N, 3)`` fingertip positions s_i, m; or ``(T, N, 3)`` with ``contact_frame``.
        tip_to_contact_distance: ``(N, k)`` geodesic distances d_geo(s_i, c_j), m.
        contact_points: ``(k, 3)`` points the pull goes to, m: the pad-centre targets
            ``c'_j = c_j + r n_j`` in the retargeter (the contacts c_j themselves when r = 0).
        contact_forces: ``(k, 3)`` contact forces f_j, N.
        decay: λ, 1/m.
        epsilon: ε, N.
        contact_frame: ``(k,)`` frame of each contact when ``tip_points`` holds ``T`` frames; the
            sums then run over each frame's own contacts.

    Returns:
        δ shaped like ``tip_points``, m (zero for a frame without contacts).
    """
    w = np.linalg.norm(contact_forces, axis=1)[None, :] * np.exp(-decay * tip_to_contact_distance)  # (N, k)
    if contact_frame is None:
        if contact_points.shape[0] == 0:
            return np.zeros_like(tip_points)
        num = w @ contact_points - w.sum(axis=1, keepdims=True) * tip_points
        return num / (w.sum(axis=1, keepdims=True) + epsilon)
    n_t, n = tip_points.shape[:2]
    frame = np.asarray(contact_frame, dtype=np.int64)
    # Per-frame sums Σ_j w_ij and Σ_j w_ij c_j through one scatter-add over (frame, finger) bins.
    bins = (frame[None, :] * n + np.arange(n)[:, None]).ravel()  # (N·k,)
    w_sum = np.bincount(bins, weights=w.ravel(), minlength=n_t * n).reshape(n_t, n)
    wc_sum = np.stack(
        [np.bincount(bins, weights=(w * contact_points[:, d]).ravel(), minlength=n_t * n) for d in range(3)], axis=-1
    ).reshape(n_t, n, 3)
    return (wc_sum - w_sum[..., None] * tip_points) / (w_sum[..., None] + epsilon)


def force_feedforward(pad_hand: SoftHandModel, actuation: np.ndarray, forces: np.ndarray, stiffness: float) -> np.ndarray:
    """Joint torques ``τ_ff = J_θ(θ)ᵀ F`` that make each finger push with ``F`` through its pad centre.

    With joint springs ``K = k I`` and the finger blocked at the configuration ``θ = τ / k`` that
    the tracked actuation ``τ`` reaches in free space, commanding ``τ + J_θᵀ F`` leaves the finger
    in equilibrium pressing ``F`` on the object (``k θ = τ + J_θᵀ F − J_θᵀ F``); in free space the pad
    would move by ``C F`` with ``C = J_θ K⁻¹ J_θᵀ``. A normal force on a spherical pad has no moment
    about the pad centre, so the centre's Jacobian gives the exact torques for it.

    Args:
        pad_hand: The hand whose "fingertip" is the pad centre (``∂c/∂τ`` from its Jacobian).
        actuation: ``(T, N_f, A)`` tracked actuation, N·m.
        forces: ``(T, N_f, 3)`` force each finger applies to the object, EE frame, N.
        stiffness: Joint stiffness k, N·m/rad (``J_θ = k ∂c/∂τ``).

    Returns:
        ``(T, N_f, A)`` feed-forward torques, N·m (not clipped; see :func:`feasible_force`).
    """
    return np.einsum("tfai,tfi->tfa", force_moments(pad_hand, actuation, stiffness), forces)


def force_moments(pad_hand: SoftHandModel, actuation: np.ndarray, stiffness: float) -> np.ndarray:
    """``(T, N_f, A, 3)`` joint torques per unit pad force, ``k (∂c/∂τ)ᵀ = J_θᵀ``, N·m/N (see :func:`force_feedforward`)."""
    _, jac = pad_hand.fingertip_positions_and_jacobian(actuation)  # (T, N_f, 3, A), m/(N·m)
    return stiffness * np.swapaxes(jac, -1, -2)


def saturation_scale(base: np.ndarray, extra: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Largest ``α ∈ [0, 1]`` per finger with ``lower ≤ base + α extra ≤ upper``, shape ``base.shape[:-1]``.

    Scaling the whole feed-forward of a finger (instead of clipping each torque) keeps the direction
    of the force it produces when the joints saturate. ``base`` must lie within the limits.
    """
    room = np.where(extra > 0, upper - base, np.where(extra < 0, lower - base, np.inf))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(extra != 0, room / np.where(extra != 0, extra, 1.0), np.inf)
    return np.clip(np.min(ratio, axis=-1), 0.0, 1.0)


def feasible_force(base: np.ndarray, moment: np.ndarray, force: np.ndarray, lower: np.ndarray,
                   upper: np.ndarray) -> np.ndarray:
    """The force closest to ``force`` whose feed-forward torques fit the limits, per finger and frame.

    Solves ``min ‖F' − F‖²`` s.t. ``lower ≤ base + M F' ≤ upper`` (a 3-variable quadratic programme per
    finger-frame, SLSQP from the feasible start ``α F``, ``α`` of :func:`saturation_scale`), where
    ``M = k J_θᵀ`` maps a pad force to joint torques. Scaling the whole force down instead gives
    ``α = 0`` as soon as one torque already at its limit would be pushed further (with the global
    0.05 N·m limits, most loaded finger-frames of the shipped demos), although the other joints
    could still deliver most of the force; the closest feasible force keeps it.

    Args:
        base: ``(..., A)`` tracked torques within the limits, N·m.
        moment: ``(..., A, 3)`` torques per unit pad force ``k J_θᵀ``, N·m/N.
        force: ``(..., 3)`` the force to deliver, N.
        lower, upper: ``(..., A)`` torque limits, N·m.

    Returns:
        ``(..., 3)`` delivered forces ``F'``, N (``F`` itself where it fits).
    """
    from scipy.optimize import minimize

    shape = force.shape
    b = base.reshape(-1, base.shape[-1])
    m = moment.reshape(-1, *moment.shape[-2:])
    f = force.reshape(-1, 3).astype(float)
    lo = np.broadcast_to(lower, base.shape).reshape(b.shape)
    hi = np.broadcast_to(upper, base.shape).reshape(b.shape)
    extra = np.einsum("kaj,kj->ka", m, f)
    alpha = saturation_scale(b, extra, lo, hi)
    out = alpha[:, None] * f
    for k in np.flatnonzero(alpha < 1.0):
        mk, room_hi, room_lo, fk = m[k], hi[k] - b[k], b[k] - lo[k], f[k]
        res = minimize(lambda x: 0.5 * float(np.sum((x - fk) ** 2)), out[k], jac=lambda x: x - fk, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": lambda x: np.concatenate([room_hi - mk @ x, room_lo + mk @ x]),
                                     "jac": lambda x: np.concatenate([-mk, mk])}],
                       options={"ftol": 1e-14, "maxiter": 200})
        x = np.asarray(res.x, dtype=float)
        tau = mk @ x
        fits = bool(np.all(tau <= room_hi + 1e-9) and np.all(tau >= -room_lo - 1e-9))
        if fits and np.sum((x - fk) ** 2) < np.sum((out[k] - fk) ** 2):
            out[k] = x
    return out.reshape(shape)


def clamp_norm(v: np.ndarray, max_norm: float) -> np.ndarray:
    """Scale rows of ``v`` (..., 3) down to at most ``max_norm``."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, max_norm / np.maximum(n, 1e-300))


class JacobianTracker:
    """Damped-least-squares torque control of all fingertips toward EE-frame targets.

    Each update: ``Δτ = g Jᵀ (J Jᵀ + μ² I)⁻¹ e + k_n (I − J⁺J)(τ_rest − τ)`` with the error ``e``
    clamped to ``max_step``, then clipped to the actuation limits; a finger whose error would
    grow halves its step (up to ``max_backtracks`` times). If the step it ends with does not lower
    its error (on an unreachable target the clipped DLS step can stop being a descent direction),
    the finger tries the projected-gradient step of :meth:`_gradient_step` from where it was, with
    the same halvings, and takes it if it lowers the error by more than 1e-12 m
    (``stall_fallback="gradient"``);
    otherwise it keeps the DLS outcome: the step if it kept the error, else it holds still for the
    rest of the frame. So the error never increases within a frame. Updates stop early once every finger is within
    ``tolerance`` or holding. With the quasi-static hand, one update is one settle of the hand; for a
    dynamic simulator the same law runs once per control tick.

    Args:
        hand: The robot hand model.
        config: Stage 2 settings (iterations, gain, damping, null-space gain).
    """

    def __init__(self, hand: SoftHandModel, config: Stage2Config) -> None:
        self.hand = hand
        self.config = config
        self.lower, self.upper = hand.actuation_limits()
        self.rest = hand.rest_actuation()
        self.reset()
        self._eye3 = np.eye(3)
        self._eye_a = np.eye(hand.actuation_dim)
        # Models whose forward pass takes a batch of actuations (the analytic spine) evaluate all
        # line-search step lengths in one call.
        self._batched = bool(getattr(hand, "supports_batched_jacobian", False))
        self._factors = 0.5 ** np.arange(config.max_backtracks + 1)
        fast = getattr(hand, "fingertip_positions_and_jacobian", None)
        self._fk_jac = fast if fast is not None else (lambda a: (hand.fingertip_positions(a), hand.fingertip_jacobian(a)))

    def _longest_step(
        self, tau: np.ndarray, tip: np.ndarray, jac: np.ndarray, dtau: np.ndarray, target: np.ndarray,
        accept: Callable[[np.ndarray], np.ndarray], mask: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For every finger (of ``mask``), the longest ``clip(τ + factor Δτ)`` whose error ``accept`` takes.

        The factors are 1, ½, ¼, … (``max_backtracks`` halvings). A finger's tip depends on its own
        torques only, so each finger takes its own factor. Models with batched forward kinematics
        evaluate every factor in one call; others one factor at a time (fingertips only), only while
        some finger has none yet, and their Jacobian once at the end.

        Args:
            accept: ``errors (..., N_f) m → bool``, which candidate errors are good enough.
            mask: Fingers to search (default: all); the others keep ``τ``.

        Returns:
            The new actuation, fingertips and Jacobian (the inputs where no factor is accepted or
            outside ``mask``) and which fingers found a step, ``(N_f,)``.
        """
        mask = np.ones(tau.shape[0], dtype=bool) if mask is None else mask
        new_tau, new_tip, new_jac = tau.copy(), tip.copy(), jac.copy()
        if self._batched:
            cand = np.clip(tau[None] + self._factors[:, None, None] * dtau[None], self.lower, self.upper)  # (C, N_f, A)
            ctip, cjac = self._fk_jac(cand)
            ok = accept(np.linalg.norm(target - ctip, axis=-1)) & mask[None]  # (C, N_f)
            found = ok.any(axis=0)
            idx = np.flatnonzero(found)
            pick = np.argmax(ok, axis=0)[idx]  # the longest accepted step
            new_tau[idx], new_tip[idx], new_jac[idx] = cand[pick, idx], ctip[pick, idx], cjac[pick, idx]
            return new_tau, new_tip, new_jac, found
        # One candidate at a time, fingertips only (for the simulator a Jacobian costs A + 1 settles, a
        # fingertip read one); the Jacobian once, at the actuation the fingers end with.
        found = np.zeros(tau.shape[0], dtype=bool)
        for factor in self._factors:
            todo = mask & ~found
            if not np.any(todo):
                break
            cand = np.clip(tau + factor * dtau, self.lower, self.upper)
            ctip = self.hand.fingertip_positions(cand)
            ok = todo & accept(np.linalg.norm(target - ctip, axis=1))
            new_tau[ok], new_tip[ok] = cand[ok], ctip[ok]
            found |= ok
        if np.any(found):
            new_jac[found] = self._fk_jac(new_tau)[1][found]
        return new_tau, new_tip, new_jac, found

    def _dls_step(self, jac: np.ndarray, err: np.ndarray, tau: np.ndarray, mu2: float) -> np.ndarray:
        """``g Jᵀ(JJᵀ + μ²I)⁻¹ e + k_n (I − J⁺J)(τ_rest − τ)`` for every finger, ``(N_f, A)``."""
        c = self.config
        jt = np.swapaxes(jac, 1, 2)
        jjt = jac @ jt + mu2 * self._eye3
        sol = np.linalg.solve(jjt, np.concatenate([err[..., None], jac], axis=2))  # (N_f, 3, 1 + A)
        dtau = c.tracking_gain * (jt @ sol[..., :1])[..., 0]
        if c.null_space_gain > 0:
            proj = self._eye_a - jt @ sol[..., 1:]
            dtau += c.null_space_gain * (proj @ (self.rest - tau)[..., None])[..., 0]
        return dtau

    def _gradient_step(self, jac: np.ndarray, err: np.ndarray, tau: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Projected-gradient fallback ``Δτ = d / ‖J_P‖_F²`` for the fingers in ``mask``, ``(N_f, A)`` N·m.

        ``d = P Jᵀ e`` is the steepest descent of ``½‖e‖²`` with the components that push a torque
        at its limit further zeroed (P), and ``J_P`` the Jacobian's columns that stay free. The step
        length ``1 / ‖J_P‖_F² ≤ 1 / λ_max(J_Pᵀ J_P)`` (1/L for the Lipschitz constant L of the
        linearised gradient) cannot overshoot along any direction; the longer Cauchy step
        ``‖d‖² / ‖J d‖²`` can (it is long when J nearly annihilates d, and then amplifies the error's
        other components: the per-frame and compiled paths parted by 1e-2 N·m on the shipped demos).
        Also returns the fingers of ``mask`` without such a step (``d = 0``: a stationary point of
        the error on the torque box).
        """
        d = np.einsum("fia,fi->fa", jac, err)
        free = ~(((tau >= self.upper) & (d > 0)) | ((tau <= self.lower) & (d < 0)))
        d[~free] = 0.0
        fro = np.einsum("fia,fa->f", jac**2, free.astype(float))  # ‖J_P‖_F²
        none = mask & ~np.any(d != 0.0, axis=1)
        use = mask & ~none
        d[use] /= fro[use, None]
        d[~use] = 0.0
        return d, none

    def reset(self, actuation: np.ndarray | None = None) -> None:
        """Restart from ``actuation`` (default: the rest actuation), ``(N_f, A)``."""
        self.actuation = (self.rest if actuation is None else np.asarray(actuation, dtype=float)).copy()
        # Fingertips and Jacobian at ``self.actuation`` once known (reused by the next step).
        self._state: tuple[np.ndarray, np.ndarray] | None = None

    def track(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run :meth:`step` on every frame of ``targets`` ``(T, N_f, 3)`` (EE frame, m), in order.

        Hands that expose their spine geometry as ``kinematics`` (the analytic spine) take the
        compiled path of :mod:`softact.retarget.tracking_kernel`, which applies the same law.

        Returns:
            ``(actuation (T, N_f, A) N·m, achieved fingertips (T, N_f, 3) m)``.
        """
        targets = np.ascontiguousarray(targets, dtype=float)
        kin = getattr(self.hand, "kinematics", None)
        if kin is None:
            if targets.shape[0] == 0:
                return np.zeros((0, *self.actuation.shape)), np.zeros((0, self.actuation.shape[0], 3))
            out = [self.step(x) for x in targets]
            return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])
        from softact.retarget.tracking_kernel import track_spine

        c = self.config
        act, tips = track_spine(
            targets, np.ascontiguousarray(self.actuation), np.ascontiguousarray(self.lower),
            np.ascontiguousarray(self.upper), np.ascontiguousarray(self.rest), kin.frames, kin.joint1, kin.lengths,
            kin.stiffness, c.tracking_iterations, c.tracking_gain, c.damping**2, c.max_step, self._factors,
            c.tolerance, c.null_space_gain, c.stall_fallback == "gradient",
        )
        if len(targets):
            self.actuation = act[-1].copy()
            self._state = None
        return act, tips

    def step(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run the configured updates toward ``target`` ``(N_f, 3)`` (EE frame, m).

        Returns:
            ``(actuation (N_f, A) N·m, achieved fingertips (N_f, 3) m)``.
        """
        c = self.config
        tau = self.actuation
        # Fingertips and Jacobian at the current actuation, kept from the previous call.
        tip, jac = self._state if self._state is not None else self._fk_jac(tau)
        mu2 = c.damping**2
        stalled = np.zeros(tau.shape[0], dtype=bool)
        for _ in range(c.tracking_iterations):
            old_err = np.linalg.norm(target - tip, axis=1)
            active = ~stalled & (old_err > c.tolerance)
            if not np.any(active):
                break
            err = clamp_norm(target - tip, c.max_step)
            dtau = self._dls_step(jac, err, tau, mu2)
            # Torques saturated at a limit and pushed further by the step cannot help: drop their
            # Jacobian columns and solve again, so the step is a descent direction at the limits.
            blocked = ((tau >= self.upper) & (dtau > 0)) | ((tau <= self.lower) & (dtau < 0))
            if np.any(blocked):
                dtau = self._dls_step(np.where(blocked[:, None, :], 0.0, jac), err, tau, mu2)
                dtau[blocked] = 0.0
            dtau[~active] = 0.0
            # The longest step that does not increase the error; fingers with none hold (a local
            # minimum, typically at the torque limits).
            new_tau, new_tip, new_jac, moved = self._longest_step(tau, tip, jac, dtau, target,
                                                                   lambda e: e <= old_err + 1e-12)
            stuck = ~moved
            if c.stall_fallback == "gradient":
                # Fingers whose DLS step does not lower the error (held, or a step that keeps it to
                # round-off) try the projected-gradient step from where they were.
                fallback = active & (np.linalg.norm(target - new_tip, axis=1) >= old_err - 1e-12)
                if np.any(fallback):
                    gstep, none = self._gradient_step(jac, err, tau, fallback)
                    fallback &= ~none
                    if np.any(fallback):
                        # A margin keeps round-off-sized "improvements" at a stationary point from
                        # counting (they would move torques along directions that do not move the tip).
                        g_tau, g_tip, g_jac, take = self._longest_step(tau, tip, jac, gstep, target,
                                                                       lambda e: e < old_err - 1e-12, fallback)
                        new_tau[take], new_tip[take], new_jac[take] = g_tau[take], g_tip[take], g_jac[take]
                        stuck &= ~take
            tau, tip, jac = new_tau, new_tip, new_jac
            stalled |= stuck
        self.actuation = tau
        self._state = (tip, jac)
        return tau, tip
