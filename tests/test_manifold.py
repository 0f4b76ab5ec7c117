"""Invariants of the pose manifold: Exp/Log, q ~ -q, distance, transport, Karcher mean."""

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from poppy_coach.analysis.manifold import Euclidean, ProductManifold, Sphere3
from poppy_coach.skeleton.quaternion import qmul

# Time, then two joints as (quaternion, position): the layout the model uses, shortened.
M = ProductManifold([Euclidean(1), Sphere3(), Euclidean(3), Sphere3(), Euclidean(3)])
S3_AMB = [M.ambient_slices[1], M.ambient_slices[3]]

coords = arrays(np.float64, M.ambient_dim, elements=st.floats(-1, 1))


def _point(raw: np.ndarray) -> np.ndarray:
    """Map raw coordinates to a point; reject near-zero quaternions."""
    x = raw.copy()
    for s in S3_AMB:
        if np.linalg.norm(x[s]) < 0.2:
            x[s] = [1.0, 0.0, 0.0, 0.0]
    return M.project(x)


def _same_point(a: np.ndarray, b: np.ndarray) -> None:
    """Equal as points: Euclidean parts equal, quaternions equal up to sign."""
    assert M.dist(a, b) == pytest.approx(0.0, abs=1e-7)
    for s in S3_AMB:
        assert min(np.abs(a[s] - b[s]).max(), np.abs(a[s] + b[s]).max()) < 1e-7


