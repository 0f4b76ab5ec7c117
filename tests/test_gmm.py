"""Riemannian GMM: EM monotonicity (real KERAAL and synthetic data), BIC, marginals, files."""

import io

import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm
from sklearn.mixture import GaussianMixture

from poppy_coach.analysis.gmm import RiemannianGMM, _precision_cholesky, n_parameters
from poppy_coach.analysis.manifold import Euclidean, ProductManifold, Sphere3
from poppy_coach.errors import ModelError
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.skeleton.joints import UPPER_BODY, Joint
from poppy_coach.skeleton.quaternion import make_sign_continuous

KERAAL = SHARED_DATA_DIR / "keraal" / "kinect"
SMALL = ProductManifold([Euclidean(1), Sphere3(), Euclidean(3)])


def _keraal_features(exercise: str) -> tuple[np.ndarray, ProductManifold]:
    """Crude paper features of the correct recordings: time (s), then per upper-body joint
    its quaternion and its position relative to SpineShoulder over the spine length."""
    from poppy_coach.recordings import read_recording

    files = sorted((KERAAL / exercise).glob(f"G3-{exercise}-C-*.txt"))
    if not files:
        pytest.skip(f"no KERAAL recordings of {exercise} under {KERAAL}")
    joints = list(UPPER_BODY)
    manifold = ProductManifold([Euclidean(1)] + [Sphere3(), Euclidean(3)] * len(joints))
    rows = []
    for f in files:
        r = read_recording(f)
        rel = r.positions[:, joints] - r.positions[:, [Joint.SpineShoulder]]
        spine = np.linalg.norm(r.positions[:, Joint.SpineShoulder] - r.positions[:, Joint.SpineMid],
                               axis=-1)
        rel /= spine.mean()
        q = make_sign_continuous(r.orientations[:, joints])
        per_joint = np.concatenate([q, rel], axis=-1).reshape(len(rel), -1)
        rows.append(np.concatenate([(r.timestamps - r.timestamps[0])[:, None], per_joint], axis=1))
    return manifold.project(np.concatenate(rows)), manifold


def _sample(manifold, means, covs, counts, seed):
    """Points Exp_mu(v), v ~ N(0, Sigma), per component."""
    rng = np.random.default_rng(seed)
    parts = [manifold.exp(rng.multivariate_normal(np.zeros(len(c)), c, size=n), m)
             for m, c, n in zip(means, covs, counts)]
    return np.concatenate(parts)


def _random_cov(rng, d, scale):
    a = rng.normal(size=(d, d)) * scale
    return a @ a.T + 1e-3 * scale**2 * np.eye(d)


def _three_clusters(seed=0, n=150):
    rng = np.random.default_rng(seed)
    means = np.array([
        np.r_[0.0, 1, 0, 0, 0, 0.0, 0.0, 0.0],
        np.r_[5.0, np.cos(0.6), np.sin(0.6), 0, 0, 1.0, 0.0, 0.0],
        np.r_[10.0, np.cos(0.6), 0, 0, np.sin(0.6), 0.0, 1.0, 0.0],
    ])
    covs = [_random_cov(rng, SMALL.tangent_dim, 0.1) + np.diag([1.0] + [0] * 6) for _ in range(3)]
    return _sample(SMALL, means, covs, [n] * 3, seed), means


def _non_decreasing(history):
    h = np.asarray(history)
    return np.all(np.diff(h) >= -1e-9 * np.abs(h[1:]))


@pytest.mark.parametrize("exercise", ["CTK", "ELK", "RTK"])
def test_em_log_likelihood_never_decreases_on_keraal(exercise):
    X, manifold = _keraal_features(exercise)
    for k in (4, 8):
        gmm = RiemannianGMM(n_components=k, tol=1e-6).fit(X, manifold)
        assert len(gmm.log_likelihood_history_) > 3
        assert _non_decreasing(gmm.log_likelihood_history_), np.diff(gmm.log_likelihood_history_)
        # The final history entry is the log-likelihood of the fitted model.
        assert gmm.score_samples(X).sum() == pytest.approx(gmm.log_likelihood_history_[-1],
                                                           rel=1e-10)


def test_em_log_likelihood_never_decreases_on_synthetic_data():
    rng = np.random.default_rng(5)
    means = SMALL.project(np.c_[np.arange(6.0), rng.normal(size=(6, 7))])
    # Strongly anisotropic covariances: the case where a plain Karcher M-step can lose.
    covs = [np.diag(np.r_[0.5, rng.uniform(1e-5, 0.3, 6)]) for _ in range(6)]
    X = _sample(SMALL, means, covs, [80] * 6, 5)
    for k in (2, 5, 8):
        gmm = RiemannianGMM(n_components=k, tol=1e-8, max_iter=200).fit(X, SMALL)
        assert _non_decreasing(gmm.log_likelihood_history_)


