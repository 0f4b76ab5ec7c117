"""Geometry of one frame against fixed bases, fast enough for the live path.

``ProductManifold`` (manifold.py) and ``RiemannianGMM.score_samples`` (gmm.py) are general:
any batch, any factor subset, checks on every call. For one frame they cost a few hundred
microseconds each, mostly numpy call overhead, and the live assessor needs, per frame, a
band of DTW distances, a Karcher mean of the motion-value window and four GMM scores (global
and three body parts) within a millisecond. Here everything that depends only on the fixed
bases (GMM means, ideal poses) is precomputed once: each base quaternion's conjugate as a
4x4 left-multiplication matrix, so that Log of one frame at N bases is one einsum; the
precision factors of each factor subset are the GMM's own (``RiemannianGMM.marginal``, computed
once per subset). Same formulas as manifold.py and gmm.py (atan2
log, q ~ -q), checked against them in tests/test_live.py.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from poppy_coach.analysis.gmm import RiemannianGMM
from poppy_coach.analysis.manifold import Euclidean, ProductManifold, Sphere3
from poppy_coach.skeleton.quaternion import L_INDEX, L_SIGN, qconj, qmul

# Quaternion products as matrices: a * b = L(a) b = R(b) a, with L(a)[i, k] = L_SIGN[i, k] *
# a[L_INDEX[i, k]] (the quaternion module's) and R(b)[i, k] = _SIGN_R[i, k] * b[L_INDEX[i, k]],
# read off its product (R(b)'s column k is e_k * b). _BlockProduct needs them as patterns: it
# fills one block-diagonal matrix for all joints in place, so that a frame's products are one
# BLAS call instead of a qmul per joint batch.
_SIGN_R = qmul(np.eye(4), np.ones(4)).T
_CONJ = qconj(np.ones(4))


class _BlockProduct:
    """For J quaternions q (J, 4), the (4J, 4J) matrix M with (X @ M)[n, 4j:4j+4] = the
    product of q_j with X[n, 4j:4j+4] (``side`` "left": q_j * x; "right": x * q_j).

    One BLAS product of all N points and J joints replaces N*J small products; the matrix
    is filled in place from q with one gather (numpy overhead, not arithmetic, is the cost).
    The "left" matrix's transpose is the product with conj(q_j) (L(conj a) = L(a)^T, entry
    by entry the same numbers).
    """

    def __init__(self, n_joints: int, side: str):
        sign = L_SIGN if side == "left" else _SIGN_R
        j, i, k = np.meshgrid(np.arange(n_joints), np.arange(4), np.arange(4), indexing="ij")
        # M[4j + k, 4j + i] = P(q_j)[i, k]: the transpose of the block-diagonal product matrix.
        self._rows = (4 * j + k).ravel()
        self._cols = (4 * j + i).ravel()
        self._src = (4 * j + L_INDEX[i, k]).ravel()
        self._sign = sign[i, k].ravel()
        self.matrix = np.zeros((4 * n_joints, 4 * n_joints))
        # One flat index into the matrix: a 1-D fancy assignment costs less than a 2-D one.
        self._flat = self.matrix.reshape(-1)
        self._at = self._rows * (4 * n_joints) + self._cols

    def set(self, q_flat: np.ndarray) -> np.ndarray:
        self._flat[self._at] = q_flat[self._src] * self._sign
        return self.matrix


class _Layout:
    """Where the quaternion and Euclidean coordinates of a manifold's points are."""

    def __init__(self, manifold: ProductManifold):
        s3 = [i for i, f in enumerate(manifold.factors) if isinstance(f, Sphere3)]
        eu = [i for i, f in enumerate(manifold.factors) if isinstance(f, Euclidean)]
        amb, tan = manifold.ambient_slices, manifold.tangent_slices

        def idx(slices, factors, width):
            return np.array([np.arange(slices[i].start, slices[i].stop) for i in factors],
                            dtype=np.intp).reshape(-1, width)

        self.q_amb, self.q_tan = idx(amb, s3, 4), idx(tan, s3, 3)
        self.e_amb = np.concatenate([np.arange(amb[i].start, amb[i].stop) for i in eu] or
                                    [np.zeros(0, np.intp)]).astype(np.intp)
        self.e_tan = np.concatenate([np.arange(tan[i].start, tan[i].stop) for i in eu] or
                                    [np.zeros(0, np.intp)]).astype(np.intp)
        self.tangent_dim = manifold.tangent_dim


def _s3_log_of_products(r: np.ndarray) -> np.ndarray:
    """(..., 4) r = conj(base) * x -> (..., 3) Log_base(x), as manifold.s3_log: q and -q are
    one rotation (the sign of w is folded into the scale), angle by atan2, and theta/|v|
    -> 1/|w| as |v| -> 0."""
    w = r[..., 0]
    v = r[..., 1:]
    aw = np.abs(w)
    nv = np.sqrt(np.einsum("...i,...i->...", v, v))
    far = nv >= 1e-12
    scale = np.divide(np.arctan2(nv, aw), nv, out=1.0 / np.maximum(aw, 1e-300), where=far)
    return v * np.copysign(scale, w)[..., None]


