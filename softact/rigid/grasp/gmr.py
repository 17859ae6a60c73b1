"""Gaussian mixture regression with per-finger input reliability (Sauser et al. 2012, §3.3–3.4).

A GMM over the joint vector ``x = [θ (N_θ), s (N_s), φ (N_φ)]`` is fitted by EM (scikit-learn's
:class:`~sklearn.mixture.GaussianMixture`) with the number of components chosen by BIC. At query
time the contact signature ``φ`` comes with a reliability ``α_j ∈ [0, 1]`` per fingertip (Eq. 3,
piecewise linear in the fingertip pressure ``s_j``); every φφ covariance block is augmented by
``diag(-log α)`` with each ``α_j`` repeated for the three components of ``φ_j`` (Eq. 4).
``α_j = 0`` is handled as the exact limit (infinite variance): that finger's ``φ`` dimensions
are marginalised out.

* :meth:`ReliableGMR.membership` — Eq. 5, ``f(φ, α) = Σ_k exp(-½ d_k²)``, the unweighted sum of
  normalised Gaussians (no priors, no determinants).
* :meth:`ReliableGMR.project` — gradient ascent on ``f`` (Eq. 6) until ``f ≥ η = exp(-½β²)``.
* :meth:`ReliableGMR.predict` — GMR conditional mean of ``(θ, s)`` and the ``β_k²``-weighted
  conditional covariance (Eq. 7), ``β_k`` the posterior responsibilities under the augmented
  covariances.

Units: θ in rad, s in sensor units, φ unit vectors (dimensionless), all as given to ``fit``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from sklearn.base import BaseEstimator

from softact.errors import InputError

log = logging.getLogger(__name__)

def logsumexp(a: np.ndarray, axis: int | None = None, keepdims: bool = False) -> np.ndarray:
    """``log Σ exp(a)`` along ``axis``, stable (NumPy only; scipy's version is slow for tiny arrays)."""
    a = np.asarray(a, dtype=float)
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    out = np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True)) + m
    return out if keepdims else (np.squeeze(out, axis=axis) if axis is not None else out.reshape(()))


_ALPHA_ZERO = 1e-12
"""Reliabilities at or below this are treated as exactly 0 (the φ dimensions are dropped)."""


def reliability(s: np.ndarray, s_min: float, s_max: float) -> np.ndarray:
    """Eq. 3: reliability of each fingertip's contact signature from its summed pressure.

    Args:
        s: ``(..., N_s)`` summed taxel pressure per fingertip, sensor units.
        s_min: Pressure at or below which the signature is unreliable (α = 0), sensor units.
        s_max: Pressure at or above which it is fully reliable (α = 1), sensor units.

    Returns:
        ``α`` of the same shape as ``s``, in [0, 1].

    Raises:
        InputError: ``s_max <= s_min``.
    """
    if not s_max > s_min:
        raise InputError(f"reliability: s_max ({s_max}) must be > s_min ({s_min}) (sensor units)")
    s = np.asarray(s, dtype=float)
    return np.clip((s - s_min) / (s_max - s_min), 0.0, 1.0)


