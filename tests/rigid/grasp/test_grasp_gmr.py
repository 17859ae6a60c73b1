"""ReliableGMR against the gmr package, closed-form Gaussian conditionals and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from softact.errors import InputError
from softact.rigid.grasp.gmr import ReliableGMR, reliability

N_TH, N_S = 7, 3
D = N_TH + N_S + 3 * N_S


def _random_model(rng: np.random.Generator, k: int) -> ReliableGMR:
    weights = rng.dirichlet(np.ones(k) * 3)
    means = rng.normal(size=(k, D))
    covs = []
    for _ in range(k):
        a = rng.normal(size=(D, D)) * 0.3
        covs.append(a @ a.T + 0.2 * np.eye(D))
    return ReliableGMR().set_params_from(weights, means, np.array(covs))


def test_reliability_piecewise_linear() -> None:
    """Eq. 3: 0 below s_min, 1 above s_max, linear in between."""
    a = reliability(np.array([0.0, 2.0, 6.0, 10.0, 50.0]), 2.0, 10.0)
    np.testing.assert_allclose(a, [0.0, 0.0, 0.5, 1.0, 1.0])
    with pytest.raises(InputError):
        reliability(np.zeros(3), 5.0, 5.0)


def test_k1_equals_closed_form_conditional(rng: np.random.Generator) -> None:
    """With K = 1 and α = 1 GMR is the closed-form Gaussian conditional (mean and covariance)."""
    model = _random_model(rng, 1)
    mu, cov = model.means_[0], model.covariances_[0]
    o, i = slice(0, N_TH + N_S), slice(N_TH + N_S, D)
    phi = rng.normal(size=9)
    th, s, sig = model.predict(phi, project=False)
    expect = mu[o] + cov[o, i] @ np.linalg.solve(cov[i, i], phi - mu[i])
    np.testing.assert_allclose(np.concatenate([th, s]), expect, atol=1e-10)
    np.testing.assert_allclose(sig, cov[o, o] - cov[o, i] @ np.linalg.solve(cov[i, i], cov[i, o]), atol=1e-10)


def test_matches_gmr_package(rng: np.random.Generator) -> None:
    """Conditional mean and β²-weighted covariance match the gmr package for K = 3, α = 1."""
    from gmr import GMM

    model = _random_model(rng, 3)
    ref = GMM(n_components=3, priors=model.weights_, means=model.means_, covariances=model.covariances_)
    idx = np.arange(N_TH + N_S, D)
    phis = model.means_[:, idx] + 0.3 * rng.normal(size=(3, 9))
    th, s, sig = model.predict(phis, project=False)
    for n in range(3):
        cond = ref.condition(idx, phis[n])
        mean_ref = (cond.priors[:, None] * cond.means).sum(axis=0)
        cov_ref = np.einsum("k,kij->ij", cond.priors**2, cond.covariances)
        np.testing.assert_allclose(np.concatenate([th[n], s[n]]), mean_ref, atol=1e-8)
        np.testing.assert_allclose(sig[n], cov_ref, atol=1e-8)
        np.testing.assert_allclose(model.responsibilities(phis[n]), cond.priors, atol=1e-8)


def test_alpha_zero_ignores_finger(rng: np.random.Generator) -> None:
    """With α_j → 0 the prediction does not depend on finger j's φ, and equals the limit of small α."""
    model = _random_model(rng, 3)
    phi = rng.normal(size=9)
    alpha = np.array([1.0, 0.0, 0.7])
    th0, s0, c0 = model.predict(phi, alpha, project=False)
    phi2 = phi.copy()
    phi2[3:6] += rng.normal(size=3) * 5.0
    th1, s1, c1 = model.predict(phi2, alpha, project=False)
    np.testing.assert_allclose(th0, th1, atol=1e-12)
    np.testing.assert_allclose(c0, c1, atol=1e-12)
    th_small, _, _ = model.predict(phi, np.array([1.0, 1e-200, 0.7]), project=False)
    np.testing.assert_allclose(th_small, th0, atol=1e-2)
    # All fingers unreliable: the prior-weighted mean of the components.
    th_all, s_all, _ = model.predict(phi, np.zeros(3), project=False)
    np.testing.assert_allclose(np.concatenate([th_all, s_all]), model.weights_ @ model.means_[:, : N_TH + N_S], atol=1e-12)