def test_bic_selects_the_true_number_of_clusters():
    X, _ = _three_clusters()
    gmm = RiemannianGMM(n_components=None, max_components=6).fit(X, SMALL)
    assert gmm.n_components_ == 3
    assert gmm.bic_ == min(gmm.bic_by_n_components_.values())
    ll = gmm.score_samples(X).sum()
    assert gmm.bic_ == pytest.approx(-2 * ll + n_parameters(3, SMALL.tangent_dim) * np.log(len(X)))


def test_bic_without_time_factor():
    """No time factor: seeded initialisation; clusters apart on the sphere and in R^2."""
    m = ProductManifold([Sphere3(), Euclidean(2)])
    rng = np.random.default_rng(1)
    means = m.project(np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 3, 0],
                                [0.5, 0.5, 0.5, 0.5, 0, 3]], float))
    X = _sample(m, means, [_random_cov(rng, 5, 0.05) for _ in range(3)], [100] * 3, 1)
    gmm = RiemannianGMM(max_components=5).fit(X, m)
    assert gmm.n_components_ == 3
    found = m.dist(gmm.means_[:, None], means[None])
    assert np.all(found.min(axis=0) < 0.05)


def test_parameter_count():
    # 2 components in R^1: 1 weight, 2 means, 2 variances.
    assert n_parameters(2, 1) == 5
    assert n_parameters(1, 67) == 67 + 67 * 68 // 2


def test_euclidean_case_matches_scikit_learn():
    rng = np.random.default_rng(2)
    m = ProductManifold([Euclidean(1), Euclidean(2)])
    X = np.concatenate([rng.multivariate_normal(mu, _random_cov(rng, 3, 0.3), 200)
                        for mu in ([0, 0, 0], [4, 2, -1], [8, -2, 1])])
    ours = RiemannianGMM(n_components=3, tol=1e-10, max_iter=500).fit(X, m)
    ref = GaussianMixture(3, covariance_type="full", reg_covar=1e-4, tol=1e-10,
                          max_iter=500, random_state=0).fit(X)
    assert ours.score_samples(X).mean() == pytest.approx(ref.score_samples(X).mean(), abs=1e-6)
    order = np.argsort(ref.means_[:, 0])
    np.testing.assert_allclose(ours.means_, ref.means_[order], atol=1e-5)
    np.testing.assert_allclose(ours.covariances_, ref.covariances_[order], atol=1e-5)
    # One component: the density is the Gaussian of the data's mean and covariance.
    one = RiemannianGMM(n_components=1).fit(X, m)
    expected = multivariate_normal(X.mean(0), np.cov(X.T, bias=True) + 1e-4 * np.eye(3)).logpdf(X)
    np.testing.assert_allclose(one.score_samples(X), expected, rtol=1e-10)


def test_one_component_mean_is_the_karcher_mean():
    X, _ = _three_clusters()
    gmm = RiemannianGMM(n_components=1).fit(X, SMALL)
    # EM's Karcher iterations stop at an update below gmm.KARCHER_TOL (1e-6).
    assert SMALL.dist(gmm.means_[0], SMALL.karcher_mean(X)) < 1e-5


def test_quaternion_signs_do_not_matter():
    X, _ = _three_clusters(seed=3)
    flipped = X.copy()
    rows = np.random.default_rng(3).random(len(X)) < 0.5
    flipped[rows, 1:5] *= -1
    a = RiemannianGMM(n_components=3).fit(X, SMALL)
    b = RiemannianGMM(n_components=3).fit(flipped, SMALL)
    np.testing.assert_allclose(a.score_samples(X), b.score_samples(flipped), rtol=1e-9)


def test_marginal_is_the_covariance_sub_block():
    X, _ = _three_clusters(seed=4)
    gmm = RiemannianGMM(n_components=3).fit(X, SMALL)
    # Time alone: a 1-D mixture of normals.
    t = np.linspace(-2, 12, 50)
    expected = np.log(sum(w * norm(m[0], np.sqrt(c[0, 0])).pdf(t)
                          for w, m, c in zip(gmm.weights_, gmm.means_, gmm.covariances_)))
    probe = np.repeat(X[:1], 50, axis=0)
    probe[:, 0] = t
    np.testing.assert_allclose(gmm.score_samples(probe, factors=[0]), expected, rtol=1e-10)
    # The chosen factors' columns alone give the same marginal.
    np.testing.assert_allclose(gmm.score_samples(t[:, None], factors=[0]), expected, rtol=1e-10)
    # Orientation and position without time.
    sub_x = X[:, 1:]
    lp = gmm.score_samples(X, factors=[1, 2])
    np.testing.assert_allclose(gmm.score_samples(sub_x, factors=[1, 2]), lp)
    resp = np.exp(gmm.log_responsibilities(X))
    np.testing.assert_allclose(resp.sum(1), 1.0)
    assert gmm.score_samples(X[:7]).shape == (7,)
    assert gmm.score_samples(X[:6].reshape(2, 3, -1)).shape == (2, 3)


