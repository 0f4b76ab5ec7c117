"""Gaussian mixture model on a product manifold, fitted by EM (Zeestraten et al., RA-L 2017).

Written by hand: scikit-learn's GaussianMixture is Euclidean, geomstats' Riemannian EM only
fits isotropic Gaussians on the hypersphere, and riepybdlib (the reference implementation)
is unmaintained, slow and works in the linear domain. Each component is a Gaussian in the
tangent space at its mean: N(Log_mu(x); 0, Sigma). Everything is in the log domain
(Cholesky log-determinants, logsumexp). Algorithm and parameter count: docs/geometry.md.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass

import numpy as np
from threadpoolctl import ThreadpoolController

from poppy_coach.analysis.logdomain import logsumexp
from poppy_coach.analysis.manifold import Euclidean, ProductManifold
from poppy_coach.errors import ModelError

log = logging.getLogger(__name__)

_LOG_2PI = np.log(2 * np.pi)
ARRAYS_VERSION = 2  # layout of to_arrays(); bump on any change (2: hyper holds reg_covar_sphere)
# Karcher tolerance inside EM (norm of the last mean update, radians / feature units):
# a mean error of 1e-6 changes the log-likelihood by ~N_k * 1e-12 / reg_covar, far below
# EM's own tolerance, and costs about half the iterations of 1e-8.
KARCHER_TOL = 1e-6
_threadpools: ThreadpoolController | None = None


def single_thread_blas() -> AbstractContextManager:
    """Context limiting BLAS to one thread. The model's matrices are small (d ~ 70): with
    OpenBLAS threads on a loaded 2-core board, EM measured 10x slower than single-threaded."""
    global _threadpools
    if _threadpools is None:
        _threadpools = ThreadpoolController()
    return _threadpools.limit(limits=1, user_api="blas")


def _inverse_lower(chol: np.ndarray) -> np.ndarray:
    """Inverses of (K, d, d) lower-triangular factors by forward substitution, the K at once:
    row i of L^-1 from the rows above it. What a triangular solve does (scipy's is no more
    exact, and importing scipy.linalg costs scoring 0.2 s); exact zeros above the diagonal."""
    inverse = np.zeros_like(chol)
    for i in range(chol.shape[-1]):
        row = -(chol[:, i:i + 1, :i] @ inverse[:, :i, :])[:, 0, :]
        row[:, i] += 1.0
        inverse[:, i, :] = row / chol[:, i, i, None]
    return inverse


def _precision_cholesky(covariances: np.ndarray) -> np.ndarray:
    """(K, d, d) covariances -> (K, d, d) upper factors U with U U^T = Sigma^-1.

    Raises numpy.linalg.LinAlgError when a covariance is not positive definite.
    """
    # Single-threaded here too (the marginals of scoring, loading a model): OpenBLAS
    # threads made these small factorisations many times slower on a loaded 2-core
    # machine, most of all on the first fit of a process (the pool starting).
    with single_thread_blas():
        return np.swapaxes(_inverse_lower(np.linalg.cholesky(covariances)), 1, 2)


def _log_gaussian(tangents: np.ndarray, prec_chol: np.ndarray) -> np.ndarray:
    """log N(v; 0, Sigma) for tangents (K, N, d) and precision factors (K, d, d) -> (N, K)."""
    d = tangents.shape[-1]
    z = tangents @ prec_chol  # (K, N, d)
    maha = np.einsum("knd,knd->kn", z, z)
    log_det_prec = np.log(np.diagonal(prec_chol, axis1=-2, axis2=-1)).sum(-1)  # (K,)
    return (-0.5 * (d * _LOG_2PI + maha) + log_det_prec[:, None]).T


@dataclass(frozen=True)
class Marginal:
    """A fitted GMM's marginal over a subset of its manifold's factors: each component's
    Gaussian restricted to the factors' tangent coordinates (the covariance sub-block)."""

    manifold: ProductManifold  # the product of the chosen factors, in the order given
    ambient: np.ndarray  # their columns in the full manifold's ambient vectors
    tangent: np.ndarray  # their columns in the full manifold's tangent vectors
    means: np.ndarray  # (K, len(ambient)) the component means' coordinates
    precision_factors: np.ndarray  # (K, d, d) upper U with U U^T = Sigma_sub^-1
    log_normalisers: np.ndarray  # (K,) log w_k - d/2 log 2 pi + log det U_k