def _tangent(rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    return rng.normal(size=M.tangent_dim) * scale


@given(coords, coords)
def test_exp_of_log_is_identity(xr, br):
    x, base = _point(xr), _point(br)
    _same_point(M.exp(M.log(x, base), base), x)


@given(coords, coords)
def test_log_ignores_quaternion_signs(xr, br):
    x, base = _point(xr), _point(br)
    # At exactly 90 degrees on S^3 (the cut locus of q ~ -q) Log has two equal answers.
    assume(all(abs(x[s] @ base[s]) > 1e-6 for s in S3_AMB))
    v = M.log(x, base)
    for s in S3_AMB:
        xf, bf = x.copy(), base.copy()
        xf[s] *= -1
        bf[s] *= -1
        np.testing.assert_allclose(M.log(xf, base), v, atol=1e-10)
        np.testing.assert_allclose(M.log(x, bf), v, atol=1e-10)
    # Sphere angles are at most pi/2 once q ~ -q.
    for s in (M.tangent_slices[1], M.tangent_slices[3]):
        assert np.linalg.norm(v[s]) <= np.pi / 2 + 1e-12


@given(coords)
def test_log_of_base_is_zero(br):
    base = _point(br)
    np.testing.assert_allclose(M.log(base, base), np.zeros(M.tangent_dim), atol=1e-15)


@given(coords, coords)
def test_dist_symmetric_and_norm_of_log(xr, yr):
    x, y = _point(xr), _point(yr)
    assert M.dist(x, y) == pytest.approx(M.dist(y, x), abs=1e-10)
    assert M.dist(x, y) == pytest.approx(np.linalg.norm(M.log(x, y)), abs=1e-12)


def test_log_is_accurate_near_identity():
    """atan2, not acos: a 1e-9 rad rotation is resolved to full relative precision."""
    m = ProductManifold([Sphere3()])
    angle = 1e-9
    q = np.array([np.cos(angle), np.sin(angle), 0.0, 0.0])
    v = m.log(q, np.array([1.0, 0, 0, 0]))
    assert v[0] == pytest.approx(angle, rel=1e-12)


def test_log_matches_rotation_angle():
    """|Log| on S^3 is half the rotation angle between the two orientations."""
    rng = np.random.default_rng(0)
    m = ProductManifold([Sphere3()])
    q = rng.normal(size=(500, 4))
    p = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    rel = qmul(p * [1, -1, -1, -1], q)
    rot_angle = 2 * np.arccos(np.clip(np.abs(rel[:, 0]), 0, 1))
    np.testing.assert_allclose(2 * m.dist(q, p), rot_angle, atol=1e-6)


@given(coords, coords, st.integers(0, 2**32 - 1))
def test_transport_is_isometry(ar, br, seed):
    a, b = _point(ar), _point(br)
    rng = np.random.default_rng(seed)
    u, w = _tangent(rng), _tangent(rng)
    tu, tw = M.transport(u, a, b), M.transport(w, a, b)
    assert tu @ tw == pytest.approx(u @ w, abs=1e-9)
    assert np.linalg.norm(tu) == pytest.approx(np.linalg.norm(u), abs=1e-9)
    # Transport back returns the vector; the matrix form agrees with the vector form.
    np.testing.assert_allclose(M.transport(tu, b, a), u, atol=1e-9)
    t = M.transport_matrix(a, b)
    np.testing.assert_allclose(t @ u, tu, atol=1e-12)
    np.testing.assert_allclose(t @ t.T, np.eye(M.tangent_dim), atol=1e-12)


@given(coords, coords)
def test_transport_maps_geodesic_direction(ar, br):
    """The velocity Log_a(b) at a arrives at b as -Log_b(a)."""
    a, b = _point(ar), _point(br)
    np.testing.assert_allclose(M.transport(M.log(b, a), a, b), -M.log(a, b), atol=1e-9)


def test_transport_matches_ambient_formula():
    """Left-trivialised transport equals the textbook transport on S^3 in R^4."""
    rng = np.random.default_rng(1)
    m = ProductManifold([Sphere3()])
    for _ in range(50):
        p, q = rng.normal(size=(2, 4))
        p /= np.linalg.norm(p)
        q /= np.linalg.norm(q)
        q = q if p @ q >= 0 else -q
        v = rng.normal(size=3)
        u = m.log(q, p)
        theta = np.linalg.norm(u)
        ubar = qmul(p, np.r_[0.0, u / theta])
        vamb = qmul(p, np.r_[0.0, v])
        wamb = vamb + (np.cos(theta) - 1) * (ubar @ vamb) * ubar - np.sin(theta) * (ubar @ vamb) * p
        expected = qmul(q * [1, -1, -1, -1], wamb)
        assert expected[0] == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(m.transport(v, p, q), expected[1:], atol=1e-12)


def test_vectorised_over_leading_axes():
    rng = np.random.default_rng(2)
    x = M.project(rng.normal(size=(5, 7, M.ambient_dim)))
    base = M.project(rng.normal(size=M.ambient_dim))
    v = M.log(x, base)
    assert v.shape == (5, 7, M.tangent_dim)
    np.testing.assert_allclose(v[3, 4], M.log(x[3, 4], base))
    assert M.exp(v, base).shape == x.shape
    assert M.dist(x, x[:, :1]).shape == (5, 7)
    # Every point at every base, the fast path of the GMM.
    bases = M.project(rng.normal(size=(4, M.ambient_dim)))
    pts = x.reshape(-1, M.ambient_dim)
    np.testing.assert_allclose(M.log_outer(pts, bases), M.log(pts[None], bases[:, None]),
                               atol=1e-15)
    for m in (ProductManifold([Euclidean(2)]), ProductManifold([Sphere3()])):
        p = m.project(rng.normal(size=(6, m.ambient_dim)))
        b = m.project(rng.normal(size=(3, m.ambient_dim)))
        np.testing.assert_allclose(m.log_outer(p, b), m.log(p[None], b[:, None]), atol=1e-15)
        assert m.dist(m.karcher_mean(p[:1]), p[0]) < 1e-12


@given(coords, st.integers(0, 2**32 - 1))
def test_karcher_mean_of_symmetric_set_is_centre(cr, seed):
    centre = _point(cr)
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(6, M.tangent_dim)) * 0.3
    points = M.exp(np.concatenate([v, -v]), centre)
    # Random quaternion signs must not matter.
    for s in S3_AMB:
        points[:, s] *= rng.choice([-1.0, 1.0], size=(len(points), 1))
    _same_point(M.karcher_mean(points, tol=1e-12), centre)


