"""GMR on the manifold: a known curve on S^3 x R^3 recovered, exact Gaussian conditioning."""

import numpy as np
import pytest

from poppy_coach.analysis.gmm import RiemannianGMM
from poppy_coach.analysis.gmr import gmr, gmr_output_manifold
from poppy_coach.analysis.manifold import Euclidean, ProductManifold, Sphere3

M = ProductManifold([Euclidean(1), Sphere3(), Euclidean(3)])
OUT = ProductManifold([Sphere3(), Euclidean(3)])
SIGMA = 0.02


def _curve(t: np.ndarray) -> np.ndarray:
    """A smooth curve on S^3 x R^3: a steady rotation and a helix."""
    q = ProductManifold([Sphere3()]).exp(t[:, None] * [0.5, 0.3, -0.2], np.array([1.0, 0, 0, 0]))
    return np.c_[q, np.sin(t), np.cos(t), 0.3 * t]


@pytest.fixture(scope="module")
def curve_model():
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 2 * np.pi, 1200))
    y = OUT.exp(rng.normal(size=(len(t), OUT.tangent_dim)) * SIGMA, _curve(t))
    # Random quaternion signs: the model must not care.
    y[:, :4] *= rng.choice([-1.0, 1.0], size=(len(t), 1))
    return RiemannianGMM(n_components=15).fit(np.c_[t, y], M)


def test_gmr_recovers_a_smooth_curve(curve_model):
    t = np.linspace(0.2, 2 * np.pi - 0.2, 200)
    means, covs = gmr(curve_model, t)
    assert gmr_output_manifold(curve_model) == OUT
    assert means.shape == (200, 7) and covs.shape == (200, 6, 6)
    err = OUT.dist(means, _curve(t))
    # The noise per point has norm ~ SIGMA * sqrt(6) = 0.05; the regression averages it out.
    assert err.mean() < 0.4 * SIGMA * np.sqrt(6)
    assert err.max() < SIGMA * np.sqrt(6)
    # The output covariance is the noise's, not zero nor the spread of the whole curve.
    variance = np.diagonal(covs, axis1=1, axis2=2).mean(axis=1)
    assert np.all((variance > 0.5 * SIGMA**2) & (variance < 3 * SIGMA**2))
    np.testing.assert_allclose(covs, np.swapaxes(covs, 1, 2))
    assert np.linalg.eigvalsh(covs).min() > 0
    # Output quaternions are unit and sign-continuous along t.
    np.testing.assert_allclose(np.linalg.norm(means[:, :4], axis=1), 1.0)
    assert np.all(np.sum(means[1:, :4] * means[:-1, :4], axis=1) > 0)


def test_gmr_is_vectorised_over_queries(curve_model):
    t = np.linspace(0, 6, 150)  # more than one block of queries
    means, covs = gmr(curve_model, t)
    for i in (0, 70, 149):
        m1, c1 = gmr(curve_model, t[i : i + 1])
        assert OUT.dist(m1[0], means[i]) < 1e-9
        np.testing.assert_allclose(c1[0], covs[i], atol=1e-12)


def test_one_euclidean_component_is_linear_gaussian_conditioning():
    rng = np.random.default_rng(1)
    m = ProductManifold([Euclidean(1), Euclidean(2)])
    a = rng.normal(size=(3, 3))
    X = rng.multivariate_normal([1.0, 2.0, -1.0], a @ a.T, size=500)
    gmm = RiemannianGMM(n_components=1).fit(X, m)
    mu, s = gmm.means_[0], gmm.covariances_[0]
    t = np.array([-1.0, 0.5, 3.0])
    means, covs = gmr(gmm, t)
    expected = mu[1:] + np.outer(t - mu[0], s[1:, 0] / s[0, 0])
    np.testing.assert_allclose(means, expected, atol=1e-12)
    cond = s[1:, 1:] - np.outer(s[1:, 0], s[0, 1:]) / s[0, 0]
    np.testing.assert_allclose(covs, np.broadcast_to(cond, covs.shape), atol=1e-12)


def test_one_component_at_its_mean_time_gives_the_marginal():
    """Conditioning at the mean input leaves the output mean and the marginal covariance
    (the sub-block, not a truncated factor of the joint covariance)."""
    rng = np.random.default_rng(2)
    centre = M.project(np.r_[0.0, 0.9, 0.1, -0.3, 0.2, 1.0, 2.0, 3.0])
    a = rng.normal(size=(7, 7)) * 0.1
    X = M.exp(rng.multivariate_normal(np.zeros(7), a @ a.T, size=400), centre)
    gmm = RiemannianGMM(n_components=1).fit(X, M)
    means, covs = gmr(gmm, gmm.means_[:, 0])
    assert OUT.dist(means[0], gmm.means_[0, 1:]) < 1e-12
    s = gmm.covariances_[0]
    expected = s[1:, 1:] - np.outer(s[1:, 0], s[0, 1:]) / s[0, 0]
    np.testing.assert_allclose(covs[0], expected, atol=1e-12)


def test_input_factor_other_than_time():
    """Conditioning on the orientation predicts time and position."""
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0, 2, 600))
    y = OUT.exp(rng.normal(size=(600, 6)) * SIGMA, _curve(t))
    gmm = RiemannianGMM(n_components=6).fit(np.c_[t, y], M)
    q = _curve(np.array([0.5, 1.5]))[:, :4]
    means, covs = gmr(gmm, q, input_factor=1)
    assert gmr_output_manifold(gmm, 1) == ProductManifold([Euclidean(1), Euclidean(3)])
    np.testing.assert_allclose(means[:, 0], [0.5, 1.5], atol=0.1)
    assert covs.shape == (2, 4, 4)
    with pytest.raises(IndexError):
        gmr(gmm, q, input_factor=5)
