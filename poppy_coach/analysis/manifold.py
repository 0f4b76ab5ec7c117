"""Product manifolds of R^n and S^3 factors: Log/Exp, distance, transport, Karcher mean.

The pose manifold is R x (S^3 x R^3)^J: time first, then each joint's orientation and
position (``features.time_pose_manifold``; without time, ``features.pose_manifold``).

Written by hand: no maintained library offers a fast, vectorised product of Euclidean and
unit-quaternion factors with q ~ -q identified (geomstats has the hypersphere but neither the
identification nor the product with batched Log/Exp at base points that vary per sample;
riepybdlib keeps quaternions as Python objects and is unmaintained). Conventions are in
docs/geometry.md.

Points are flat float64 vectors in ambient coordinates, the factors' coordinates
concatenated in order; tangent vectors are flat vectors in tangent coordinates. Everything
vectorises over leading axes; all S^3 factors are processed as one (..., J, 4) array.

S^3 tangent basis (Zeestraten's convention): a tangent vector at q is the 3-vector u with
ambient vector q * (0, u) (quaternion product), so the basis q*(0,e_x), q*(0,e_y), q*(0,e_z)
is orthonormal and coordinates are Euclidean. Log_q(x) = theta * r_v / |r_v| with
r = q^-1 x sign-aligned to r_w >= 0 and theta = atan2(|r_v|, r_w) in [0, pi/2]; Exp_q(u) =
q * (cos|u|, sin|u| u/|u|). Because of the alignment, coordinates do not change when q or x
changes sign (q and -q are the same rotation).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from poppy_coach.skeleton.quaternion import left_matrix, qconj, qmul, sign_align

_SPHERE3_CODE = -3  # signature code of an S^3 factor (Euclidean factors use their dim)


class Euclidean:
    """R^dim: ambient = tangent = dim, Log is the difference, transport the identity."""

    def __init__(self, dim: int):
        if dim < 1:
            raise ValueError(f"Euclidean dim must be >= 1, got {dim}")
        self.dim = int(dim)
        self.ambient_dim = self.dim
        self.tangent_dim = self.dim

    def __repr__(self) -> str:
        return f"Euclidean({self.dim})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Euclidean) and other.dim == self.dim

    def __hash__(self) -> int:
        return hash(("Euclidean", self.dim))


class Sphere3:
    """Unit quaternions (w, x, y, z) with q ~ -q; ambient 4, tangent 3 (basis above)."""

    ambient_dim = 4
    tangent_dim = 3

    def __repr__(self) -> str:
        return "Sphere3()"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sphere3)

    def __hash__(self) -> int:
        return hash("Sphere3")


# ---------------------------------------------------------------------------------------
# Quaternion kernels on (..., 4) and tangent kernels on (..., 3) arrays.


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def _log_scale(w: np.ndarray, nv: np.ndarray) -> np.ndarray:
    """Factor turning the vector part of r = conj(base) * x into Log: sign(w) theta / |v|,
    theta = atan2(|v|, |w|) (the sign aligns r to w >= 0: q ~ -q). Near |v| = 0 it tends
    to 1 / |w|, used there so nothing is divided by ~0; a zero quaternion gives 0."""
    sign = np.where(w < 0, -1.0, 1.0)
    w = w * sign
    theta = np.arctan2(nv, w)
    small = nv < 1e-12
    if not small.any():  # the usual case: the same values without the guards' passes
        return sign * (theta / nv)
    return sign * np.where(small, 1.0 / np.where(small & (w > 0), w, 1.0),
                           theta / np.where(small, 1.0, nv))


def s3_log(x: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Log_base(x) in S^3 tangent coordinates (..., 3); x and base need not be unit norm."""
    r = qmul(qconj(base), x)
    v = r[..., 1:]
    return v * _log_scale(r[..., 0], _norm(v))[..., None]