@given(coords)
def test_karcher_mean_of_one_point_is_the_point(xr):
    x = _point(xr)
    _same_point(M.karcher_mean(x[None]), x)


def test_weighted_karcher_mean_is_stationary():
    """At the returned mean the weighted tangent mean vanishes (tol), per component."""
    rng = np.random.default_rng(3)
    centre = M.project(rng.normal(size=M.ambient_dim))
    points = M.exp(rng.normal(size=(200, M.tangent_dim)) * 0.5, centre)
    w = rng.random((3, 200))
    means, tangents = M.karcher_means(points, w, tol=1e-10)
    np.testing.assert_allclose(tangents, M.log(points[None], means[:, None]))
    stationarity = np.einsum("kn,knd->kd", w / w.sum(1, keepdims=True), tangents)
    assert np.abs(stationarity).max() < 1e-10
    np.testing.assert_allclose(means[1], M.karcher_mean(points, w[1], tol=1e-10), atol=1e-9)


def test_sub_manifold_and_signature():
    sub, amb, tan = M.sub_manifold([3, 4])
    assert sub == ProductManifold([Sphere3(), Euclidean(3)])
    np.testing.assert_array_equal(amb, np.arange(8, 15))
    np.testing.assert_array_equal(tan, np.arange(7, 13))
    rng = np.random.default_rng(4)
    x, y = M.project(rng.normal(size=(2, M.ambient_dim)))
    np.testing.assert_allclose(sub.log(x[amb], y[amb]), M.log(x, y)[tan])
    assert ProductManifold.from_signature(M.signature()) == M
    with pytest.raises(ValueError):
        ProductManifold.from_signature(np.array([0]))


def test_transport_mixture_covariance_matches_dense_transport():
    rng = np.random.default_rng(5)
    for m in (M, ProductManifold([Sphere3(), Sphere3()]), ProductManifold([Euclidean(2)])):
        src = m.project(rng.normal(size=(4, m.ambient_dim)))
        dst = m.project(rng.normal(size=(6, m.ambient_dim)))
        a = rng.normal(size=(4, m.tangent_dim, m.tangent_dim))
        covs = a @ np.swapaxes(a, 1, 2)
        w = rng.random((6, 4))
        t = m.transport_matrix(src[None], dst[:, None])  # (6, 4, d, d)
        expected = np.einsum("mk,mkij->mij", w, t @ covs[None] @ np.swapaxes(t, -1, -2))
        np.testing.assert_allclose(m.transport_mixture_covariance(w, covs, src, dst), expected,
                                   atol=1e-12)


def test_quaternion_product_matrix_is_the_written_out_one_in_c_order():
    """left_matrix gathers the components: the same values as writing L(a) out (signed
    zeros too) and the same C layout, so products with it sum in the same order."""
    from poppy_coach.skeleton.quaternion import left_matrix

    a = np.random.default_rng(3).normal(size=(5, 11, 4))
    a[0, 0] = [0.0, -0.0, 0.0, -0.0]
    w, x, y, z = np.moveaxis(a, -1, 0)
    written = np.stack([np.stack(row, axis=-1) for row in
                        ((w, -x, -y, -z), (x, w, -z, y), (y, z, w, -x), (z, -y, x, w))], axis=-2)
    got = left_matrix(a)
    assert np.array_equal(got, written) and np.array_equal(np.signbit(got), np.signbit(written))
    assert got.flags.c_contiguous
    b = np.random.default_rng(4).normal(size=(5, 11, 4))
    assert np.array_equal(qmul(a, b), np.einsum("...ij,...j->...i", written, b))