def test_augmented_membership_brute_force(rng: np.random.Generator) -> None:
    """membership equals Σ_k exp(-½ d²) with Σ_φφ + diag(-log α) built by hand."""
    model = _random_model(rng, 2)
    phi, alpha = rng.normal(size=9), np.array([0.3, 0.9, 1.0])
    aug = -np.log(np.repeat(alpha, 3))
    total = 0.0
    for k in range(2):
        c = model.covariances_[k, 10:, 10:] + np.diag(aug)
        d = phi - model.means_[k, 10:]
        total += np.exp(-0.5 * d @ np.linalg.solve(c, d))
    assert model.membership(phi, alpha) == pytest.approx(total, rel=1e-10)


def test_membership_gradient_finite_difference(rng: np.random.Generator) -> None:
    """membership_grad agrees with central finite differences."""
    model = _random_model(rng, 3)
    phi = model.means_[1, 10:] + 0.5 * rng.normal(size=9)
    alpha = np.array([0.5, 1.0, 0.8])
    g = model.membership_grad(phi, alpha)
    h = 1e-6
    fd = np.array([(model.membership(phi + h * e, alpha) - model.membership(phi - h * e, alpha)) / (2 * h) for e in np.eye(9)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-9)


def test_projection_reaches_eta(rng: np.random.Generator) -> None:
    """Far queries are projected to f ≥ η (and just inside it); near queries stay unchanged."""
    model = _random_model(rng, 3)
    far = model.means_[0, 10:] + 4.0 * rng.normal(size=(5, 9))
    alpha = np.array([1.0, 0.6, 1.0])
    proj = model.project(far, alpha)
    f = model.membership(proj, alpha)
    assert np.all(f >= model.eta - 1e-9)
    assert np.all(f <= model.eta * 1.05)  # lands at the level set, not deep inside
    near = model.means_[2, 10:].copy()
    np.testing.assert_array_equal(model.project(near, alpha), near)


def test_fit_bic_and_layout(rng: np.random.Generator) -> None:
    """fit() picks K by BIC (two well-separated clusters → K = 2) and returns parameters in data units."""
    a = rng.normal(size=(300, D)) * 0.05
    b = rng.normal(size=(300, D)) * 0.05 + 3.0
    b[:, 7:10] *= 20.0  # pressure block in larger sensor units
    X = np.vstack([a, b])
    model = ReliableGMR(k_range=(1, 4), random_state=0).fit(X)
    assert model.n_components_ == 2
    assert model.means_.shape == (2, D) and model.covariances_.shape == (2, D, D)
    order = np.argsort(model.means_[:, 0])
    np.testing.assert_allclose(model.means_[order[1], 7:10], b[:, 7:10].mean(axis=0), rtol=1e-3)
    assert model.weights_.sum() == pytest.approx(1.0)


def test_fit_matches_sklearn_fixed_k(rng: np.random.Generator) -> None:
    """With fixed K = 1 the fitted mean and covariance equal the sample moments (sklearn's MLE)."""
    X = rng.normal(size=(400, D)) @ np.diag(np.linspace(0.1, 3.0, D))
    model = ReliableGMR(n_components=1, reg_covar=1e-9).fit(X)
    np.testing.assert_allclose(model.means_[0], X.mean(axis=0), atol=1e-10)
    np.testing.assert_allclose(model.covariances_[0], np.cov(X.T, bias=True), atol=1e-6)


def test_bad_shapes_raise() -> None:
    """Wrong shapes raise InputError naming the expected layout."""
    with pytest.raises(InputError, match="19"):
        ReliableGMR().fit(np.zeros((10, 5)))
    model = ReliableGMR().set_params_from(np.ones(1), np.zeros((1, D)), np.eye(D)[None])
    with pytest.raises(InputError, match="phi"):
        model.predict(np.zeros(4))


def test_sklearn_estimator_protocol() -> None:
    """get_params/clone round-trip the constructor arguments; an unfitted model refuses to predict."""
    from sklearn.base import clone

    model = ReliableGMR(n_components=2, s_min=1.0, s_max=4.0, beta=1.5)
    params = model.get_params()
    assert params["n_components"] == 2 and params["beta"] == 1.5
    twin = clone(model)
    assert twin.get_params() == params
    with pytest.raises(InputError, match="fit"):
        twin.predict(np.zeros(9))