def s3_exp(u: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Exp_base(u): the unit quaternion base * (cos|u|, sin|u| u/|u|)."""
    theta = _norm(u)
    e = np.concatenate((np.cos(theta)[..., None], u * np.sinc(theta / np.pi)[..., None]), axis=-1)
    q = qmul(base, e)
    return q / _norm(q)[..., None]


def s3_log_outer(points_t: np.ndarray, bases: np.ndarray) -> np.ndarray:
    """Log of N points at each of K bases: points_t (J, 4, N) (components before points),
    bases (K, J, 4) -> (K, J, 3, N). Same values as s3_log; the product is one stacked
    (4 x 4) @ (4 x N) matmul per base and factor, and the component rows are contiguous:
    about 4x faster than the broadcast form on the GMM's (K, N, J) batches."""
    r = left_matrix(qconj(bases)) @ points_t[None]  # (K, J, 4, N)
    v = r[:, :, 1:]
    nv = np.sqrt(v[:, :, 0] ** 2 + v[:, :, 1] ** 2 + v[:, :, 2] ** 2)
    return v * _log_scale(r[:, :, 0], nv)[:, :, None]


def s3_transport_matrix(u: np.ndarray) -> np.ndarray:
    """(..., 3, 3) matrix of parallel transport along Exp_p(t u), t in [0, 1].

    In the left-trivialised basis, transport from p to q = Exp_p(u) is the rotation of the
    coordinates by -|u| about u/|u| (derived in docs/geometry.md): Rodrigues' formula.
    """
    theta = np.linalg.norm(u, axis=-1)
    a = np.sinc(theta / np.pi)  # sin(theta)/theta
    # (1 - cos theta)/theta^2 = 0.5 sinc(theta/2)^2 with numpy's normalised sinc.
    b = 0.5 * np.sinc(theta / (2 * np.pi)) ** 2
    ux, uy, uz = np.moveaxis(u, -1, 0)
    zero = np.zeros_like(ux)
    k = np.stack(
        (
            np.stack((zero, -uz, uy), axis=-1),
            np.stack((uz, zero, -ux), axis=-1),
            np.stack((-uy, ux, zero), axis=-1),
        ),
        axis=-2,
    )
    eye = np.eye(3)
    # Rotation by -theta: I - a K + b K^2.
    return eye - a[..., None, None] * k + b[..., None, None] * (k @ k)


def s3_transport(v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Transport tangent coordinates v (..., 3) along Exp_p(t u): v cos - sinc u x v + ..."""
    theta = np.linalg.norm(u, axis=-1, keepdims=True)
    a = np.sinc(theta / np.pi)
    b = 0.5 * np.sinc(theta / (2 * np.pi)) ** 2
    return (
        v * np.cos(theta)
        - a * np.cross(u, v)
        + b * u * np.sum(u * v, axis=-1, keepdims=True)
    )


# ---------------------------------------------------------------------------------------


class ProductManifold:
    """Product of Euclidean and Sphere3 factors; see the module docstring for layouts."""

    def __init__(self, factors: Sequence[Euclidean | Sphere3]):
        if not factors:
            raise ValueError("a ProductManifold needs at least one factor")
        for f in factors:
            if not isinstance(f, (Euclidean, Sphere3)):
                raise TypeError(f"unsupported factor {f!r}")
        self.factors: tuple[Euclidean | Sphere3, ...] = tuple(factors)
        self.ambient_slices: list[slice] = []
        self.tangent_slices: list[slice] = []
        a = t = 0
        for f in self.factors:
            self.ambient_slices.append(slice(a, a + f.ambient_dim))
            self.tangent_slices.append(slice(t, t + f.tangent_dim))
            a += f.ambient_dim
            t += f.tangent_dim
        self.ambient_dim = a
        self.tangent_dim = t
        spheres = [i for i, f in enumerate(self.factors) if isinstance(f, Sphere3)]
        eucl = [i for i, f in enumerate(self.factors) if isinstance(f, Euclidean)]
        # Index arrays grouping all factors of one kind, for one array operation per kind.
        self._s3_amb = np.array(
            [np.arange(self.ambient_slices[i].start, self.ambient_slices[i].stop) for i in spheres],
            dtype=np.intp,
        ).reshape(-1, 4)
        self._s3_tan = np.array(
            [np.arange(self.tangent_slices[i].start, self.tangent_slices[i].stop) for i in spheres],
            dtype=np.intp,
        ).reshape(-1, 3)
        self._eu_amb = np.concatenate(
            [np.arange(self.ambient_slices[i].start, self.ambient_slices[i].stop) for i in eucl]
            or [np.zeros(0, dtype=np.intp)]
        ).astype(np.intp)
        self._eu_tan = np.concatenate(
            [np.arange(self.tangent_slices[i].start, self.tangent_slices[i].stop) for i in eucl]
            or [np.zeros(0, dtype=np.intp)]
        ).astype(np.intp)

        # Results are computed per kind, concatenated (Euclidean then S^3) and put back in
        # factor order with one take: faster than fancy-index assignment into the output.
        self._tan_order = np.argsort(np.concatenate((self._eu_tan, self._s3_tan.ravel())))
        self._amb_order = np.argsort(np.concatenate((self._eu_amb, self._s3_amb.ravel())))

    # -- description ------------------------------------------------------------------

    def __repr__(self) -> str:
        return f"ProductManifold({list(self.factors)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ProductManifold) and other.factors == self.factors

    def __hash__(self) -> int:
        return hash(self.factors)

    @property
    def n_factors(self) -> int:
        return len(self.factors)

    @property
    def sphere_ambient_index(self) -> np.ndarray:
        """(J, 4) ambient columns of the S^3 factors: x[..., idx] is (..., J, 4)."""
        return self._s3_amb

    @property
    def sphere_tangent_index(self) -> np.ndarray:
        """(J, 3) tangent coordinates of the S^3 factors."""
        return self._s3_tan

    def signature(self) -> np.ndarray:
        """Int array describing the factors (Euclidean: its dim, Sphere3: -3), for files."""
        return np.array(
            [_SPHERE3_CODE if isinstance(f, Sphere3) else f.dim for f in self.factors],
            dtype=np.int64,
        )

    @classmethod
    def from_signature(cls, signature: np.ndarray) -> "ProductManifold":
        """Inverse of :meth:`signature`; raises ValueError on an unknown code."""
        factors: list[Euclidean | Sphere3] = []
        for code in np.asarray(signature).ravel().tolist():
            if code == _SPHERE3_CODE:
                factors.append(Sphere3())
            elif isinstance(code, int) and code >= 1:
                factors.append(Euclidean(code))
            else:
                raise ValueError(f"unknown manifold factor code {code!r}")
        return cls(factors)

    def sub_manifold(
        self, factor_indices: Sequence[int]
    ) -> tuple["ProductManifold", np.ndarray, np.ndarray]:
        """The product of the chosen factors (in the given order) and the index arrays that
        pick their ambient and tangent coordinates out of this manifold's vectors."""
        idx = [int(i) for i in factor_indices]
        if not idx:
            raise ValueError("sub_manifold needs at least one factor")
        for i in idx:
            if not 0 <= i < self.n_factors:
                raise IndexError(f"factor {i} out of range 0..{self.n_factors - 1}")
        amb = np.concatenate([np.arange(self.ambient_slices[i].start, self.ambient_slices[i].stop)
                              for i in idx])
        tan = np.concatenate([np.arange(self.tangent_slices[i].start, self.tangent_slices[i].stop)
                              for i in idx])
        return ProductManifold([self.factors[i] for i in idx]), amb, tan

    # -- geometry -----------------------------------------------------------------------

    def _assemble(self, eu: np.ndarray, s3: np.ndarray, order: np.ndarray) -> np.ndarray:
        """Join per-kind results (..., n_eu) and (..., J, k) into factor order."""
        lead = eu.shape[:-1]
        if s3.shape[:-2] != lead:  # broadcasting is rare, and its helpers cost microseconds
            lead = np.broadcast_shapes(lead, s3.shape[:-2])
            eu, s3 = (np.broadcast_to(eu, lead + eu.shape[-1:]),
                      np.broadcast_to(s3, lead + s3.shape[-2:]))
        parts = (eu, s3.reshape(lead + (-1,)))
        return np.take(np.concatenate(parts, axis=-1), order, axis=-1)

    def log(self, x: np.ndarray, base: np.ndarray) -> np.ndarray:
        """Log_base(x): x (..., ambient), base (ambient,) or broadcastable -> (..., tangent)."""
        x = np.asarray(x, dtype=float)
        base = np.asarray(base, dtype=float)
        eu = x[..., self._eu_amb] - base[..., self._eu_amb]
        s3 = s3_log(x[..., self._s3_amb], base[..., self._s3_amb])
        return self._assemble(eu, s3, self._tan_order)

    def exp(self, v: np.ndarray, base: np.ndarray) -> np.ndarray:
        """Exp_base(v): v (..., tangent), base broadcastable -> (..., ambient) points."""
        v = np.asarray(v, dtype=float)
        base = np.asarray(base, dtype=float)
        eu = base[..., self._eu_amb] + v[..., self._eu_tan]
        s3 = s3_exp(v[..., self._s3_tan], base[..., self._s3_amb])
        return self._assemble(eu, s3, self._amb_order)

    def log_outer(self, points: np.ndarray, bases: np.ndarray) -> np.ndarray:
        """Log of every point at every base: points (N, ambient), bases (K, ambient) ->
        (K, N, tangent); equals log(points[None], bases[:, None]), faster."""
        points = np.asarray(points, dtype=float)
        bases = np.asarray(bases, dtype=float)
        eu = points[None, :, self._eu_amb] - bases[:, None, self._eu_amb]
        s3 = s3_log_outer(self._points_t(points), bases[:, self._s3_amb])
        return self._assemble(eu, s3.transpose(0, 3, 1, 2), self._tan_order)

    def _points_t(self, points: np.ndarray) -> np.ndarray:
        """(N, ambient) -> the S^3 coordinates as (J, 4, N) for s3_log_outer."""
        return np.ascontiguousarray(points[:, self._s3_amb].transpose(1, 2, 0))

    def dist(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Geodesic distance (...,): norm of Log_y(x); symmetric."""
        return np.linalg.norm(self.log(x, y), axis=-1)

    def transport(self, v: np.ndarray, from_base: np.ndarray, to_base: np.ndarray) -> np.ndarray:
        """Parallel transport of v (..., tangent) at from_base along the minimising geodesic
        to to_base; an isometry, identity on Euclidean factors."""
        v = np.asarray(v, dtype=float)
        lead = np.broadcast_shapes(v.shape[:-1], np.shape(from_base)[:-1], np.shape(to_base)[:-1])
        out = np.broadcast_to(v, lead + (self.tangent_dim,)).copy()
        if self._s3_amb.size:
            fb = np.asarray(from_base, dtype=float)[..., self._s3_amb]
            tb = np.asarray(to_base, dtype=float)[..., self._s3_amb]
            u = s3_log(tb, fb)
            out[..., self._s3_tan] = s3_transport(out[..., self._s3_tan], u)
        return out

    def transport_matrix(self, from_base: np.ndarray, to_base: np.ndarray) -> np.ndarray:
        """(..., tangent, tangent) orthogonal matrix T with transport(v) = T @ v; used to move
        covariances (T S T^T) between tangent spaces."""
        fb = np.asarray(from_base, dtype=float)
        tb = np.asarray(to_base, dtype=float)
        lead = np.broadcast_shapes(fb.shape[:-1], tb.shape[:-1])
        t = np.zeros(lead + (self.tangent_dim, self.tangent_dim))
        t[..., self._eu_tan, self._eu_tan] = 1.0
        if self._s3_amb.size:
            u = s3_log(tb[..., self._s3_amb], fb[..., self._s3_amb])  # (..., J, 3)
            blocks = s3_transport_matrix(u)  # (..., J, 3, 3)
            rows = self._s3_tan[:, :, None]
            cols = self._s3_tan[:, None, :]
            t[..., rows, cols] = blocks
        return t

    def transport_mixture_covariance(
        self, weights: np.ndarray, covs: np.ndarray, from_bases: np.ndarray, to_bases: np.ndarray
    ) -> np.ndarray:
        """sum_k w_mk T_mk C_k T_mk^T -> (M, tangent, tangent): covariances C_k (K, d, d) at
        from_bases (K, ambient) moved to each of to_bases (M, ambient) and mixed with
        weights (M, K). T_mk = transport_matrix(from_k, to_m) is block-diagonal, so the sum is
        taken block by block without forming the (M, K, d, d) transported matrices."""
        w = np.asarray(weights, dtype=float)
        covs = np.asarray(covs, dtype=float)
        grouped = np.concatenate((self._eu_tan, self._s3_tan.ravel()))
        c = covs[:, grouped[:, None], grouped[None, :]]
        ne, nj = self._eu_tan.size, self._s3_tan.shape[0]
        k = len(covs)
        out = np.empty((len(w), self.tangent_dim, self.tangent_dim))
        out[:, :ne, :ne] = np.einsum("mk,kab->mab", w, c[:, :ne, :ne])
        if nj:
            fb = np.asarray(from_bases, dtype=float)[:, self._s3_amb]
            tb = np.asarray(to_bases, dtype=float)[:, self._s3_amb]
            r = s3_transport_matrix(s3_log(tb[:, None], fb[None, :]))  # (M, K, J, 3, 3)
            wr = r * w[:, :, None, None, None]
            se = np.einsum("mkjab,kjbc->mjac", wr, c[:, ne:, :ne].reshape(k, nj, 3, ne))
            out[:, ne:, :ne] = se.reshape(len(w), 3 * nj, ne)
            out[:, :ne, ne:] = np.swapaxes(out[:, ne:, :ne], 1, 2)
            # w R C R^T summed over k, as stacked 3 x 3 matmuls (faster than one einsum):
            # left = w R C with rows (i, a), then right-multiplied block by block by R^T.
            m, d3 = len(w), 3 * nj
            left = wr @ c[None, :, ne:, ne:].reshape(1, k, nj, 3, d3)  # (M, K, J, 3, 3J)
            left = left.reshape(m, k, d3, nj, 3).transpose(0, 1, 3, 2, 4)  # (M, K, J, 3J, 3)
            ss = (left @ np.swapaxes(r, -1, -2)).sum(1)  # (M, J, 3J, 3)
            out[:, ne:, ne:] = ss.transpose(0, 2, 1, 3).reshape(m, d3, d3)
        order = self._tan_order
        return out[:, order[:, None], order[None, :]]

    def project(self, x: np.ndarray) -> np.ndarray:
        """x with each quaternion factor renormalised to unit norm."""
        x = np.array(x, dtype=float)
        if self._s3_amb.size:
            q = x[..., self._s3_amb]
            x[..., self._s3_amb] = q / np.linalg.norm(q, axis=-1, keepdims=True)
        return x

    def _extrinsic_mean(self, points: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Weighted ambient mean, quaternions sign-aligned to the heaviest point and
        renormalised: a starting point for the Karcher iteration. weights (K, N)."""
        ref = points[np.argmax(weights, axis=-1)]  # (K, ambient)
        aligned = np.broadcast_to(points, weights.shape + (self.ambient_dim,)).copy()
        if self._s3_amb.size:
            aligned[..., self._s3_amb] = sign_align(aligned[..., self._s3_amb],  # (K, N, J, 4)
                                                    ref[:, None, ...][..., self._s3_amb])
        mean = np.einsum("kn,kna->ka", weights, aligned) / weights.sum(-1, keepdims=True)
        # A quaternion mean can only vanish for an antipodally balanced set; fall back to ref.
        if self._s3_amb.size:
            q = mean[..., self._s3_amb]
            bad = np.linalg.norm(q, axis=-1) < 1e-9
            q[bad] = ref[..., self._s3_amb][bad]
            mean[..., self._s3_amb] = q
        return self.project(mean)

    def karcher_means(
        self,
        points: np.ndarray,
        weights: np.ndarray,
        init: np.ndarray | None = None,
        tol: float = 1e-8,
        max_iter: int = 50,
    ) -> tuple[np.ndarray, np.ndarray]:
        """K weighted Karcher means at once: points (N, ambient), weights (K, N) >= 0.

        Iterates mu <- Exp_mu(sum_n w_n Log_mu(x_n) / sum w) for all K until every update
        has norm < tol (or max_iter); the last update below tol is not applied, so the
        returned tangents (K, N, tangent) = Log_mu(x_n) are exactly at the returned means.
        """
        points = np.asarray(points, dtype=float)
        w = np.asarray(weights, dtype=float)
        if w.ndim != 2 or w.shape[1] != points.shape[0]:
            raise ValueError(f"weights must be (K, {points.shape[0]}), got {w.shape}")
        wsum = w.sum(-1, keepdims=True)
        wn = w / np.where(wsum > 0, wsum, 1.0)
        mu = self._extrinsic_mean(points, np.where(wsum > 0, w, 1.0)) if init is None else (
            self.project(np.asarray(init, dtype=float).reshape(w.shape[0], self.ambient_dim)))
        # Euclidean factors: the weighted mean, exactly. Only the S^3 factors iterate (one
        # (K, N, J) array operation per step); the product's update norm is theirs.
        mu[:, self._eu_amb] = wn @ points[:, self._eu_amb]
        xt = self._points_t(points)
        mq = mu[:, self._s3_amb]
        k, nj = len(mq), len(self._s3_amb)
        for _ in range(max_iter):
            v = s3_log_outer(xt, mq)  # (K, J, 3, N)
            delta = (v.reshape(k, 3 * nj, len(points)) @ wn[:, :, None]).reshape(k, nj, 3)
            if np.sqrt(np.max(np.einsum("kjc,kjc->k", delta, delta))) < tol:
                break
            mq = s3_exp(delta, mq)
        else:
            v = s3_log_outer(xt, mq)
        mu[:, self._s3_amb] = mq
        eu = points[None, :, self._eu_amb] - mu[:, None, self._eu_amb]
        return mu, self._assemble(eu, v.transpose(0, 3, 1, 2), self._tan_order)

    def karcher_mean(
        self,
        points: np.ndarray,
        weights: np.ndarray | None = None,
        tol: float = 1e-8,
        max_iter: int = 50,
    ) -> np.ndarray:
        """Weighted Karcher (Riemannian) mean of points (N, ambient) -> (ambient,)."""
        points = np.asarray(points, dtype=float)
        w = np.ones(len(points)) if weights is None else np.asarray(weights, dtype=float)
        mu, _ = self.karcher_means(points, w[None, :], tol=tol, max_iter=max_iter)
        return mu[0]