class BaseLog:
    """Log_{b_n}(x) of one point x at N fixed bases b (N, ambient) of ``manifold``."""

    def __init__(self, manifold: ProductManifold, bases: np.ndarray):
        self.layout = lay = _Layout(manifold)
        bases = np.asarray(bases, dtype=float)
        self.n = len(bases)
        self._q_flat = lay.q_amb.ravel()
        n_joints = len(lay.q_amb)
        # conj(b) * x = R(x) conj(b): the bases' conjugates times one matrix built from x.
        self._conj_bases = (bases[:, lay.q_amb] * _CONJ).reshape(self.n, 4 * n_joints)
        self._right = _BlockProduct(n_joints, "right")
        self._eu = bases[:, lay.e_amb]
        self._n_joints = n_joints

    def __call__(self, x: np.ndarray, lo: int = 0, hi: int | None = None) -> np.ndarray:
        """(hi - lo, tangent) tangent vectors of x at bases lo..hi-1."""
        lay = self.layout
        hi = self.n if hi is None else hi
        out = np.empty((hi - lo, lay.tangent_dim))
        r = self._conj_bases[lo:hi] @ self._right.set(x[self._q_flat])
        out[:, lay.q_tan] = _s3_log_of_products(r.reshape(hi - lo, self._n_joints, 4))
        out[:, lay.e_tan] = x[lay.e_amb] - self._eu[lo:hi]
        return out

    def dist(self, x: np.ndarray, lo: int = 0, hi: int | None = None) -> np.ndarray:
        v = self(x, lo, hi)
        return np.sqrt(np.einsum("nd,nd->n", v, v))


class PoseDistances:
    """Geodesic distances of points to N fixed bases, for DTW cost rows and matrices.

    For unit quaternions the S^3 distance depends only on |<b, x>| (the w of conj(b) * x),
    so a whole row is one product per joint and a few element-wise operations; the angle is
    atan2(sqrt(1 - w^2), |w|), exact to ~1e-8 rad near zero, which a DTW cost does not feel
    (the tangent vectors of ``BaseLog`` keep full precision where they are needed).
    """

    def __init__(self, manifold: ProductManifold, bases: np.ndarray):
        lay = _Layout(manifold)
        bases = np.asarray(bases, dtype=float)
        self._q_amb, self._e_amb = lay.q_amb, lay.e_amb
        self._bq = np.ascontiguousarray(np.moveaxis(bases[:, lay.q_amb], 0, -1))  # (J, 4, N)
        self._be = bases[:, lay.e_amb]  # (N, E)
        self._be2 = np.einsum("ne,ne->n", self._be, self._be)

    def _finish(self, w: np.ndarray, e: np.ndarray) -> np.ndarray:
        aw = np.minimum(np.abs(w), 1.0)
        theta = np.arctan2(np.sqrt(1.0 - aw * aw), aw)
        e2 = np.einsum("...e,...e->...", e, e)[..., None] + self._be2 - 2.0 * (e @ self._be.T)
        return np.sqrt(np.maximum(np.einsum("j...->...", theta * theta) + e2, 0.0))

    def row(self, x: np.ndarray) -> np.ndarray:
        """(N,) distances of one point."""
        q = x[self._q_amb]  # (J, 4)
        w = np.matmul(q[:, None, :], self._bq)[:, 0, :]  # (J, N)
        return self._finish(w, x[self._e_amb])

    def matrix(self, points: np.ndarray) -> np.ndarray:
        """(L, N) distances of L points."""
        q = np.moveaxis(points[:, self._q_amb], 1, 0)  # (J, L, 4)
        w = np.matmul(q, self._bq)  # (J, L, N)
        return self._finish(w, points[:, self._e_amb])