def _round_trip(arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def test_arrays_round_trip_gives_identical_scores():
    X, _ = _three_clusters(seed=6)
    gmm = RiemannianGMM(n_components=3).fit(X, SMALL)
    back = RiemannianGMM.from_arrays(_round_trip(gmm.to_arrays()), SMALL)
    np.testing.assert_array_equal(back.score_samples(X), gmm.score_samples(X))
    np.testing.assert_array_equal(back.score_samples(X, factors=[0, 2]),
                                  gmm.score_samples(X, factors=[0, 2]))
    assert back.manifold_ == SMALL
    assert back.log_likelihood_history_ == gmm.log_likelihood_history_
    assert RiemannianGMM.from_arrays(gmm.to_arrays()).manifold_ == SMALL


def test_sphere_floor_widens_only_the_orientations_and_survives_the_round_trip():
    """``reg_covar_sphere``: the S^3 coordinates' own covariance floor (the orientations a
    sensor estimates worse than its positions), the other coordinates keep ``reg_covar``."""
    X, _ = _three_clusters(seed=8)
    plain = RiemannianGMM(n_components=3, reg_covar=1e-4).fit(X, SMALL)
    wide = RiemannianGMM(n_components=3, reg_covar=1e-4, reg_covar_sphere=0.5).fit(X, SMALL)
    sphere = SMALL.sphere_tangent_index.ravel()
    others = np.setdiff1d(np.arange(SMALL.tangent_dim), sphere)
    diag_plain = np.diagonal(plain.covariances_, axis1=1, axis2=2)
    diag_wide = np.diagonal(wide.covariances_, axis1=1, axis2=2)
    assert np.all(diag_wide[:, sphere] >= 0.5) and np.all(diag_plain[:, sphere] < 0.5)
    np.testing.assert_allclose(diag_wide[:, others], diag_plain[:, others], rtol=0.05)
    back = RiemannianGMM.from_arrays(_round_trip(wide.to_arrays()), SMALL)
    assert back.reg_covar_sphere == 0.5 and back.reg_covar == 1e-4
    np.testing.assert_array_equal(back.score_samples(X), wide.score_samples(X))


def test_from_arrays_rejects_bad_input():
    X, _ = _three_clusters(seed=7)
    good = RiemannianGMM(n_components=2).fit(X, SMALL).to_arrays()
    cases = {
        "means": lambda d: d.pop("means"),
        "covariances": lambda d: d.__setitem__("covariances", d["covariances"][:, :3, :3]),
        "weights": lambda d: d.__setitem__("weights", d["weights"] * 2),
        "gmm_version": lambda d: d.__setitem__("gmm_version", np.array(99)),
        "hyper": lambda d: d.__setitem__("hyper", d["hyper"][:6]),  # layout 1's
    }
    for key, spoil in cases.items():
        d = dict(good)
        spoil(d)
        with pytest.raises(ModelError, match=key):
            RiemannianGMM.from_arrays(d, SMALL, source="model.npz")
    with pytest.raises(ModelError, match="manifold_signature"):
        RiemannianGMM.from_arrays(good, ProductManifold([Euclidean(1), Euclidean(3), Sphere3()]))
    bad = dict(good)
    bad["covariances"] = -bad["covariances"]
    with pytest.raises(ModelError, match="positive definite"):
        RiemannianGMM.from_arrays(bad, SMALL)


def test_degenerate_data_without_regularisation_is_a_clear_error():
    X = np.repeat(SMALL.project(np.r_[0.0, 1, 0, 0, 0, 1, 2, 3])[None], 20, axis=0)
    with pytest.raises(ValueError, match="reg_covar"):
        RiemannianGMM(n_components=1, reg_covar=0.0).fit(X, SMALL)
    zero = X.copy()
    zero[3, 1:5] = 0.0
    with pytest.raises(ValueError, match="row 3"):
        RiemannianGMM(n_components=1).fit(zero, SMALL)
    with pytest.raises(ValueError, match="NaN"):
        RiemannianGMM(n_components=1).fit(np.full((5, 8), np.nan), SMALL)


def test_precision_factors_are_upper_and_invert_the_covariances():
    a = np.random.default_rng(3).normal(size=(3, 8, 40))
    cov = a @ np.swapaxes(a, 1, 2) / 40 + 1e-4 * np.eye(8)
    u = _precision_cholesky(cov)
    assert np.all(np.tril(u, -1) == 0)
    np.testing.assert_allclose(u @ np.swapaxes(u, 1, 2) @ cov,
                               np.broadcast_to(np.eye(8), cov.shape),
                               atol=1e-9)
    with pytest.raises(np.linalg.LinAlgError):
        _precision_cholesky(-cov)