class ReliableGMR(BaseEstimator):
    """GMM/GMR over ``[θ, s, φ]`` with reliability-augmented inputs (a scikit-learn estimator:
    ``get_params``/``set_params``/``clone`` work; fitted attributes end in ``_``).

    Args:
        n_components: Fixed number of Gaussians, or None to choose by BIC over ``k_range``.
        k_range: Inclusive ``(k_min, k_max)`` searched by BIC when ``n_components`` is None.
        n_theta: Size of the hand pose block ``θ`` (7 for the three-digit hand).
        n_s: Number of fingertips / pressure values ``s``.
        s_min: Reliability lower threshold (Eq. 3), sensor units.
        s_max: Reliability upper threshold (Eq. 3), sensor units.
        beta: Membership threshold in standard deviations; ``η = exp(-½ β²)``.
        reg_covar: Ridge added to the covariance diagonals during EM, in units of the per-dimension
            data variance (the data are standardised for EM, the fitted parameters are not).
        max_iter: EM iterations per fit.
        n_init: EM restarts per candidate K.
        random_state: Seed for EM initialisation.
        project_max_iter: Iteration cap of the projection.

    Attributes (after ``fit``):
        weights_: ``(K,)`` priors ``p_k``.
        means_: ``(K, D)`` means in order [θ, s, φ].
        covariances_: ``(K, D, D)`` full covariances in the same order.
        n_components_: The chosen K.
        bic_: ``{K: BIC}`` for every candidate evaluated.
    """

    def __init__(
        self,
        n_components: int | None = None,
        *,
        k_range: tuple[int, int] = (1, 6),
        n_theta: int = 7,
        n_s: int = 3,
        s_min: float = 2.0,
        s_max: float = 10.0,
        beta: float = 2.0,
        reg_covar: float = 1e-3,
        max_iter: int = 200,
        n_init: int = 1,
        random_state: int | None = 0,
        project_max_iter: int = 200,
    ) -> None:
        self.n_components = n_components
        self.k_range = k_range
        self.n_theta = n_theta
        self.n_s = n_s
        self.s_min = s_min
        self.s_max = s_max
        self.beta = beta
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.n_init = n_init
        self.random_state = random_state
        self.project_max_iter = project_max_iter

    # ------------------------------------------------------------------ layout
    @property
    def n_phi(self) -> int:
        """Size of the contact-signature block (3 per fingertip)."""
        return 3 * self.n_s

    @property
    def n_out(self) -> int:
        """Size of the predicted block ``[θ, s]``."""
        return self.n_theta + self.n_s

    @property
    def eta(self) -> float:
        """Membership threshold ``η = exp(-½ β²)``."""
        return float(np.exp(-0.5 * self.beta**2))

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, y: None = None) -> ReliableGMR:
        """Fit the GMM by EM, choosing K by BIC unless ``n_components`` is set.

        Args:
            X: ``(N, n_theta + n_s + 3 n_s)`` rows ``[θ, s, φ]``.
            y: Ignored (scikit-learn convention).

        Returns:
            self.

        Raises:
            InputError: Wrong shape, non-finite values or too few rows.
        """
        from sklearn.mixture import GaussianMixture

        X = np.asarray(X, dtype=float)
        d = self.n_out + self.n_phi
        if X.ndim != 2 or X.shape[1] != d:
            raise InputError(f"ReliableGMR.fit: X must be (N, {d}) rows [θ({self.n_theta}), s({self.n_s}), φ({self.n_phi})], got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise InputError("ReliableGMR.fit: X contains NaN or inf")
        if self.n_components is not None:
            ks: Sequence[int] = [int(self.n_components)]
        else:
            lo, hi = self.k_range
            if not 1 <= lo <= hi:
                raise InputError(f"ReliableGMR: k_range must satisfy 1 <= k_min <= k_max, got {self.k_range}")
            ks = list(range(lo, hi + 1))
        if X.shape[0] < max(2, min(ks)):
            raise InputError(f"ReliableGMR.fit: need at least {max(2, min(ks))} rows, got {X.shape[0]}")
        mean = X.mean(axis=0)
        std = X.std(axis=0)
        std = np.where(std > 1e-12, std, 1.0)
        Z = (X - mean) / std
        best: GaussianMixture | None = None
        self.bic_: dict[int, float] = {}
        for k in ks:
            if k > X.shape[0]:
                break
            gm = GaussianMixture(
                n_components=k,
                covariance_type="full",
                reg_covar=self.reg_covar,
                max_iter=self.max_iter,
                n_init=self.n_init,
                random_state=self.random_state,
            )
            gm.fit(Z)
            self.bic_[k] = float(gm.bic(Z))
            if best is None or self.bic_[k] < self.bic_[best.n_components]:
                best = gm
        assert best is not None
        self.n_components_ = int(best.n_components)
        self.weights_ = best.weights_.copy()
        self.means_ = best.means_ * std + mean
        self.covariances_ = best.covariances_ * std[None, :, None] * std[None, None, :]
        log.info("ReliableGMR: K=%d chosen by BIC from %s", self.n_components_, self.bic_)
        return self

    def set_params_from(self, weights: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> ReliableGMR:
        """Use given mixture parameters instead of fitting (e.g. a stored model).

        Args:
            weights: ``(K,)`` priors summing to 1.
            means: ``(K, D)`` in order [θ, s, φ].
            covariances: ``(K, D, D)`` symmetric positive definite.

        Returns:
            self.
        """
        d = self.n_out + self.n_phi
        weights = np.asarray(weights, dtype=float)
        means = np.asarray(means, dtype=float)
        covariances = np.asarray(covariances, dtype=float)
        k = weights.shape[0]
        if weights.ndim != 1 or means.shape != (k, d) or covariances.shape != (k, d, d):
            raise InputError(f"ReliableGMR: expected weights (K,), means (K,{d}), covariances (K,{d},{d}); got {weights.shape}, {means.shape}, {covariances.shape}")
        if not np.isclose(weights.sum(), 1.0, atol=1e-6):
            raise InputError(f"ReliableGMR: weights must sum to 1, got {weights.sum()}")
        self.weights_, self.means_, self.covariances_ = weights, means, covariances
        self.n_components_ = k
        self.bic_ = {}
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise InputError("ReliableGMR: call fit() before using the model")

    # ------------------------------------------------------------------ augmented φ blocks
    def alpha_from_s(self, s: np.ndarray) -> np.ndarray:
        """Eq. 3 with this model's thresholds; ``s`` ``(..., n_s)`` sensor units."""
        return reliability(s, self.s_min, self.s_max)

    def _prep(self, phi: np.ndarray, alpha: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, bool]:
        phi = np.asarray(phi, dtype=float)
        single = phi.ndim == 1
        phi2 = np.atleast_2d(phi)
        if phi2.ndim != 2 or phi2.shape[1] != self.n_phi:
            raise InputError(f"ReliableGMR: phi must be ({self.n_phi},) or (N, {self.n_phi}), got {phi.shape}")
        if alpha is None:
            a2 = np.ones((phi2.shape[0], self.n_s))
        else:
            a2 = np.broadcast_to(np.asarray(alpha, dtype=float), (phi2.shape[0], self.n_s)).copy()
        if np.any(a2 < 0) or np.any(a2 > 1) or not np.all(np.isfinite(a2)):
            raise InputError(f"ReliableGMR: alpha must lie in [0, 1] with shape ({self.n_s},) or (N, {self.n_s})")
        return phi2, a2, single

    def _blocks(self, alpha_row: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Kept φ dims, their means (K, m), augmented precisions (K, m, m) and log-dets (K,)."""
        a3 = np.repeat(alpha_row, 3)
        keep = np.flatnonzero(a3 > _ALPHA_ZERO)
        idx = self.n_out + keep
        mu = self.means_[:, idx]
        cov = self.covariances_[:, idx[:, None], idx[None, :]].copy()
        if keep.size:
            cov[:, np.arange(keep.size), np.arange(keep.size)] += -np.log(a3[keep])[None, :]
        chol = np.linalg.cholesky(cov)
        logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        prec = np.linalg.inv(cov)
        return keep, mu, prec, logdet

    def _groups(self, alpha: np.ndarray) -> dict[tuple[bool, ...], np.ndarray]:
        """Rows of ``alpha`` grouped by which fingers are dropped (α ≈ 0) and by α value."""
        out: dict[tuple[bool, ...], np.ndarray] = {}
        if alpha.shape[0] == 0:
            return out
        uniq, inv = np.unique(alpha, axis=0, return_inverse=True)
        inv = np.asarray(inv).reshape(-1)
        for u in range(uniq.shape[0]):
            out[tuple(uniq[u].tolist())] = np.flatnonzero(inv == u)
        return out

    def _mahalanobis2(self, phi: np.ndarray, keep: np.ndarray, mu: np.ndarray, prec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Squared Mahalanobis distances (N, K) and the residuals (N, K, m)."""
        diff = phi[:, None, keep] - mu[None, :, :]
        m2 = np.einsum("nki,kij,nkj->nk", diff, prec, diff)
        return m2, diff

    # ------------------------------------------------------------------ membership / projection
    def membership(self, phi: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray | float:
        """Eq. 5: ``f(φ, α) = Σ_k exp(-½ (φ-μ_φk)ᵀ Σ̃_φφk(α)⁻¹ (φ-μ_φk))``.

        Args:
            phi: ``(n_phi,)`` or ``(N, n_phi)`` contact signatures.
            alpha: ``(n_s,)`` or ``(N, n_s)`` reliabilities in [0, 1]; None means all 1.

        Returns:
            A float for one query, else ``(N,)``.
        """
        self._check_fitted()
        phi2, a2, single = self._prep(phi, alpha)
        out = np.empty(phi2.shape[0])
        for key, rows in self._groups(a2).items():
            keep, mu, prec, _ = self._blocks(np.asarray(key))
            m2, _ = self._mahalanobis2(phi2[rows], keep, mu, prec)
            out[rows] = np.exp(-0.5 * m2).sum(axis=1)
        return float(out[0]) if single else out

    def membership_grad(self, phi: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray:
        """Eq. 6 (with the sign of a true gradient): ``∂f/∂φ = -Σ_k N̄_k Σ̃_k⁻¹ (φ - μ_k)``.

        Dimensions of fingers with ``α = 0`` have zero gradient.

        Returns:
            ``(n_phi,)`` or ``(N, n_phi)``.
        """
        self._check_fitted()
        phi2, a2, single = self._prep(phi, alpha)
        out = np.zeros_like(phi2)
        for key, rows in self._groups(a2).items():
            keep, mu, prec, _ = self._blocks(np.asarray(key))
            m2, diff = self._mahalanobis2(phi2[rows], keep, mu, prec)
            w = np.exp(-0.5 * m2)
            g = -np.einsum("nk,kij,nkj->ni", w, prec, diff)
            out[np.ix_(rows, keep)] = g
        return out[0] if single else out

    def _log_membership_and_grad(self, phi: np.ndarray, keep: np.ndarray, mu: np.ndarray, prec: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """log f, ∇ log f (full n_phi) and the preconditioned ascent step on the kept dims."""
        m2, diff = self._mahalanobis2(phi[None, :], keep, mu, prec)
        lf = float(logsumexp(-0.5 * m2[0]))
        w = np.exp(-0.5 * m2[0] - lf)
        g_keep = -np.einsum("k,kij,kj->i", w, prec, diff[0])
        g = np.zeros(self.n_phi)
        g[keep] = g_keep
        h = np.einsum("k,kij->ij", w, prec)
        return lf, g, np.linalg.solve(h, g_keep)

    def project(self, phi: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray:
        """Move ``φ`` by gradient ascent on ``f`` until ``f(φ*, α) ≥ η`` (§3.4.1, Eq. 6).

        The ascent is on ``log f`` (same direction field as ``∇f``, no underflow far from the
        model), preconditioned by ``H = Σ_k w_k Σ̃_k⁻¹`` with ``w_k = N̄_k / f``: the step
        ``H⁻¹ ∇log f`` is the Gaussian mean-shift step, an ascent direction that increases ``f``
        monotonically even where the φ covariances are badly conditioned (unit normals). A
        backtracking line search guards each step, and the step that crosses ``η`` is bisected
        so that ``φ*`` lands on the ``η`` level set rather than deep inside it. Queries already
        with ``f ≥ η`` are returned unchanged.

        Args:
            phi: ``(n_phi,)`` or ``(N, n_phi)``.
            alpha: ``(n_s,)`` or ``(N, n_s)``; None means all 1.

        Returns:
            ``φ*`` of the same shape as ``phi``.
        """
        self._check_fitted()
        phi2, a2, single = self._prep(phi, alpha)
        out = phi2.copy()
        log_eta = np.log(self.eta)
        for key, rows in self._groups(a2).items():
            keep, mu, prec, _ = self._blocks(np.asarray(key))
            for r in rows:
                out[r] = self._project_one(phi2[r], keep, mu, prec, log_eta)
        return out[0] if single else out

    def _project_one(self, x: np.ndarray, keep: np.ndarray, mu: np.ndarray, prec: np.ndarray, log_eta: float) -> np.ndarray:
        lf, _, step_k = self._log_membership_and_grad(x, keep, mu, prec)
        if lf >= log_eta or keep.size == 0:
            return x
        for _ in range(self.project_max_iter):
            direction = np.zeros(self.n_phi)
            direction[keep] = step_k
            t = 1.0
            while True:
                cand = x + t * direction
                lf_c, _, step_c = self._log_membership_and_grad(cand, keep, mu, prec)
                if lf_c > lf or t < 1e-10:
                    break
                t *= 0.5
            if lf_c <= lf:
                break
            if lf_c >= log_eta:
                lo, hi = 0.0, t
                for _ in range(12):
                    mid = 0.5 * (lo + hi)
                    lf_m, _, _ = self._log_membership_and_grad(x + mid * direction, keep, mu, prec)
                    if lf_m >= log_eta:
                        hi = mid
                    else:
                        lo = mid
                return x + hi * direction
            x, lf, step_k = cand, lf_c, step_c
        log.warning("ReliableGMR.project: stopped at log f = %.3f below log η = %.3f", lf, log_eta)
        return x

    # ------------------------------------------------------------------ regression
    def responsibilities(self, phi: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray:
        """``β_k(φ, α)``: posterior of each component under the augmented φφ covariances.

        Returns:
            ``(K,)`` or ``(N, K)``.
        """
        self._check_fitted()
        phi2, a2, single = self._prep(phi, alpha)
        out = np.empty((phi2.shape[0], self.n_components_))
        for key, rows in self._groups(a2).items():
            keep, mu, prec, logdet = self._blocks(np.asarray(key))
            m2, _ = self._mahalanobis2(phi2[rows], keep, mu, prec)
            logp = np.log(self.weights_)[None, :] - 0.5 * (m2 + logdet[None, :])
            out[rows] = np.exp(logp - logsumexp(logp, axis=1, keepdims=True))
        return out[0] if single else out

    def predict(
        self, phi: np.ndarray, alpha: np.ndarray | None = None, *, project: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eq. 7: GMR of ``(θ, s)`` given the (projected) contact signature.

        Args:
            phi: ``(n_phi,)`` or ``(N, n_phi)``.
            alpha: ``(n_s,)`` or ``(N, n_s)`` reliabilities; None means all 1.
            project: Apply :meth:`project` first (the paper's execution); False gives plain GMR.

        Returns:
            ``(θ̂, ŝ, Σ̂)``: ``(n_theta,)``, ``(n_s,)``, ``(n_out, n_out)`` for one query (leading
            ``N`` for a batch). ``Σ̂ = Σ_k β_k² (Σ_oo,k − Σ_oφ,k Σ̃_φφ,k⁻¹ Σ_φo,k)`` over the output
            block ``o = [θ, s]``.
        """
        self._check_fitted()
        phi2, a2, single = self._prep(phi, alpha)
        if project:
            phi2 = np.atleast_2d(self.project(phi2, a2))
        n, no = phi2.shape[0], self.n_out
        mean = np.empty((n, no))
        cov = np.empty((n, no, no))
        for key, rows in self._groups(a2).items():
            keep, mu, prec, logdet = self._blocks(np.asarray(key))
            idx = no + keep
            m2, diff = self._mahalanobis2(phi2[rows], keep, mu, prec)
            logp = np.log(self.weights_)[None, :] - 0.5 * (m2 + logdet[None, :])
            beta = np.exp(logp - logsumexp(logp, axis=1, keepdims=True))
            c_oi = self.covariances_[:, :no, :][:, :, idx]  # (K, no, m)
            gain = np.einsum("koi,kij->koj", c_oi, prec)  # (K, no, m)
            mk = self.means_[None, :, :no] + np.einsum("koj,nkj->nko", gain, diff)
            mean[rows] = np.einsum("nk,nko->no", beta, mk)
            ck = self.covariances_[:, :no, :no] - np.einsum("koj,kpj->kop", gain, c_oi)
            cov[rows] = np.einsum("nk,kop->nop", beta**2, ck)
        th, s = mean[:, : self.n_theta], mean[:, self.n_theta :]
        if single:
            return th[0], s[0], cov[0]
        return th, s, cov

    # ------------------------------------------------------------------ persistence
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Model parameters and hyper-parameters as arrays (for ``save_npz_atomic``)."""
        self._check_fitted()
        return {
            "weights": self.weights_,
            "means": self.means_,
            "covariances": self.covariances_,
            "layout": np.array([self.n_theta, self.n_s]),
            "thresholds": np.array([self.s_min, self.s_max, self.beta]),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], source: str = "model") -> ReliableGMR:
        """Rebuild a fitted model from :meth:`to_arrays` output.

        Raises:
            InputError: A key is missing (the message names ``source`` and the key).
        """
        for key in ("weights", "means", "covariances", "layout", "thresholds"):
            if key not in arrays:
                raise InputError(f"{source}: missing key {key!r} of a ReliableGMR model")
        n_theta, n_s = (int(v) for v in np.asarray(arrays["layout"]))
        s_min, s_max, beta = (float(v) for v in np.asarray(arrays["thresholds"]))
        model = cls(n_theta=n_theta, n_s=n_s, s_min=s_min, s_max=s_max, beta=beta)
        return model.set_params_from(arrays["weights"], arrays["means"], arrays["covariances"])