class WindowMean:
    """Karcher means and distances of small sets of points (the motion-value window) on a
    manifold, as ProductManifold.karcher_mean iterates: mu <- Exp_mu(mean Log_mu(x)) until
    the squared step is under ``tol``, from a given start."""

    def __init__(self, manifold: ProductManifold):
        self.layout = lay = _Layout(manifold)
        self._q_flat = lay.q_amb.ravel()
        self._n_joints = len(lay.q_amb)
        self._left = _BlockProduct(self._n_joints, "left")
        self._expo = np.empty((self._n_joints, 4))

    def _logs(self, q: np.ndarray, left: np.ndarray) -> np.ndarray:
        """(W, 4J) quaternions -> (W, J, 3) Log at mu, from mu's left product matrix
        (``_BlockProduct.set``): conj(mu) * x by its transpose."""
        r = q @ left.T
        return _s3_log_of_products(r.reshape(len(q), self._n_joints, 4))

    def mean(self, points: np.ndarray, start: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
        return self.mean_and_distances(points, start, tol, max_iter)[0]

    def mean_and_distances(self, points: np.ndarray, start: np.ndarray, tol: float,
                           max_iter: int) -> tuple[np.ndarray, np.ndarray]:
        """(Karcher mean, (W,) distances of the points to it); the distances come from the
        last iteration's tangent vectors, at the mean returned."""
        lay = self.layout
        q = points[:, self._q_flat]
        e = points[:, lay.e_amb]
        e_mean = np.add.reduce(e, axis=0) / len(e)  # the Euclidean factors' mean (e.mean's)
        e2 = np.einsum("we,we->w", e - e_mean, e - e_mean)
        mu_q = start[self._q_flat]  # flat (4J,), a copy
        ue = e_mean - start[lay.e_amb]
        logs = None
        ue2 = float(ue @ ue)
        inv_w = 1.0 / len(points)
        expo = self._expo
        # In place where it can be: on these small arrays numpy's call overhead is the cost.
        for _ in range(max_iter):
            left = self._left.set(mu_q)  # for the Log at mu and the step from mu
            logs = self._logs(q, left)  # (W, J, 3)
            uq = np.add.reduce(logs, axis=0)
            uq *= inv_w  # (J, 3)
            theta2 = np.einsum("ji,ji->j", uq, uq)
            if float(np.add.reduce(theta2)) + ue2 < tol:
                break
            ue2 = 0.0  # the Euclidean part is at its mean after one step
            theta = np.sqrt(theta2)
            np.cos(theta, out=expo[:, 0])
            sinc = np.divide(np.sin(theta), theta, out=np.ones_like(theta), where=theta > 1e-12)
            np.multiply(uq, sinc[:, None], out=expo[:, 1:])
            mu_q = expo.reshape(-1) @ left
            joints = mu_q.reshape(-1, 4)  # a view: normalised in place
            joints /= np.sqrt(np.einsum("ja,ja->j", joints, joints))[:, None]
            logs = None
        # The Euclidean part is e_mean (when the loop stops at once, the start is within tol).
        mean = np.empty_like(start)
        mean[self._q_flat] = mu_q
        mean[lay.e_amb] = e_mean
        if logs is None:  # max_iter reached: the tangent vectors are not at the mean
            return mean, self.dist(points, mean)
        return mean, np.sqrt(np.einsum("wji,wji->w", logs, logs) + e2)

    def dist(self, points: np.ndarray, base: np.ndarray) -> np.ndarray:
        """(W,) geodesic distances of points (W, ambient) to one base."""
        lay = self.layout
        vq = self._logs(points[:, self._q_flat], self._left.set(base[self._q_flat]))
        ve = points[:, lay.e_amb] - base[lay.e_amb]
        return np.sqrt(np.einsum("wji,wji->w", vq, vq) + np.einsum("wi,wi->w", ve, ve))


class FrameScorer:
    """log p(x) of one point under a fitted RiemannianGMM, for several factor subsets at once.

    ``subsets`` maps a name to factor indices (None: all factors). One Log of x at the K
    means serves every subset (a subset's tangent coordinates are a sub-vector); each
    subset's precision factors and log normalisers are the GMM's own (``RiemannianGMM.marginal``).
    """

    def __init__(self, gmm: RiemannianGMM, subsets: dict[str, Sequence[int] | None]):
        self._log = BaseLog(gmm.manifold_, gmm.means_)
        self._q_flat = self._log.layout.q_amb.ravel()
        self._parts = []
        for name, factors in subsets.items():
            marginal = gmm.marginal(factors)
            # The GMM's factors are transposed views: matmul copied them on every call.
            self._parts.append((name, marginal.tangent,
                                np.ascontiguousarray(marginal.precision_factors),
                                marginal.log_normalisers))
        # Log at the means: conj(mu_k) * x = x @ L(conj mu_k), one fixed matrix per k,
        # stacked (K, 4J, 4J) so that all K products are one matmul call.
        left = _BlockProduct(len(self._log.layout.q_amb), "left")
        self._left_conj_means = np.stack([left.set(b).copy() for b in self._log._conj_bases])

    def batch(self, points: np.ndarray) -> np.ndarray:
        """(L, ambient) points -> (L, n_subsets) log-likelihoods, subsets in given order."""
        lay = self._log.layout
        points = np.asarray(points, dtype=float)
        length = len(points)
        q = points[:, self._q_flat]
        v = np.empty((self._log.n, length, lay.tangent_dim))  # (K, L, tangent)
        r = np.matmul(q, self._left_conj_means).reshape(self._log.n, length, -1, 4)
        v[:, :, lay.q_tan] = _s3_log_of_products(r)
        v[:, :, lay.e_tan] = points[None, :, lay.e_amb] - self._log._eu[:, None]
        out = np.empty((length, len(self._parts)))
        for n, (_, tan, prec, const) in enumerate(self._parts):
            z = np.matmul(v[:, :, tan], prec)  # (K, L, d)
            a = const[:, None] - 0.5 * np.einsum("kle,kle->kl", z, z)
            top = a.max(axis=0)
            out[:, n] = top + np.log(np.exp(a - top).sum(axis=0))
        return out