def n_parameters(n_components: int, tangent_dim: int) -> int:
    """Free parameters of a K-component full-covariance GMM on a d-dimensional manifold:
    K-1 weights, K means (d each: a point of the manifold), K symmetric d x d covariances."""
    k, d = n_components, tangent_dim
    return (k - 1) + k * d + k * d * (d + 1) // 2


class RiemannianGMM:
    """GMM over points of a :class:`ProductManifold` (sklearn style; learned attributes end
    with ``_``). ``n_components=None`` chooses K in 1..max_components by BIC."""

    def __init__(
        self,
        n_components: int | None = None,
        max_components: int = 10,
        reg_covar: float = 1e-4,
        tol: float = 1e-4,
        max_iter: int = 100,
        random_state: int = 0,
        reg_covar_sphere: float | None = None,
    ):
        self.n_components = n_components
        self.max_components = max_components
        self.reg_covar = reg_covar
        # Floor added to the covariance of the S^3 factors' tangent coordinates (None: the
        # same as reg_covar): a sensor whose orientations are less reliable than its
        # positions gets a wider one, so that they weigh less in the likelihood.
        self.reg_covar_sphere = reg_covar_sphere
        self.tol = tol
        self.max_iter = max_iter
        self.random_state = random_state

    # -- fitting ----------------------------------------------------------------------------

    def fit(self, X: np.ndarray, manifold: ProductManifold,
            init: "RiemannianGMM | None" = None) -> "RiemannianGMM":
        """Fit by EM. X (N, ambient) points; factor 0 is time when it is Euclidean(1).
        ``init``: a fitted GMM with ``n_components`` components whose responsibilities on X
        start EM (a warm start: a model of nearly the same data converges in a few
        iterations, where the time-binned start takes tens)."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != manifold.ambient_dim:
            raise ValueError(f"X must be (N, {manifold.ambient_dim}), got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("X contains NaN or infinite values")
        if manifold.sphere_ambient_index.size:
            norms = np.linalg.norm(X[:, manifold.sphere_ambient_index], axis=-1)  # (N, J)
            if norms.min() < 1e-6:
                row, j = np.unravel_index(np.argmin(norms), norms.shape)
                raise ValueError(f"X row {row}: quaternion factor {j} of the manifold's S^3 "
                                 f"factors is (near) zero; it cannot be an orientation")
        X = manifold.project(X)
        n = len(X)
        if self.n_components is not None:
            if not 1 <= self.n_components <= n:
                raise ValueError(f"n_components must be in 1..{n}, got {self.n_components}")
            candidates = [self.n_components]
        else:
            candidates = list(range(1, min(self.max_components, n) + 1))
        best = None
        self.bic_by_n_components_: dict[int, float] = {}
        for k in candidates:
            try:
                with single_thread_blas():
                    fit = self._fit_k(X, manifold, k, init)
            except np.linalg.LinAlgError:
                raise ValueError(f"EM with K={k}: a covariance is not positive definite; "
                                 f"increase reg_covar (now {self.reg_covar})") from None
            bic = (-2.0 * fit["log_likelihood_history"][-1]
                   + n_parameters(k, manifold.tangent_dim) * np.log(n))
            self.bic_by_n_components_[k] = float(bic)
            log.debug("K=%d: log-likelihood %.1f after %d iterations, BIC %.1f",
                      k, fit["log_likelihood_history"][-1], fit["n_iter"], bic)
            if best is None or bic < best[0]:
                best = (bic, fit)
        bic, fit = best
        self.manifold_ = manifold
        self.n_components_ = len(fit["weights"])
        self.weights_ = fit["weights"]
        self.means_ = fit["means"]
        self.covariances_ = fit["covariances"]
        self.log_likelihood_history_ = fit["log_likelihood_history"]
        self.n_iter_ = fit["n_iter"]
        self.converged_ = fit["converged"]
        self.bic_ = float(bic)
        self._marginals: dict[tuple[int, ...], Marginal] = {}
        return self

    def _initial_labels(self, X: np.ndarray, manifold: ProductManifold, k: int) -> np.ndarray:
        """Deterministic start: 1-D k-means on time from equal-width time bins.

        Without a time factor, k distinct points drawn with random_state seed a nearest-
        point (geodesic) assignment."""
        if isinstance(manifold.factors[0], Euclidean) and manifold.factors[0].dim == 1:
            t = X[:, 0]
            lo, hi = t.min(), t.max()
            centres = lo + (np.arange(k) + 0.5) * (hi - lo) / k
            labels = np.full(len(t), -1)
            for _ in range(100):
                new = np.argmin(np.abs(t[:, None] - centres[None, :]), axis=1)
                if np.array_equal(new, labels):
                    break
                labels = new
                counts = np.bincount(labels, minlength=k)
                sums = np.bincount(labels, weights=t, minlength=k)
                centres = np.where(counts > 0, sums / np.maximum(counts, 1), centres)
            return labels
        rng = np.random.default_rng(self.random_state)
        seeds = X[rng.choice(len(X), size=k, replace=False)]
        return np.argmin(manifold.dist(X[:, None, :], seeds[None, :, :]), axis=1)

    def _scatter(self, tangents: np.ndarray, resp: np.ndarray, nk: np.ndarray) -> np.ndarray:
        """Weighted scatter (K, d, d) of tangents (K, N, d) about the means (tangent 0)."""
        return np.swapaxes(tangents * resp.T[:, :, None], 1, 2) @ tangents / nk[:, None, None]

    @staticmethod
    def _expected_log_lik(scatter: np.ndarray, prec_chol: np.ndarray) -> np.ndarray:
        """Per unit weight, the expected complete log-likelihood of each component (constant
        dropped): -(log|Sigma| + tr(Sigma^-1 S)) / 2 with Sigma^-1 = U U^T."""
        log_det = -2.0 * np.log(np.diagonal(prec_chol, axis1=-2, axis2=-1)).sum(-1)
        # tr(U^T S U) as the sum of (S U) * U: one matrix product, where the three-operand
        # einsum looped over K d^3 terms.
        trace = np.sum((scatter @ prec_chol) * prec_chol, axis=(1, 2))
        return -0.5 * (log_det + trace)

    def _sphere_floor(self) -> float:
        """The S^3 coordinates' covariance floor."""
        return self.reg_covar if self.reg_covar_sphere is None else self.reg_covar_sphere

    def _floor(self, manifold: ProductManifold) -> np.ndarray:
        """(tangent_dim,) the covariance floor: reg_covar on the Euclidean coordinates,
        ``_sphere_floor()`` on the S^3 ones."""
        floor = np.full(manifold.tangent_dim, float(self.reg_covar))
        floor[manifold.sphere_tangent_index.ravel()] = self._sphere_floor()
        return floor

    def _m_step(self, X, manifold, resp, old_means=None) -> tuple:
        """Plain M step: weights N_k/N, weighted Karcher means (warm-started at the previous
        means), Sigma = S + diag(floor) from the tangents at the final means.
        Returns (weights, means, cov, prec_chol, tangents, scatter)."""
        nk = resp.sum(0) + 10 * np.finfo(float).eps
        means, tangents = manifold.karcher_means(X, resp.T, init=old_means, tol=KARCHER_TOL)
        scatter = self._scatter(tangents, resp, nk)
        cov = scatter + np.diag(self._floor(manifold))
        return nk / len(X), means, cov, _precision_cholesky(cov), tangents, scatter

    def _safe_m_step(self, manifold, resp, plain: tuple, old: tuple) -> tuple:
        """Generalised-EM M step, used when the plain one lowered the log-likelihood.

        On curved factors the Karcher mean only approximately maximises the expected
        log-likelihood when Sigma is very anisotropic, and S + floor is not its exact
        maximiser either. Each component takes the best, by its expected complete-data
        log-likelihood under the new responsibilities, of (Karcher mean, S + floor),
        (previous mean, S + floor) and its previous parameters; the expected log-likelihood
        cannot decrease, hence neither can the log-likelihood."""
        weights, means, cov, prec_chol, tangents, scatter = (a.copy() for a in plain)
        old_means, old_tangents, old_cov, old_prec = old
        nk = resp.sum(0) + 10 * np.finfo(float).eps
        q = self._expected_log_lik(scatter, prec_chol)
        scatter_o = self._scatter(old_tangents, resp, nk)
        cov_o = scatter_o + np.diag(self._floor(manifold))
        prec_o = _precision_cholesky(cov_o)
        q_o = self._expected_log_lik(scatter_o, prec_o)
        q_prev = self._expected_log_lik(scatter_o, old_prec)
        at_old = np.maximum(q_o, q_prev) > q
        means[at_old], tangents[at_old] = old_means[at_old], old_tangents[at_old]
        unchanged = at_old & (q_prev >= q_o)
        refit = at_old & ~unchanged
        cov[refit], prec_chol[refit] = cov_o[refit], prec_o[refit]
        cov[unchanged], prec_chol[unchanged] = old_cov[unchanged], old_prec[unchanged]
        return weights, means, cov, prec_chol, tangents, scatter

    def _fit_k(self, X: np.ndarray, manifold: ProductManifold, k: int,
               init: "RiemannianGMM | None" = None) -> dict:
        if init is not None and init.n_components_ == k:
            resp = np.exp(init.log_responsibilities(X))
        else:
            labels = self._initial_labels(X, manifold, k)
            resp = np.zeros((len(X), k))
            resp[np.arange(len(X)), labels] = 1.0

        def e_step(params):
            weights, _, _, prec_chol, tangents, _ = params
            log_prob = _log_gaussian(tangents, prec_chol) + np.log(weights)
            log_norm = logsumexp(log_prob, axis=1)
            return log_prob - log_norm[:, None], float(log_norm.sum())

        params = self._m_step(X, manifold, resp)
        log_resp, ll = e_step(params)
        history = [ll]
        converged = False
        n_iter = 0
        for n_iter in range(1, self.max_iter + 1):
            resp = np.exp(log_resp)
            new = self._m_step(X, manifold, resp, params[1])
            new_log_resp, new_ll = e_step(new)
            if new_ll < ll:
                new = self._safe_m_step(manifold, resp, new,
                                        (params[1], params[4], params[2], params[3]))
                new_log_resp, new_ll = e_step(new)
            params, log_resp = new, new_log_resp
            history.append(new_ll)
            # Stop when the mean log-likelihood per point changes by less than tol.
            if abs(new_ll - ll) < self.tol * len(X):
                converged = True
                break
            ll = new_ll
        if not converged:
            log.warning("EM with K=%d did not converge in %d iterations", k, self.max_iter)
        weights, means, cov = params[:3]
        return {"weights": weights, "means": means, "covariances": cov,
                "log_likelihood_history": history, "n_iter": n_iter, "converged": converged}

    # -- scoring -----------------------------------------------------------------------------

    def marginal(self, factors: Sequence[int] | None = None) -> Marginal:
        """The marginal over ``factors`` (None: all of them), computed once per subset."""
        key = (tuple(range(self.manifold_.n_factors)) if factors is None
               else tuple(int(f) for f in factors))
        if key not in self._marginals:
            sub, amb, tan = self.manifold_.sub_manifold(key)
            prec_chol = _precision_cholesky(self.covariances_[:, tan[:, None], tan[None, :]])
            log_norm = (-0.5 * len(tan) * _LOG_2PI
                        + np.log(np.diagonal(prec_chol, axis1=1, axis2=2)).sum(-1)
                        + np.log(self.weights_))
            self._marginals[key] = Marginal(sub, amb, tan, self.means_[:, amb], prec_chol,
                                            log_norm)
        return self._marginals[key]

    def _weighted_log_prob(self, X: np.ndarray, factors: Sequence[int] | None) -> np.ndarray:
        marginal = self.marginal(factors)
        sub, amb, means, prec_chol = (marginal.manifold, marginal.ambient, marginal.means,
                                      marginal.precision_factors)
        X = np.asarray(X, dtype=float)
        if X.shape[-1] == self.manifold_.ambient_dim:
            X = X[..., amb]
        elif X.shape[-1] != sub.ambient_dim:
            raise ValueError(f"X must have {self.manifold_.ambient_dim} (all factors) or "
                             f"{sub.ambient_dim} (the chosen factors) columns, got {X.shape[-1]}")
        lead = X.shape[:-1]
        X = X.reshape(-1, sub.ambient_dim)
        tangents = sub.log_outer(X, means)
        with single_thread_blas():
            out = _log_gaussian(tangents, prec_chol) + np.log(self.weights_)
        return out.reshape(lead + (self.n_components_,))

    def score_samples(self, X: np.ndarray, factors: Sequence[int] | None = None) -> np.ndarray:
        """log p(x) per point (...,). With ``factors``, the marginal over those factors: the
        covariance sub-block in each component's tangent space. X holds either all ambient
        columns or only those of the chosen factors (in the order given)."""
        return logsumexp(self._weighted_log_prob(X, factors), axis=-1)

    def log_responsibilities(self, X: np.ndarray, factors: Sequence[int] | None = None
                             ) -> np.ndarray:
        """log p(k | x) (..., K), from the marginal over ``factors`` when given."""
        lp = self._weighted_log_prob(X, factors)
        return lp - logsumexp(lp, axis=-1, keepdims=True)

    # -- plain-array form (np.savez without pickle) ---------------------------------------

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Learned state as plain numeric arrays; from_arrays() restores identical scores."""
        return {
            "gmm_version": np.array(ARRAYS_VERSION),
            "manifold_signature": self.manifold_.signature(),
            "weights": self.weights_.copy(),
            "means": self.means_.copy(),
            "covariances": self.covariances_.copy(),
            "log_likelihood_history": np.array(self.log_likelihood_history_, dtype=float),
            "bic": np.array(self.bic_),
            "hyper": np.array([-1 if self.n_components is None else self.n_components,
                               self.max_components, self.reg_covar, self.tol, self.max_iter,
                               self.random_state, self._sphere_floor()], dtype=float),
        }

    @classmethod
    def from_arrays(
        cls, d: dict[str, np.ndarray], manifold: ProductManifold | None = None,
        source: str | None = None,
    ) -> "RiemannianGMM":
        """Inverse of to_arrays(); ``manifold`` (if given) must match the stored one.
        Raises ModelError naming the key at fault (``source`` names the file)."""

        def get(key: str) -> np.ndarray:
            if key not in d:
                raise ModelError(source, "missing array", where=f"key '{key}'")
            a = np.asarray(d[key])
            if a.dtype == object or not np.issubdtype(a.dtype, np.number):
                raise ModelError(source, f"not a numeric array ({a.dtype})", where=f"key '{key}'")
            if not np.all(np.isfinite(a)):
                raise ModelError(source, "contains NaN or infinite values", where=f"key '{key}'")
            return a

        version = get("gmm_version")
        if version.shape != () or int(version) != ARRAYS_VERSION:
            raise ModelError(source, f"unsupported GMM layout version {version!r} "
                             f"(this code reads {ARRAYS_VERSION})", where="key 'gmm_version'")
        try:
            stored = ProductManifold.from_signature(get("manifold_signature").astype(np.int64))
        except ValueError as exc:
            raise ModelError(source, str(exc), where="key 'manifold_signature'") from None
        if manifold is not None and manifold != stored:
            raise ModelError(source, f"model is for {stored!r}, not {manifold!r}",
                             where="key 'manifold_signature'")
        weights = get("weights").astype(float)
        means = get("means").astype(float)
        cov = get("covariances").astype(float)
        hyper = get("hyper").astype(float)
        k, a, t = len(weights), stored.ambient_dim, stored.tangent_dim
        checks = [
            ("weights", weights.ndim == 1 and k >= 1 and np.all(weights > 0)
             and abs(weights.sum() - 1) < 1e-6, "must be K positive numbers summing to 1"),
            ("means", means.shape == (k, a), f"must be ({k}, {a})"),
            ("covariances", cov.shape == (k, t, t) and np.allclose(cov, np.swapaxes(cov, 1, 2)),
             f"must be {k} symmetric {t} x {t} matrices"),
            ("hyper", hyper.shape == (7,) and hyper[2] > 0 and hyper[6] > 0,
             "must hold 7 numbers, the covariance floors positive"),
        ]
        for key, ok, what in checks:
            if not ok:
                raise ModelError(source, what, where=f"key '{key}'")
        if stored.sphere_ambient_index.size:
            norms = np.linalg.norm(means[:, stored.sphere_ambient_index], axis=-1)
            if np.abs(norms - 1).max() > 1e-6:
                raise ModelError(source, "a quaternion of a mean is not unit norm",
                                 where="key 'means'")
        try:
            _precision_cholesky(cov)
        except np.linalg.LinAlgError:
            raise ModelError(source, "a covariance is not positive definite",
                             where="key 'covariances'") from None
        n_comp, max_comp, reg, tol, max_iter, seed, reg_sphere = hyper.tolist()
        gmm = cls(None if n_comp < 0 else int(n_comp), int(max_comp), reg, tol, int(max_iter),
                  int(seed), reg_sphere)
        gmm.manifold_ = stored
        gmm.n_components_ = k
        gmm.weights_ = weights
        gmm.means_ = means
        gmm.covariances_ = cov
        gmm.log_likelihood_history_ = get("log_likelihood_history").astype(float).tolist()
        gmm.bic_ = float(get("bic"))
        gmm._marginals = {}
        return gmm
