"""Gaussian mixture regression on a product manifold (Zeestraten et al., RA-L 2017).

Written by hand for the same reason as the GMM (see gmm.py): no maintained library does GMR
on (R^3 x S^3)^J. Given the input (time), each component is conditioned in the tangent
space at its own mean (covariance sub-blocks, so the conditional covariance is the exact
Gaussian one); the component predictions are then combined at the current estimate, their
offsets and covariances transported there, and the estimate iterated like a Karcher mean.
Transporting the component's precision to the estimate first and conditioning there, as
riepybdlib does, gives the same result: transport acts on the output block only. Details:
docs/geometry.md.
"""

from __future__ import annotations

import logging
from typing import NamedTuple

import numpy as np

from poppy_coach.analysis.gmm import RiemannianGMM, single_thread_blas
from poppy_coach.analysis.manifold import ProductManifold
from poppy_coach.skeleton import quaternion

log = logging.getLogger(__name__)

_CHUNK = 64  # query times per block: bounds the (chunk, K, ...) intermediate arrays


class _Conditioned(NamedTuple):
    """The components conditioned on the input, in each component's own tangent spaces."""

    input_factor: int
    in_sub: ProductManifold
    out_sub: ProductManifold
    mu_in: np.ndarray  # (K, ambient_in)
    mu_out: np.ndarray  # (K, ambient_out)
    gain: np.ndarray  # (K, d_out, d_in): S_oi S_ii^-1
    cond_cov: np.ndarray  # (K, d_out, d_out): S_oo - S_oi S_ii^-1 S_io


def _output_factors(gmm: RiemannianGMM, input_factor: int) -> list[int]:
    n = gmm.manifold_.n_factors
    if not 0 <= input_factor < n:
        raise IndexError(f"input_factor {input_factor} out of range 0..{n - 1}")
    return [i for i in range(n) if i != input_factor]


def gmr_output_manifold(gmm: RiemannianGMM, input_factor: int = 0) -> ProductManifold:
    """The manifold of GMR's output: every factor of the model except ``input_factor``."""
    sub, _, _ = gmm.manifold_.sub_manifold(_output_factors(gmm, input_factor))
    return sub


def _sign_continuous(manifold: ProductManifold, x: np.ndarray) -> np.ndarray:
    """Flip output quaternions along the query axis so consecutive ones have a positive dot
    (same rotations; easier to plot and to compare)."""
    idx = manifold.sphere_ambient_index
    if not idx.size:
        return x
    x = x.copy()
    x[:, idx] = quaternion.make_sign_continuous(x[:, idx])
    return x


def gmr(
    gmm: RiemannianGMM,
    t: np.ndarray,
    input_factor: int = 0,
    tol: float = 1e-8,
    max_iter: int = 50,
) -> tuple[np.ndarray, np.ndarray]:
    """Condition the model on input values t; returns, per query, the output mean point
    (M, ambient_out) and the full output covariance (M, d_out, d_out) in the tangent space
    at that mean (layout of :func:`gmr_output_manifold`).

    t is (M,) for a one-dimensional input factor (time), else (M, ambient_in)."""
    manifold = gmm.manifold_
    out_factors = _output_factors(gmm, input_factor)
    in_sub, in_amb, in_tan = manifold.sub_manifold([input_factor])
    out_sub, out_amb, out_tan = manifold.sub_manifold(out_factors)
    t = np.asarray(t, dtype=float)
    t = t.reshape(-1, in_sub.ambient_dim)
    if not np.all(np.isfinite(t)):
        raise ValueError("GMR input contains NaN or infinite values")
    t = in_sub.project(t)

    cov = gmm.covariances_
    s_ii = cov[:, in_tan[:, None], in_tan[None, :]]
    s_oi = cov[:, out_tan[:, None], in_tan[None, :]]
    s_oo = cov[:, out_tan[:, None], out_tan[None, :]]
    # A = S_oi S_ii^-1 and the conditional covariance S_oo - A S_io, at each component mean.
    gain = np.swapaxes(np.linalg.solve(s_ii, np.swapaxes(s_oi, 1, 2)), 1, 2)
    cond_cov = s_oo - gain @ np.swapaxes(s_oi, 1, 2)
    parts = _Conditioned(input_factor, in_sub, out_sub, gmm.means_[:, in_amb],
                         gmm.means_[:, out_amb], gain, cond_cov)

    means = np.empty((len(t), out_sub.ambient_dim))
    covs = np.empty((len(t), out_sub.tangent_dim, out_sub.tangent_dim))
    with single_thread_blas():
        for start in range(0, len(t), _CHUNK):
            block = slice(start, start + _CHUNK)
            means[block], covs[block] = _gmr_block(gmm, parts, t[block], tol, max_iter)
    return _sign_continuous(out_sub, means), covs


def _gmr_block(gmm: RiemannianGMM, c: _Conditioned, t: np.ndarray, tol: float, max_iter: int):
    out_sub = c.out_sub
    h = np.exp(gmm.log_responsibilities(t, factors=[c.input_factor]))  # (M, K)
    delta = c.in_sub.log(t[:, None, :], c.mu_in[None, :, :])  # (M, K, d_in)
    offset = np.einsum("koi,mki->mko", c.gain, delta)  # at each component's output mean
    # Start from the prediction of the most responsible component.
    best = np.argmax(h, axis=1)
    x = out_sub.exp(offset[np.arange(len(t)), best], c.mu_out[best])
    for _ in range(max_iter):
        pred = (out_sub.log_outer(c.mu_out, x)
                + out_sub.transport(offset, c.mu_out[None], x[:, None]))
        step = np.einsum("mk,mkd->md", h, pred)
        if np.max(np.linalg.norm(step, axis=-1)) < tol:
            break
        x = out_sub.exp(step, x)
    else:
        log.warning("GMR did not converge in %d iterations (last step %.2e)",
                    max_iter, np.max(np.linalg.norm(step, axis=-1)))
    # Law of total covariance at the estimate: transported component covariances plus the
    # spread of the component predictions around the combined one.
    weighted = pred * np.sqrt(h)[..., None]
    total = (out_sub.transport_mixture_covariance(h, c.cond_cov, c.mu_out, x)
             + np.swapaxes(weighted, 1, 2) @ weighted - step[:, :, None] * step[:, None, :])
    return x, 0.5 * (total + np.swapaxes(total, 1, 2))
